"""The reference's handling of abandoned legs against an ordinary decision, under both backends.

    python benchmarks/abandon_rules.py [--seeds 5] [--backends events,navground]
        [--algorithms RAND,CR,...] [--fidelity ros] [--duration 3600] [--workers 1]

Cumberland, 8 robots, the reference settings (``fidelity="ros"``, anomaly at vertex 30, 0 %
noise: the classics ignore beliefs).  Each algorithm that has the ``abandon`` parameter runs
every seed with ``abandon="decide"`` (a new decision from the vertex left) and
``abandon="reference"`` (``PatrolAgent::onGoalNotComplete``, docs/baselines.md).  The two
episodes are the same up to the first abandoned leg, so a seed with no abandon under
"decide" gives the same episode under "reference" and is not run twice (marked in the
``runs`` column).  Prints a Markdown table: abandons per run, average and worst idleness
(means ± one standard deviation over the seeds), and what the reference rule did (goals
redrawn, HPCC's goals numbered by a path length, entries skipped).
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor

ALGS = ("RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS")


def one(job: tuple) -> dict:
    import baselines
    import patrol_env

    alg, backend, seed, rule, fidelity, duration = job
    pol = baselines.make(alg, abandon=rule)
    env = patrol_env.make(
        "cumberland",
        n_robots=8,
        fidelity=fidelity,
        backend=backend,
        noise=0.0,
        duration=duration,
        action_mode=pol.action_mode,
        anomalies=(30,),
    )
    s = patrol_env.rollout(env, pol, seed=seed)
    return {
        "algorithm": alg,
        "backend": backend,
        "seed": seed,
        "rule": rule,
        "avg_idleness": s["avg_idleness"],
        "worst_idleness": s["worst_idleness"],
        "abandoned": s["legs_abandoned"],
        "redrawn": pol.abandon_redraws,
        "length_goals": getattr(pol, "length_goals", 0),
        "skipped": getattr(pol, "skipped", 0),
    }


def _cell(vals: list[float]) -> str:
    m = statistics.fmean(vals)
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{m:.1f} ± {sd:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--backends", default="events,navground")
    ap.add_argument("--algorithms", default=",".join(ALGS))
    ap.add_argument("--fidelity", default="ros")
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    algs = [a for a in args.algorithms.split(",") if a]
    backends = [b for b in args.backends.split(",") if b]
    seeds = range(args.seeds)

    def run(jobs):
        if args.workers > 1:
            with ProcessPoolExecutor(args.workers) as ex:
                return list(ex.map(one, jobs))
        return [one(j) for j in jobs]

    first = run(
        [
            (a, b, s, "decide", args.fidelity, args.duration)
            for a in algs
            for b in backends
            for s in seeds
        ]
    )
    again = [r for r in first if r["abandoned"] > 0]
    second = run(
        [
            (r["algorithm"], r["backend"], r["seed"], "reference", args.fidelity, args.duration)
            for r in again
        ]
    )
    ref = {(r["algorithm"], r["backend"], r["seed"]): r for r in second}
    print(
        "| algorithm | backend | rule | runs (run twice) | abandons per run | avg idleness (s) "
        "| worst idleness (s) | goals redrawn | HPCC length goals | entries skipped |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for a in algs:
        for b in backends:
            dec = [r for r in first if r["algorithm"] == a and r["backend"] == b]
            both = [ref.get((a, b, r["seed"]), {**r, "rule": "reference"}) for r in dec]
            twice = sum(1 for r in dec if (a, b, r["seed"]) in ref)
            for rule, rows in (("decide", dec), ("reference", both)):
                print(
                    f"| {a} | {b} | {rule} | {len(rows)} ({twice}) "
                    f"| {_cell([r['abandoned'] for r in rows])} "
                    f"| {_cell([r['avg_idleness'] for r in rows])} "
                    f"| {_cell([r['worst_idleness'] for r in rows])} "
                    f"| {sum(r['redrawn'] for r in rows) if rule == 'reference' else '-'} "
                    f"| {sum(r['length_goals'] for r in rows) if rule == 'reference' else '-'} "
                    f"| {sum(r['skipped'] for r in rows) if rule == 'reference' else '-'} |"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
