"""Pick a training run's checkpoint on held-out validation seeds against the classic baselines.

Every checkpoint of a run (``checkpoints/model_*_steps.zip`` and the final ``model.zip``) is run
on validation seeds, which must differ from the seeds of the final evaluation, at noise 0
(time-averaged, average and worst idleness) and at ``--f-noise`` (F-score), beside the classic
baselines on the same seeds.  For each of the four metrics the checkpoint's *relative margin*
over the best baseline on that metric is

* idleness metrics (lower is better): ``(best - model) / best``;
* F-score (higher is better): ``(model - best) / (1 - best)``, the share of the best baseline's
  error that the model removes (F is close to 1, so a plain ratio would hide differences);

and the selected checkpoint is the one with the largest *smallest* margin (the one that beats the
best baseline on every metric by the most, or misses by the least).  Prints one row per checkpoint
and writes ``selection.json`` in the run directory.  The rule is fixed here, before any final
evaluation; only validation seeds are read.

Example (cumberland at the reference settings; validation seeds 100-109, the final evaluation
uses 0-19)::

    python examples/select_checkpoint.py runs/graph_cumberland_vs --map cumberland \\
        --robots 8 --fidelity ros --start-vertices 30 0 12 22 33 4 26 6 --anomalies 30 \\
        --duration 3600 --seeds 100-109
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from agents.evaluate import eval_config, evaluate_baseline, run_model
from baselines import CLASSIC
from patrol_env.cliargs import ArgumentError, parse_seeds

#: (metric, lower is better)
TARGETS = (
    ("time_avg_idleness", True),
    ("avg_idleness", True),
    ("worst_idleness", True),
    ("f_score", False),
)


def checkpoints(run: Path) -> list[Path]:
    """The run's checkpoints by step count, then its final model."""
    found = []
    for p in (run / "checkpoints").glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", p.name)
        if m:
            found.append((int(m.group(1)), p))
    out = [p for _, p in sorted(found)]
    if (run / "model.zip").is_file():
        out.append(run / "model.zip")
    if not out:
        raise FileNotFoundError(f"{run}: no checkpoints/model_*_steps.zip and no model.zip")
    return out


def means(summaries_0: list[dict], summaries_f: list[dict]) -> dict[str, float]:
    """Mean of each target metric: idleness at noise 0, F at the F noise."""
    out = {}
    for name, _ in TARGETS:
        rows = summaries_f if name == "f_score" else summaries_0
        vals = [float(s[name]) for s in rows if s.get(name) is not None]
        out[name] = sum(vals) / len(vals) if vals else float("nan")
    return out


def margins(model: dict[str, float], best: dict[str, float]) -> dict[str, float]:
    """Relative margin over the best baseline per metric (positive: the model is better)."""
    out = {}
    for name, lower in TARGETS:
        b, x = best[name], model[name]
        if lower:
            out[name] = (b - x) / b
        else:
            out[name] = (x - b) / (1.0 - b) if b < 1.0 else (0.0 if x >= b else -1.0)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, help="training directory (with checkpoints/)")
    p.add_argument("--map", required=True)
    p.add_argument("--robots", type=int)
    p.add_argument("--fidelity")
    p.add_argument("--start-vertices", nargs="+", type=int)
    p.add_argument("--anomalies", nargs="+", type=int)
    p.add_argument("--duration", type=float)
    p.add_argument("--seeds", default="100-109", help="validation seeds (not the final ones)")
    p.add_argument("--f-noise", type=float, default=0.1)
    p.add_argument("--baselines", default=",".join(CLASSIC))
    args = p.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ArgumentError as e:
        p.error(str(e))
    over = {
        k: v
        for k, v in (
            ("n_robots", args.robots),
            ("fidelity", args.fidelity),
            ("duration", args.duration),
        )
        if v is not None
    }
    if args.start_vertices:
        over["start_vertices"] = tuple(args.start_vertices)
    if args.anomalies:
        over["anomalies"] = tuple(args.anomalies)
    models = checkpoints(args.run)
    the_map, cfg0 = eval_config(str(models[-1]), args.map, noise=0.0, **over)
    cfg_f = cfg0.replace(noise=args.f_noise)
    base = {}
    for name in [b.strip().upper() for b in args.baselines.split(",") if b.strip()]:
        base[name] = means(
            evaluate_baseline(name, the_map, cfg0, seeds),
            evaluate_baseline(name, the_map, cfg_f, seeds),
        )
    best = {}
    for name, lower in TARGETS:
        pick = (min if lower else max)(base, key=lambda b: base[b][name])
        best[name] = base[pick][name]
        print(f"best baseline on {name}: {pick} {best[name]:.4g}")
    rows = []
    for path in models:
        m = means(
            run_model(str(path), the_map, cfg0, seeds), run_model(str(path), the_map, cfg_f, seeds)
        )
        mg = margins(m, best)
        rows.append({"model": str(path), **m, "margins": mg, "min_margin": min(mg.values())})
        print(
            f"{path.name:28s} "
            + "  ".join(f"{k} {m[k]:.4g} ({mg[k]:+.3f})" for k, _ in TARGETS)
            + f"  min {min(mg.values()):+.3f}",
            flush=True,
        )
    chosen = max(rows, key=lambda r: r["min_margin"])
    print(f"selected: {chosen['model']} (smallest margin {chosen['min_margin']:+.3f})")
    (args.run / "selection.json").write_text(
        json.dumps(
            {
                "seeds": seeds,
                "f_noise": args.f_noise,
                "best_baseline": best,
                "baselines": base,
                "checkpoints": rows,
                "selected": chosen["model"],
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
