"""The recorded 2014 patrolling_sim runs on ``grid`` against the simulator (docs/model.md, "The
2014 recorded runs").

    python benchmarks/fidelity_grid2014.py [--seeds 20] [--workers 2] [--fidelity ros_2014]
                                           [--backend events|navground]
                                           [--set FIELD=VALUE ...] [--pairs CR:4,HCR:8]
                                           [--variant NAME:FIELD=VALUE[,FIELD=VALUE] ...]
                                           [--max-duration 7200] [--data DIR] [--check]

Runs every recorded algorithm/team pair (CGG, CR, HCR, HPCC, GBS, SEBS with 4 robots; CR, HCR,
HPCC with 8) on the patrolling_sim ``grid`` map with the preset (default ``ros_2014``), the
2014 start poses (``params_2014/initial_poses.txt``, nearest vertex) and no noise; each run
ends by the 2014 monitor's convergence rule (:class:`patrol_env.sim.metrics.MonitorCycles`:
a block at each completed patrol cycle, stop at >= 10 cycles with the average idleness changed
by <= 2.5 % since the previous block).  Prints per pair the recorded and the simulated average
idleness, median idleness and interferences per minute (from the final block), their ratio,
and whether the simulated mean lies inside the recorded runs' range.

The recorded runs are read at run time from ``../shared/reference-data/
patrolling_sim_grid_2014/cycles.csv`` (never copied into the repository); without it the
benchmark says so and stops.  ``--check`` compares cycles.csv with the raw monitor files in
``raw/`` and the README's table first.  ``--backend navground`` runs the
pairs on bodies (the optional extra ``nav``; the same as ``--set backend=navground``).
``--set`` changes any PatrolConfig field on top of the preset (repeatable); ``--variant`` runs the pairs again with more fields (repeatable) and
prints a summary of all, e.g. an ablation: ``--variant no-block:blocking=none --variant
ros-rule:interference_mode=ros``.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from patrol_env.maps import PACKAGED_MAP_DIR

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "reference-data" / "patrolling_sim_grid_2014"
#: the patrolling_sim grid (packaged with patrol_env; not the built-in `grid` map)
MAP = PACKAGED_MAP_DIR / "grid.graph"
#: the recorded pairs the project has algorithms for (MSP is not one of them)
PAIRS = (
    ("CGG", 4),
    ("CR", 4),
    ("HCR", 4),
    ("HPCC", 4),
    ("GBS", 4),
    ("SEBS", 4),
    ("CR", 8),
    ("HCR", 8),
    ("HPCC", 8),
)
MIN_CYCLES = 10


# ---- the recorded runs ---------------------------------------------------------------------


def recorded_runs(data: Path) -> dict[tuple[str, int], list[dict]]:
    """Final block of every complete recorded run (>= MIN_CYCLES cycles), per (alg, robots).

    A run is a sequence of blocks with rising cycle numbers: a block whose cycle does not
    exceed the previous one starts a new run (cycles.csv numbers a one-block aborted run
    together with the next one in two files, which this split separates)."""
    runs: dict[tuple[str, int], list[list[dict]]] = {}
    with open(data / "cycles.csv", newline="") as f:
        for row in csv.DictReader(f):
            _, alg, n = row["file"].split("_")
            key = (alg, int(n))
            row = {k: (v if k == "file" else float(v)) for k, v in row.items()}
            seq = runs.setdefault(key, [])
            if not seq or row["cycle"] <= seq[-1][-1]["cycle"]:
                seq.append([])
            seq[-1].append(row)
    out = {}
    for key, seq in runs.items():
        finals = [r[-1] for r in seq if r[-1]["cycle"] >= MIN_CYCLES]
        for b in finals:
            b["per_minute"] = b["interferences"] / b["time_elapsed"] * 60.0
        out[key] = finals
    return out


def parse_raw(path: Path) -> list[dict]:
    """The blocks of one raw monitor file (tab-separated text despite the .xls name)."""
    names = {
        "Worst Avg Graph Idl": "worst_avg_node_idl",
        "Avg Avg Graph Idl": "avg_graph_idl",
        "Median Avg Graph Idl": "median_graph_idl",
        "StdDev Avg Graph Idl": "std_graph_idl",
        "Worst Idl": "worst_idl",
        "Interferences": "interferences",
        "Time Elapsed": "time_elapsed",
    }
    blocks = []
    for part in path.read_text().split("Complete Patrol Cycles:")[1:]:
        lines = part.strip().splitlines()
        b = {"cycle": float(lines[0]), "n_vertices": 0.0}
        for line in lines[1:]:
            cells = line.split("\t")
            if len(cells) == 4 and cells[0].isdigit():
                b["n_vertices"] += 1
            elif len(cells) == 2 and cells[0] in names:
                b[names[cells[0]]] = float(cells[1])
        blocks.append(b)
    return blocks


def check_data(data: Path, recorded: dict) -> list[str]:
    """cycles.csv against raw/ (every block, every figure) and the README's table (runs, mean
    average idleness, mean median, interferences per minute); the lines to print."""
    out = []
    raw = sorted((data / "raw").glob("grid_*.xls"))
    with open(data / "cycles.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if raw:
        blocks = [(p.stem, b) for p in raw for b in parse_raw(p)]
        bad = 0
        if len(blocks) != len(rows):
            out.append(f"cycles.csv has {len(rows)} blocks, raw/ {len(blocks)}")
        for (stem, b), row in zip(blocks, rows):
            if row["file"] != stem:
                bad += 1
                continue
            for k, v in b.items():
                if abs(float(row[k]) - v) > 1e-6 * max(1.0, abs(v)):
                    bad += 1
        out.append(f"cycles.csv against raw/: {len(rows)} blocks, {bad} differing values")
    else:
        out.append("raw/ not present: cycles.csv not checked against the monitor files")
    readme = (data / "README.md").read_text() if (data / "README.md").is_file() else ""
    table = re.findall(
        r"^\| (\w+) (\d+) \| (\d+) \| ([\d.]+)[^|]*\| ([\d.]+) \| ([\d.]+) \|$", readme, flags=re.M
    )
    for alg, n, runs, avg, med, rate in table:
        finals = recorded.get((alg, int(n)), [])
        mine = (
            (
                len(finals),
                statistics.mean(b["avg_graph_idl"] for b in finals),
                statistics.mean(b["median_graph_idl"] for b in finals),
                statistics.mean(b["per_minute"] for b in finals),
            )
            if finals
            else None
        )
        ok = (
            mine is not None
            and mine[0] == int(runs)
            and all(round(x, 1) == float(y) for x, y in zip(mine[1:], (avg, med, rate)))
        )
        if not ok:
            out.append(
                f"README table {alg} {n}: {runs} runs, {avg} / {med} / {rate}; "
                f"from cycles.csv: {mine}"
            )
    if table:
        out.append(f"README table: {len(table)} rows checked against cycles.csv")
    return out


# ---- the simulated runs --------------------------------------------------------------------


def one(job: tuple) -> dict:
    """One run of ``alg`` with ``n`` robots, ended by the 2014 monitor's convergence rule."""
    import baselines
    import patrol_env
    from patrol_env.maps.patrolling_sim import (
        load_graph,
        read_initial_poses,
        start_vertices_from_poses,
    )
    from patrol_env.sim.metrics import MonitorCycles

    alg, n, seed, fidelity, sets, max_duration, poses_file = job
    t0 = time.perf_counter()
    graph = load_graph(MAP)
    starts = start_vertices_from_poses(graph, read_initial_poses(poses_file, f"grid_{n}"))
    pol = baselines.make(alg)
    opts = {
        "fidelity": fidelity,
        "n_robots": n,
        "start_vertices": starts,
        "noise": 0.0,
        "duration": max_duration,
        "record_trajectories": True,
        **sets,
    }
    env = patrol_env.make(str(MAP), action_mode=pol.action_mode, **opts)
    base = env.unwrapped
    obs, infos = env.reset(seed=seed)
    pol.reset(env, seed=seed)
    if not getattr(pol, "needs_observations", True):
        base.step_mode = "light"
    mon = MonitorCycles(graph.n_vertices, min_cycles=MIN_CYCLES)
    log = base.sim.visit_log
    k = 0
    intf = None
    while env.agents and not mon.converged:
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
        for t, _, v in log[k:]:
            if t > 0.0:  # the start placements at t = 0 are no goals reached
                mon.visit(t, v)
                if mon.converged:
                    break
        k = len(log)
        if mon.converged:
            intf = int(sum(base.sim.interference))
    final = mon.converged_at or (mon.blocks[-1] if mon.blocks else None)
    if intf is None:
        intf = int(sum(base.sim.interference))
    out = {
        "alg": alg,
        "n": n,
        "seed": seed,
        "converged": mon.converged,
        "cycles": mon.cycles,
        "wall": time.perf_counter() - t0,
    }
    if final is not None:
        out.update(
            avg=final["avg"],
            median=final["median"],
            time=final["time"],
            per_minute=intf / final["time"] * 60.0,
        )
    return out


