"""The ten classics under both motion backends: cumberland, 8 robots, the reference settings.

    python benchmarks/backends_side_by_side.py [--seeds 5] [--fidelity ros] [--noise 0.1]
        [--duration 3600] [--algorithms CR,HCR] [--workers 1]
        [--backends events,navground] [--set lane_widths=plans]

Per algorithm and backend (``events``, ``navground``), the mean over the seeds (and the
spread, one standard deviation) of: average and worst idleness, time lost to meetings (the
event model's blocked and stopped time; under navground the time stopped by the interference
rule and the controller layer, not the slowing of bodies that pass without stopping), legs abandoned,
near-contacts (a pair of bodies closer than two robot radii; measured by the navground
backend only), lambda2 (the algebraic connectivity of the exchange network) and the F-score
at the given noise (the idleness does not depend on it: the classics ignore beliefs).  Prints
the Markdown table of docs/model.md, "The navground backend".  Needs the optional extra
``nav``.  ``--set name=value,...`` adds options to every run (e.g. ``lane_widths=plans``, the
event simulator's single-lane classes from the planned paths).
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor

COLUMNS = ("avg_idleness", "worst_idleness", "lost", "abandoned", "near_contacts", "lambda2", "f")


def one(job: tuple) -> dict:
    import baselines
    import patrol_env

    alg, backend, seed, fidelity, noise, duration, extra = job
    pol = baselines.make(alg)
    env = patrol_env.make(
        "cumberland",
        n_robots=8,
        fidelity=fidelity,
        backend=backend,
        noise=noise,
        duration=duration,
        action_mode=pol.action_mode,
        anomalies=(30,),
        **extra,
    )
    s = patrol_env.rollout(env, pol, seed=seed)
    sim = env.sim
    bodies = getattr(sim, "bodies", None)
    return {
        "algorithm": alg,
        "backend": backend,
        "seed": seed,
        "avg_idleness": s["avg_idleness"],
        "worst_idleness": s["worst_idleness"],
        "lost": float(sum(sim.lost)),
        "abandoned": float(sum(sim.aborted)),
        "near_contacts": float(bodies.near_contacts) if bodies is not None else None,
        "lambda2": s["algebraic_connectivity"],
        "f": s["f_score"],
    }


def _cell(rows: list[dict], key: str) -> str:
    vals = [r[key] for r in rows if r[key] is not None]
    if not vals:
        return "n/a"
    m = statistics.fmean(vals)
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{m:.3g} ± {sd:.2g}" if key in ("lambda2", "f") else f"{m:.1f} ± {sd:.1f}"


def main(argv: list[str] | None = None) -> int:
    import baselines

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--fidelity", default="ros")
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--algorithms", default=",".join(baselines.ALGORITHMS))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--backends", default="events,navground")
    ap.add_argument("--set", default="", help="name=value,... added to every run's options")
    args = ap.parse_args(argv)
    algs = [a for a in args.algorithms.split(",") if a]
    backends = [b for b in args.backends.split(",") if b]
    extra = dict(item.split("=", 1) for item in args.set.split(",") if item)
    jobs = [
        (a, b, s, args.fidelity, args.noise, args.duration, extra)
        for a in algs
        for b in backends
        for s in range(args.seeds)
    ]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            rows = list(ex.map(one, jobs))
    else:
        rows = [one(j) for j in jobs]
    head = (
        "| algorithm | backend | avg idleness (s) | worst idleness (s) | time lost to meetings "
        "(s) | legs abandoned | near-contacts | lambda2 | F at "
        f"{args.noise:g} noise |"
    )
    print(head)
    print("|" + "---|" * 9)
    for a in algs:
        for b in backends:
            sel = [r for r in rows if r["algorithm"] == a and r["backend"] == b]
            print(f"| {a} | {b} | " + " | ".join(_cell(sel, k) for k in COLUMNS) + " |")
    print(
        f"\ncumberland, 8 robots, fidelity {args.fidelity}, {args.duration:g} s, seeds "
        f"0..{args.seeds - 1}, anomaly at vertex 30{', ' + args.set if args.set else ''}; "
        "mean ± one standard deviation"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
