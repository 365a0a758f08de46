"""The reference study (cumberland, 8 robots, ``ros``, 0 % noise) with and without the meetings
in narrow passages (docs/model.md, "Meetings in narrow passages"), and the sensitivity of the
knobs no reference pins.

    python benchmarks/congestion_study.py [--seeds 5] [--map PATH]
        [--set FIELD=VALUE ...]            # one configuration (repeatable fields)
        [--sweep]                          # the before/after and sensitivity table

Per algorithm: average idleness (s), interferences per run, time lost to meetings (s per
robot-hour), stalls per run, narrow-passage yields per run, recoveries per run, the
time-averaged idleness (s) and the vertices never revisited (the average idleness counts only
revisited vertices, so it can fall when robots stall).  "before"
switches the passage mechanisms off (``narrow_passages=False, planner_recovery=False``), which is the
``ros`` preset's episode without them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import warnings
from pathlib import Path

import baselines
import patrol_env
from patrol_env.rollout import rollout
from patrol_env.study.spec import REFERENCE

MAP = Path(__file__).resolve().parents[1].parent / "shared/maps/patrolling_sim/cumberland.graph"
CLASSIC = ("RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS", "DTAG", "DTAP")
COLS = (
    "avg_idleness",
    "interference",
    "meeting_time_per_robot_hour",
    "stalls",
    "narrow_yields",
    "recoveries",
    "time_avg_idleness",
    "vertices_not_revisited",
)
SWEEP = {
    "before": {"narrow_passages": False, "planner_recovery": False},
    "after": {},
    "no recovery": {"planner_recovery": False},
    "stall_p=0.05": {"stall_probability": 0.05},
    "stall_p=0.2": {"stall_probability": 0.2},
    "stall_p=1": {"stall_probability": 1.0},
    "stall_p=0.05 dead_robot": {"stall_probability": 0.05, "stall_mode": "dead_robot"},
    "stall_p=0.2 dead_robot": {"stall_probability": 0.2, "stall_mode": "dead_robot"},
}


def run(map_path: str, seeds: int, overrides: dict) -> dict[str, tuple[float, ...]]:
    out = {}
    for alg in CLASSIC:
        rows = []
        for s in range(seeds):
            policy = baselines.make(alg)
            env = patrol_env.make(
                map_path,
                **{**REFERENCE, "noise": 0.0, **overrides, "action_mode": policy.action_mode},
            )
            r = rollout(env, policy, seed=s)
            rows.append([float(r[c]) for c in COLS])
        out[alg] = tuple(statistics.fmean(col) for col in zip(*rows))
    return out


def show(tag: str, res: dict) -> None:
    print(f"## {tag}")
    print(
        "| alg | avg idleness s | interferences/run | lost s/robot-h | stalls/run | "
        "yields/run | recoveries/run | time-avg idleness s | vertices not revisited |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for alg, v in res.items():
        print(
            f"| {alg} | {v[0]:.1f} | {v[1]:.0f} | {v[2]:.0f} | {v[3]:.1f} | {v[4]:.1f} | "
            f"{v[5]:.1f} | {v[6]:.1f} | {v[7]:.1f} |"
        )


def main() -> int:
    warnings.filterwarnings("ignore")
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--map", default=str(MAP))
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--sweep", action="store_true")
    args = ap.parse_args()
    if args.sweep:
        for tag, ov in SWEEP.items():
            show(tag, run(args.map, args.seeds, ov))
        return 0
    ov = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        ov[k] = json.loads(v) if v[:1] in "0123456789-[{tfn" else v
    show(json.dumps(ov), run(args.map, args.seeds, ov))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
