"""Measure the ten baselines on a map: avg idleness (mean, sigma), algebraic connectivity, wall time.

    python benchmarks/baseline_table.py [--map PATH] [--seeds 20] [--noise 0] [--workers 2]
        [--fidelity graph|ros] [--algorithms GBS,SEBS]

Prints a Markdown table (the one in docs/baselines.md).  Measured, not tuned: every algorithm
runs with its documented default parameters.
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map


def one(job: tuple[str, str, float, int, str | None]) -> dict:
    import baselines
    import patrol_env

    map_path, alg, noise, seed, fidelity = job
    extra = {} if fidelity is None else {"fidelity": fidelity}
    pol = baselines.make(alg)
    env = patrol_env.make(
        map_path,
        n_robots=8,
        noise=noise,
        action_mode=pol.action_mode,
        anomalies=(30,) if "cumberland" in map_path else None,
        **extra,
    )
    s = patrol_env.rollout(env, pol, seed=seed)
    return {
        k: s[k]
        for k in (
            "algorithm",
            "seed",
            "avg_idleness",
            "worst_idleness",
            "algebraic_connectivity",
            "f_score",
            "consensus_time",
            "exchanges",
            "interference",
            "wall_time",
        )
    }


def main() -> None:
    import baselines

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fidelity", default=None, help="the env's fidelity preset (default: make's)")
    ap.add_argument(
        "--algorithms",
        default=",".join(baselines.CLASSIC),
        help="comma-separated names (default: the ten classic ones)",
    )
    args = ap.parse_args()
    algs = [a for a in args.algorithms.split(",") if a]
    jobs = [(args.map, a, args.noise, s, args.fidelity) for a in algs for s in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as ex:
        rows = list(ex.map(one, jobs, chunksize=4))
    print(
        f"map {Path(args.map).stem}, 8 robots, 3600 s, noise {args.noise}, "
        f"{args.seeds} seeds, {args.workers} workers, fidelity {args.fidelity or 'default'}\n"
    )
    print(
        "| algorithm | avg idleness mean (s) | sigma | worst interval mean (s) | "
        "algebraic connectivity mean | exchanges mean | interference mean | "
        "wall time / episode (s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for a in algs:
        r = [x for x in rows if x["algorithm"] == a]
        idle = [x["avg_idleness"] for x in r]
        print(
            f"| {a} | {statistics.mean(idle):.2f} | {statistics.pstdev(idle):.2f} | "
            f"{statistics.mean(x['worst_idleness'] for x in r):.0f} | "
            f"{statistics.mean(x['algebraic_connectivity'] for x in r):.1f} | "
            f"{statistics.mean(x['exchanges'] for x in r):.0f} | "
            f"{statistics.mean(x['interference'] for x in r):.0f} | "
            f"{statistics.median(x['wall_time'] for x in r):.3f} |"
        )


if __name__ == "__main__":
    main()