def parse_sets(items: list[str]) -> dict:
    sets = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            sets[k.strip()] = json.loads(v)
        except ValueError:
            sets[k.strip()] = v
    return sets


def _cell(sim: list[float], rec: list[float]) -> str:
    """``rec (min-max) | sim ± sd | ratio | inside``."""
    r = statistics.mean(rec)
    s = statistics.mean(sim)
    sd = statistics.stdev(sim) if len(sim) > 1 else 0.0
    spread = f"{min(rec):.1f}-{max(rec):.1f}" if len(rec) > 1 else "1 run"
    inside = "n/a" if len(rec) < 2 else "yes" if min(rec) <= s <= max(rec) else "no"
    return f"{r:.1f} ({spread}) | {s:.1f} ± {sd:.1f} | {s / r:.2f} | {inside}"


def table(rows: list[dict], recorded: dict, pairs) -> str:
    head = (
        "| pair | runs rec / sim (converged) | avg idl rec (range) | sim | ratio | inside | "
        "median rec (range) | sim | ratio | inside | interf/min rec (range) | sim | ratio "
        "| inside | sim cycles, time (s) |"
    )
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for alg, n in pairs:
        rec = recorded.get((alg, n), [])
        rs = [r for r in rows if r["alg"] == alg and r["n"] == n and "avg" in r]
        conv = sum(r["converged"] for r in rs)
        if not rec or not rs:
            out.append(f"| {alg} {n} | {len(rec)} / {len(rs)} | (no data) |")
            continue
        cells = [
            _cell([r[k] for r in rs], [b[c] for b in rec])
            for k, c in (
                ("avg", "avg_graph_idl"),
                ("median", "median_graph_idl"),
                ("per_minute", "per_minute"),
            )
        ]
        out.append(
            f"| {alg} {n} | {len(rec)} / {len(rs)} ({conv}) | "
            + " | ".join(cells)
            + f" | {statistics.mean(r['cycles'] for r in rs):.1f}, "
            f"{statistics.mean(r['time'] for r in rs):.0f} |"
        )
    return "\n".join(out)


