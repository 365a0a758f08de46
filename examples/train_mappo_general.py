"""Train one MAPPO policy across maps and fault conditions on the honest observation.

    python examples/train_mappo_general.py --out runs/mappo_general --minutes 30
    python examples/train_mappo_general.py --out runs/smoke --max-frames 20000   # a smoke test

The map mix and the conditions are fixed here, chosen from the targets and the maps' sizes
before any training or evaluation (docs/results/learned-honest.md, "One policy across maps and
faults"):

* cumberland with 8 robots at the reference settings (start vertices, anomaly at 30): the map
  the single-map targets are judged on, weight 2 (two batches per visit of the rotation);
* cumberland with 6 robots (the ``resilience`` preset's team size; default start vertices);
* ``DIAG_labs`` (27 vertices, a real floor plan) with 6 robots;
* two random-geometric maps of 50 and 70 vertices at the held-out split's density, with
  generator seeds that are not the split's (``patrol_env.maps.heldout.HELDOUT_GENERATED``;
  checked below), 8 robots: the held-out maps are 35-163 vertices, evaluated with 8 robots.

The conditions are three of the ``resilience`` preset's (``patrol_env.study.spec``): none,
``failures`` (robot 2 stops at 300 s, robot 4 at 1100 s) and ``loss_0.5`` (message and exchange
loss 0.5); ``loss_0.9`` and ``both`` are left for evaluation as unseen conditions.  Every
condition runs on every map.  The generated maps are written as ``.graph`` files into
``--maps-dir`` (default the shipped model's ``maps`` folder), so that the saved config names
them by a path inside the model.  The reward is the honest single-map model's: idleness plus
the average-idleness term with weight 0.55 (``agents.mappo_reward``); the episodes last 3600 s;
the actor reads ``obs_knowledge="channels"``, the critics the full ``state()``.  No checkpoint
is selected: the model is the run's last actor.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODEL_DIR = ROOT / "examples" / "models" / "mappo_general_honest"

#: generated training maps: file stem -> random_geometric parameters (the split's density:
#: 30 points per 40 m x 40 m)
GENERATED = {
    "rg50_train": {"n": 50, "seed": 5002, "size": round(40.0 * math.sqrt(50 / 30.0), 1)},
    "rg70_train": {"n": 70, "seed": 7002, "size": round(40.0 * math.sqrt(70 / 30.0), 1)},
}
#: the resilience preset's conditions trained on
CONDITIONS = ("none", "failures", "loss_0.5")


def write_maps(folder: Path) -> dict[str, str]:
    """Write the generated training maps into ``folder``; their paths by stem."""
    from patrol_env.maps.builtin import builtin_map
    from patrol_env.maps.heldout import HELDOUT_GENERATED
    from patrol_env.maps.patrolling_sim import save_graph

    held = {(g, p.get("n"), p.get("seed")) for g, p in HELDOUT_GENERATED.values()}
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for stem, params in GENERATED.items():
        if ("random_geometric", params["n"], params["seed"]) in held:
            raise ValueError(f"{stem}: a held-out map's generator and seed")
        path = folder / f"{stem}.graph"
        save_graph(builtin_map("random_geometric", **params), path)
        out[stem] = str(path)
    return out


def config(maps_dir: Path, **kw):
    """The run's :class:`agents.mappo.MappoConfig` (``kw``: budget and other fields)."""
    from agents.mappo import MappoConfig
    from patrol_env.study.spec import REFERENCE, RESILIENCE_CONDITIONS

    paths = write_maps(maps_dir)
    ref = {k: REFERENCE[k] for k in ("start_vertices", "anomalies")}
    return MappoConfig(
        map="cumberland",
        n_robots=8,
        env_options={
            "fidelity": REFERENCE["fidelity"],
            "duration": REFERENCE["duration"],
            "obs_knowledge": "channels",
        },
        obs="graph",
        maps=(
            {"map": "cumberland", "n_robots": 8, "weight": 2, "env_options": ref},
            {"map": "cumberland", "n_robots": 6},
            {"map": "DIAG_labs", "n_robots": 6},
            {"map": paths["rg50_train"], "n_robots": 8},
            {"map": paths["rg70_train"], "n_robots": 8},
        ),
        variants=tuple(RESILIENCE_CONDITIONS[c] for c in CONDITIONS),
        reward_interval_weight=0.55,
        **kw,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="runs/mappo_general")
    p.add_argument("--maps-dir", default=str(MODEL_DIR / "maps"))
    p.add_argument("--minutes", type=float, default=30.0, help="wall-time budget")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--checkpoint-minutes", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    from agents.mappo import save_model, train_mappo

    cfg = config(
        Path(a.maps_dir),
        minutes=a.minutes,
        max_frames=a.max_frames,
        checkpoint_minutes=a.checkpoint_minutes,
        seed=a.seed,
    )
    res = train_mappo(cfg, a.out, log=lambda row: print(json.dumps(row), flush=True))
    save_model(
        cfg, res["actor"], a.out, extra={"frames": res["frames"], "wall_time": res["seconds"]}
    )
    print(json.dumps({"frames": res["frames"], "seconds": res["seconds"], "out": a.out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
