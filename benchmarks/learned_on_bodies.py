"""The shipped learned models on bodies: ``backend="navground"`` against the ten classics.

    python benchmarks/learned_on_bodies.py [--seeds 5] [--models examples/models/a,...]
        [--classics RAND,CR,...] [--duration 3600] [--backend navground] [--json out.jsonl]

Cumberland, 8 robots, the reference settings (``fidelity="ros"``, start vertices 30, 0, 12,
22, 33, 4, 26, 6, anomaly at vertex 30, 3600 s), seeds 0..N-1.  Each model runs at 0 % noise
(the three idleness metrics) and at 10 % noise (the F-score): a model reads its robots' own
beliefs, so its patrol may depend on the noise.  Each classic runs once, at 10 % noise: the
classics ignore beliefs, so their idleness is the same at every noise level.  Models run
deterministically (the greedy action) through :func:`agents.evaluate.evaluate`, which
applies the model's saved config under the overrides above.  Prints a Markdown table of the
means ± one standard deviation over the seeds, ranked by time-averaged idleness, with the CPU
seconds each row took.  Needs the optional extras ``nav`` and the learning ones.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

CLASSICS = ("RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS", "DTAG", "DTAP")
REFERENCE = dict(
    n_robots=8,
    fidelity="ros",
    duration=3600.0,
    start_vertices=(30, 0, 12, 22, 33, 4, 26, 6),
    anomalies=(30,),
)
METRICS = ("time_avg_idleness", "avg_idleness", "worst_idleness")


def model_rows(path: str, seeds: list[int], backend: str, duration: float) -> dict:
    from agents.evaluate import evaluate

    kw = {**REFERENCE, "duration": duration, "backend": backend}
    t = time.process_time()
    quiet = evaluate(path, "cumberland", seeds, **kw, noise=0.0)
    noisy = evaluate(path, "cumberland", seeds, **kw, noise=0.1)
    cpu = time.process_time() - t
    return {
        "name": Path(path).name,
        **{m: [s[m] for s in quiet] for m in METRICS},
        "f_score": [s["f_score"] for s in noisy],
        "abandoned": [s["legs_abandoned"] for s in quiet],
        "cpu": cpu,
    }


def classic_rows(name: str, seeds: list[int], backend: str, duration: float) -> dict:
    import baselines
    import patrol_env

    pol = baselines.make(name)
    env = patrol_env.make(
        "cumberland",
        **{**REFERENCE, "duration": duration},
        backend=backend,
        noise=0.1,
        action_mode=pol.action_mode,
    )
    t = time.process_time()
    out = [patrol_env.rollout(env, pol, seed=s) for s in seeds]
    cpu = time.process_time() - t
    return {
        "name": name,
        **{m: [s[m] for s in out] for m in METRICS},
        "f_score": [s["f_score"] for s in out],
        "abandoned": [s["legs_abandoned"] for s in out],
        "cpu": cpu,
    }


def _cell(vals: list[float], digits: int = 1) -> str:
    m = statistics.fmean(vals)
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{m:.{digits}f} ± {sd:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument(
        "--models", default=None, help="comma list, or none (default: examples/models/*)"
    )
    ap.add_argument("--classics", default=",".join(CLASSICS), help="comma list, or none")
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--backend", default="navground")
    ap.add_argument("--json", default=None, help="append each row as a JSON line here")
    ap.add_argument("--table", default=None, help="print the table of these JSON lines only")
    args = ap.parse_args(argv)
    if args.table:
        with open(args.table) as fh:
            print_table([json.loads(line) for line in fh if line.strip()])
        return 0
    seeds = list(range(args.seeds))
    here = Path(__file__).resolve().parent.parent / "examples" / "models"
    if args.models is None:
        models = sorted(str(p) for p in here.iterdir())
    else:
        models = [m for m in args.models.split(",") if m and m != "none"]
    rows = []
    jobs = [("model", m) for m in models if m] + [
        ("classic", c) for c in args.classics.split(",") if c and c != "none"
    ]
    for kind, what in jobs:
        fn = model_rows if kind == "model" else classic_rows
        row = {"kind": kind, **fn(what, seeds, args.backend, args.duration)}
        rows.append(row)
        if args.json:
            with open(args.json, "a") as fh:
                fh.write(json.dumps(row) + "\n")
    print_table(rows)
    return 0


def print_table(rows: list[dict]) -> None:
    rows = sorted(rows, key=lambda r: statistics.fmean(r["time_avg_idleness"]))
    print(
        "| rank | policy | time-avg idleness (s) | avg idleness (s) | worst idleness (s) "
        "| F at 0.1 noise | legs abandoned | CPU s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows, 1):
        print(
            f"| {k} | {r['name']}{' (model)' if r['kind'] == 'model' else ''} "
            f"| {_cell(r['time_avg_idleness'])} | {_cell(r['avg_idleness'])} "
            f"| {_cell(r['worst_idleness'])} | {_cell(r['f_score'], 4)} "
            f"| {_cell(r['abandoned'])} | {r['cpu']:.0f} |"
        )


if __name__ == "__main__":
    raise SystemExit(main())