def summary(results: dict[str, list[dict]], recorded: dict, pairs) -> str:
    """One row per pair: recorded, then each variant's mean average idleness / rate."""
    head = "| pair | recorded | " + " | ".join(f"`{k}`" for k in results) + " |"
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for alg, n in pairs:
        rec = recorded.get((alg, n), [])
        cells = [
            f"{statistics.mean(b['avg_graph_idl'] for b in rec):.1f} / "
            f"{statistics.mean(b['per_minute'] for b in rec):.1f}"
            if rec
            else "-"
        ]
        for rows in results.values():
            rs = [r for r in rows if r["alg"] == alg and r["n"] == n and "avg" in r]
            cells.append(
                f"{statistics.mean(r['avg'] for r in rs):.1f} / "
                f"{statistics.mean(r['per_minute'] for r in rs):.1f}"
                if rs
                else "-"
            )
        out.append(f"| {alg} {n} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fidelity", default="ros_2014")
    ap.add_argument("--backend", default=None, help='"events" (default) or "navground"')
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a PatrolConfig field on top of the preset (repeatable)",
    )
    ap.add_argument(
        "--pairs",
        default=",".join(f"{a}:{n}" for a, n in PAIRS),
        help="ALG:ROBOTS,... (default: the nine recorded pairs)",
    )
    ap.add_argument(
        "--max-duration",
        type=float,
        default=7200.0,
        help="episode cap (s) for runs that do not converge",
    )
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument(
        "--check",
        action="store_true",
        help="check cycles.csv against raw/ and the README's table first",
    )
    ap.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME:FIELD=VALUE[,FIELD=VALUE...]",
        help="also run the pairs with these fields on top of --set (repeatable; "
        "an ablation: each mechanism alone, all together); prints each "
        "variant's table and one summary of all",
    )
    args = ap.parse_args()
    data = Path(args.data)
    if not (data / "cycles.csv").is_file():
        print(
            f"skipped: the recorded 2014 runs are not at {data / 'cycles.csv'} "
            f"(../shared/reference-data/patrolling_sim_grid_2014)"
        )
        return
    if not MAP.is_file():
        print(f"skipped: the patrolling_sim grid map is not at {MAP}")
        return
    poses = data / "params_2014" / "initial_poses.txt"
    if not poses.is_file():
        print(f"skipped: the 2014 start poses are not at {poses}")
        return
    pairs = []
    for item in args.pairs.split(","):
        a, n = item.strip().split(":")
        pairs.append((a, int(n)))
    sets = parse_sets(args.set)
    if args.backend is not None:
        sets["backend"] = args.backend
    variants = {args.fidelity: sets}
    for v in args.variant:
        name, _, body = v.partition(":")
        if not name or not body:
            raise SystemExit(f"--variant expects NAME:FIELD=VALUE[,...], got {v!r}")
        variants[name] = {**sets, **parse_sets(body.split(","))}
    from patrol_env.config import PatrolConfig

    for vs in variants.values():  # a misspelt field or bad value stops here
        PatrolConfig(**{"fidelity": args.fidelity, **vs})
    recorded = recorded_runs(data)
    if args.check:
        for line in check_data(data, recorded):
            print(line)
    results = {}
    for name, vs in variants.items():
        jobs = [
            (a, n, s, args.fidelity, vs, args.max_duration, poses)
            for a, n in pairs
            for s in range(args.seeds)
        ]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as ex:
            rows = list(ex.map(one, jobs))
        wall = time.perf_counter() - t0
        results[name] = rows
        print(
            f"\n{len(jobs)} runs on grid ({name}), fidelity {args.fidelity}"
            + (f", set {vs}" if vs else "")
            + f", {args.seeds} seeds, {wall:.0f} s wall "
            f"({args.workers} workers, shared machine); not converged within "
            f"{args.max_duration:g} s: {sum(not r['converged'] for r in rows)}\n"
        )
        print(table(rows, recorded, pairs))
    if len(results) > 1:
        print("\nsimulated average idleness (s) / interferences per minute\n")
        print(summary(results, recorded, pairs))


if __name__ == "__main__":
    main()
