"""Measure (not tune) what the fidelity mechanisms do to the reference study (docs/model.md, Fidelity).

    python benchmarks/fidelity.py [--map PATH] [--seeds 20] [--ablation-seeds 5] [--workers 2]
                                  [--algorithms all] [--variants graph,ros,...]

Runs the reference study (docs/study.md, The reference preset: cumberland, 8 robots, 3600 s, noise 0 / 5 / 10 / 20 %) under
``fidelity="graph"``, ``"ros"`` and ``"fork"`` (the study authors' code), and an ablation: ``ros`` minus one mechanism at a time
(start jitter, per-message delay, turn acceleration, goal tolerance, ROS interference
behaviour, robots as obstacles) and ``fork`` minus one of its quirks, on fewer seeds.  Prints Markdown tables, per variant and algorithm: average idleness
(and its number of distinct values over the seeds at 0 % noise), mean algebraic connectivity,
interference count, F-score per noise level, share of runs reaching consensus; and per variant
and noise level the Pearson r and p of consensus time against connectivity (runs that reach
consensus, all algorithms pooled).  The output goes into docs/results/fidelity-presets.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map
NOISE = (0.0, 0.05, 0.10, 0.20)
#: the variants: config overrides on top of the reference study
VARIANTS = {
    "graph": {"fidelity": "graph"},
    "ros": {"fidelity": "ros"},
    "fork": {"fidelity": "fork"},
    "ros-jitter": {"fidelity": "ros", "start_jitter": 0.0},
    "ros-msg": {"fidelity": "ros", "message_delay": 0.0},
    "ros-turn": {"fidelity": "ros", "turn_accel": 0.0},
    "ros-tol": {"fidelity": "ros", "goal_tolerance": 0.0},
    "ros-intf": {"fidelity": "ros", "interference_mode": "pause"},
    "ros-block": {"fidelity": "ros", "blocking": "none"},
    # fork minus one of its quirks (back to the ros value)
    "fork-exch": {"fidelity": "fork", "comm_range": 5.0, "comm_timeout": 30.0},
    "fork-timers": {"fidelity": "fork", "exchange_timers": "pair"},
    "fork-fusion": {"fidelity": "fork", "fusion": "clip"},
    "fork-sense": {"fidelity": "fork", "sense_at": "arrival"},
    "fork-overwrite": {"fidelity": "fork", "measurement_update": "fuse", "fusion": "clip"},
    "fork-appear": {"fidelity": "fork", "anomaly_appear_time": 0.0},
}
ABLATIONS = tuple(k for k in VARIANTS if k.startswith(("ros-", "fork-")))


def one(job: tuple[str, str, str, float, int]) -> dict:
    import baselines
    import patrol_env
    from patrol_env.study.spec import REFERENCE

    map_path, variant, alg, noise, seed = job
    pol = baselines.make(alg)
    opts = {**REFERENCE, **VARIANTS[variant]}
    env = patrol_env.make(map_path, noise=noise, action_mode=pol.action_mode, **opts)
    s = patrol_env.rollout(env, pol, seed=seed)
    out = {
        k: s[k]
        for k in (
            "avg_idleness",
            "avg_idleness_monitor",
            "algebraic_connectivity",
            "f_score",
            "consensus_time",
            "interference",
            "wall_time",
        )
    }
    out.update(variant=variant, algorithm=alg, noise=noise, seed=seed)
    return out


def tables(rows: list[dict], variants: list[str], algs: list[str]) -> str:
    from scipy.stats import pearsonr

    out = []
    for var in variants:
        rs = [r for r in rows if r["variant"] == var]
        seeds = len({r["seed"] for r in rs})
        out.append(f"\n#### `{var}` ({seeds} seeds; {VARIANTS[var]})\n")
        head = (
            "| alg | avg idleness (0 %) | distinct (0 %) | monitor idl. | lambda2 | "
            "interf. | " + " | ".join(f"F {int(p * 100)} %" for p in NOISE) + " | consensus share |"
        )
        out.append(head)
        out.append("|" + "---|" * (head.count("|") - 1))
        for a in algs:
            ra = [r for r in rs if r["algorithm"] == a]
            if not ra:
                continue
            r0 = [r for r in ra if r["noise"] == 0.0]
            idl = [r["avg_idleness"] for r in r0]
            f = [statistics.mean(r["f_score"] for r in ra if r["noise"] == p) for p in NOISE]
            share = sum(r["consensus_time"] is not None for r in ra) / len(ra)
            out.append(
                f"| {a} | {statistics.mean(idl):.1f} ± {statistics.pstdev(idl):.1f} | "
                f"{len({round(x, 9) for x in idl})}/{len(idl)} | "
                f"{statistics.mean(r['avg_idleness_monitor'] for r in r0):.1f} | "
                f"{statistics.mean(r['algebraic_connectivity'] for r in ra):.2f} | "
                f"{statistics.mean(r['interference'] for r in ra):.0f} | "
                + " | ".join(f"{x:.3f}" for x in f)
                + f" | {share:.2f} |"
            )
        cells = []
        for p in NOISE:
            pts = [
                (r["algebraic_connectivity"], r["consensus_time"])
                for r in rs
                if r["noise"] == p and r["consensus_time"] is not None
            ]
            if len(pts) > 2 and len({x for x, _ in pts}) > 1 and len({y for _, y in pts}) > 1:
                res = pearsonr([x for x, _ in pts], [y for _, y in pts])
                cells.append(
                    f"{int(p * 100)} %: r = {res[0]:+.3f}, p = {res[1]:.2g} (n = {len(pts)})"
                )
            else:
                cells.append(f"{int(p * 100)} %: n = {len(pts)} (too few)")
        out.append("\nPearson consensus time vs lambda2: " + "; ".join(cells))
    return "\n".join(out)


def main() -> None:
    import baselines

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--ablation-seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--algorithms", default="all")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args()
    if not Path(args.map).is_file():
        raise SystemExit(
            f"map {args.map} not found (the patrolling_sim maps live in "
            "../shared/maps/patrolling_sim)"
        )
    algs = (
        list(baselines.registered())
        if args.algorithms == "all"
        else [a.strip() for a in args.algorithms.split(",")]
    )
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        raise SystemExit(f"unknown variant(s) {unknown}; known: {', '.join(VARIANTS)}")
    jobs = [
        (args.map, v, a, p, s)
        for v in variants
        for a in algs
        for p in NOISE
        for s in range(args.ablation_seeds if v in ABLATIONS else args.seeds)
    ]
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(args.workers) as ex:
        for k, row in enumerate(ex.map(one, jobs, chunksize=4), start=1):
            rows.append(row)
            if k % 200 == 0:
                print(
                    f"  {k}/{len(jobs)} episodes, {time.perf_counter() - t0:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
    wall = time.perf_counter() - t0
    print(
        f"{len(jobs)} episodes on {Path(args.map).stem} in {wall:.0f} s wall "
        f"({args.workers} workers, shared machine)"
    )
    print(tables(rows, variants, algs))


if __name__ == "__main__":
    main()
