"""Benchmark: the reference study (docs/study.md, The reference preset: 10 algorithms x 4 noise levels x 20 seeds = 800 runs
of 3600 s on cumberland, 8 robots) on the local process pool.

    python benchmarks/bench_study.py                     # the full 800 runs, 2 workers
    python benchmarks/bench_study.py --subset 40         # the first 40 jobs (seed 0 of every
                                                         # algorithm x noise), extrapolated
    python benchmarks/bench_study.py --map PATH --workers 2 --json

Jobs run in study order (seeds outermost), so a subset of k * 40 jobs holds k seeds of every
(algorithm, noise) pair and the linear extrapolation to 800 runs is balanced.  Each run uses a
fresh temporary database unless ``--db`` is given.  Algorithms whose module does not import yet
are left out (and named).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from patrol_env.study import StudySpec, load_results, preset, run_study  # noqa: E402
from patrol_env.study.spec import available_algorithms  # noqa: E402

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map
TARGET_S = 60.0  # target for the 800 runs on 2 workers (docs/performance.md, Current figures)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--map", default=str(DEFAULT_MAP), help="map name or .graph path")
    p.add_argument("--subset", type=int, help="run only the first N jobs and extrapolate")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--db", help="results database (default: a temporary file)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    if not Path(args.map).is_file():
        print(f"map {args.map} not found; pass --map PATH to cumberland.graph", file=sys.stderr)
        return 2

    # the preset's algorithms (the ten classic ones), minus any whose module does not import
    d = preset("reference", map=args.map)
    ok = set(available_algorithms())
    algs = [a for a in d["algorithms"] if a in ok]
    missing = [a for a in d["algorithms"] if a not in ok]
    d["algorithms"] = tuple(algs)
    spec = StudySpec.from_dict(d)
    total = spec.n_jobs
    n = min(total, args.subset) if args.subset else total
    with tempfile.TemporaryDirectory() as tmp:
        db = args.db or str(Path(tmp) / "bench.sqlite")
        t0 = time.perf_counter()
        res = run_study(spec, db, workers=args.workers, quiet=True, limit=n)
        wall = time.perf_counter() - t0
        df = load_results(db, study=spec.name, status="done")
    ran = max(res.ran, 1)
    full = wall * total / ran
    per_alg = df.groupby("algorithm")["wall_time"].mean().round(3).to_dict()
    out = {
        "runs": res.ran,
        "failed": res.failed,
        "workers": args.workers,
        "wall_s": round(wall, 2),
        "runs_per_s": round(res.ran / wall, 2),
        "episode_mean_s": round(float(df["wall_time"].mean()), 3),
        "episode_cpu_mean_s": round(float(df["cpu_time"].mean()), 3),
        "full_study_cpu_bound_s": round(float(df["cpu_time"].mean()) * total / args.workers, 1),
        "full_study_runs": total,
        "full_study_s": round(full, 1),
        "extrapolated": n < total,
        "target_s": TARGET_S,
        "missing_algorithms": missing,
        "episode_mean_s_by_algorithm": per_alg,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"reference study: {res.ran} of {total} runs ({res.failed} failed) on "
        f"{args.workers} workers in {wall:.1f} s = {res.ran / wall:.2f} runs/s; "
        f"mean episode {out['episode_mean_s']:.3f} s wall, {out['episode_cpu_mean_s']:.3f} s "
        "CPU"
    )
    verb = "extrapolated" if n < total else "measured"
    print(
        f"full study ({total} runs): {full:.0f} s {verb} (target <= {TARGET_S:.0f} s); "
        f"{out['full_study_cpu_bound_s']:.0f} s if the {args.workers} cores were free "
        "(CPU time / workers)"
    )
    print(
        "mean episode wall time by algorithm (s): "
        + ", ".join(f"{a} {t}" for a, t in per_alg.items())
    )
    if missing:
        print(f"left out (not importable yet): {', '.join(missing)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
