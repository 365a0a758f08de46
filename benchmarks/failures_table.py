"""The ten baselines with and without a robot failure: time-average idleness, longest gap, and
the vertices never visited after the failure (the table in docs/baselines.md, "Under robot
failures").

    python benchmarks/failures_table.py [--map office] [--robots 4] [--seeds 5]
        [--fail-at 200] [--robot 1] [--mode stop] [--fidelity graph]

Prints a Markdown table of means over the seeds.  Measured, not tuned: every algorithm runs with
its documented default parameters.
"""

from __future__ import annotations

import argparse

import numpy as np

import baselines
import patrol_env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="office")
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--fail-at", type=float, default=200.0)
    ap.add_argument("--robot", type=int, default=1)
    ap.add_argument("--mode", default="stop", choices=["stop", "vanish"])
    ap.add_argument("--fidelity", default="graph")
    args = ap.parse_args()
    print(
        "| algorithm | time-avg idleness (s): none -> robot "
        f"{args.robot} fails | longest gap (s) | vertices never visited after the failure |"
    )
    print("|---|---|---|---|")
    for alg in baselines.CLASSIC:
        row = {}
        for tag, fails in (("off", []), ("on", [(args.fail_at, args.robot)])):
            ti, lg, un = [], [], []
            for seed in range(args.seeds):
                pol = baselines.make(alg)
                env = patrol_env.make(
                    args.map,
                    n_robots=args.robots,
                    noise=0.1,
                    duration=3600.0,
                    fidelity=args.fidelity,
                    action_mode=pol.action_mode,
                    failures=fails,
                    failure_mode=args.mode,
                )
                s = patrol_env.rollout(env, pol, seed=seed)
                sim = env.unwrapped.sim
                ti.append(s["time_avg_idleness"])
                lg.append(s["longest_gap"])
                after = {v for t, _, v in sim.visit_log if t > args.fail_at}
                un.append(sim.m - len(after))
            row[tag] = (np.mean(ti), np.mean(lg), np.mean(un))
        a, b = row["off"], row["on"]
        print(
            f"| {alg} | {a[0]:.1f} -> {b[0]:.1f} | {a[1]:.0f} -> {b[1]:.0f} | "
            f"{a[2]:.1f} -> {b[2]:.1f} |"
        )


if __name__ == "__main__":
    main()
