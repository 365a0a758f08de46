"""Benchmark: cost per robot-second as the team grows (8 .. 128 robots).

For each map and team size, one random-neighbour episode is timed on the simulator core
(``core``) and through the full ``env.step`` (``step``: observations, infos, rewards), and
the cost is given per robot-second of simulated time (wall seconds / (robots x duration)),
so a flat column means cost linear in team size.  Maps: broughton (163 vertices, from
the packaged patrolling_sim maps) and the built-in 20 x 20 ``grid`` (400 vertices).

    python benchmarks/bench_scaling.py [--robots 8,16,32,64,128] [--duration 600]
                                       [--repeats 3] [--fidelity graph] [--code PATH ...]

``--code`` runs the same measurement on other checkouts of the package (e.g. a checkout of
main, to compare before/after): every checkout is imported in its own subprocess and the
checkouts are interleaved repeat by repeat, medians reported, so machine load hits them alike.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from patrol_env.maps import PACKAGED_MAP_DIR

HERE = Path(__file__).resolve()
BROUGHTON = PACKAGED_MAP_DIR / "broughton.graph"


def _maps() -> dict[str, tuple[str, dict]]:
    out = {}
    if BROUGHTON.exists():
        out["broughton"] = (str(BROUGHTON), {})
    out["grid20"] = ("grid", {"rows": 20, "cols": 20})
    return out


def measure(map_name: str, n: int, duration: float, fidelity: str) -> dict[str, float]:
    """One episode on the core and one through env.step: us per robot-second each."""
    import numpy as np

    import patrol_env
    from patrol_env.maps import builtin_map

    path, kw = _maps()[map_name]
    graph = builtin_map(path, **kw) if kw else path
    env = patrol_env.make(graph, n_robots=n, duration=duration, fidelity=fidelity)
    nb = env.unwrapped.graph.neighbors
    sim = env.unwrapped.sim
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    sim.reset(np.random.default_rng(0))
    while not sim.done:
        for i in list(sim.pending):
            k = nb[sim.vertex[i]]
            sim.decide(i, k[int(rng.random() * len(k))])
        sim.advance()
    core = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=0)
    while env.agents:
        acts = {}
        for a, inf in infos.items():
            k = nb[inf["vertex"]]
            acts[a] = k[int(rng.random() * len(k))] if inf["decision"] else inf["goal"]
        obs, _, _, _, infos = env.step(acts)
    step = time.perf_counter() - t0
    scale = 1e6 / (n * duration)
    return {"core": core * scale, "step": step * scale}


def _child(args) -> None:
    res = {}
    for m in args.maps.split(","):
        for n in (int(x) for x in args.robots.split(",")):
            res[f"{m}/{n}"] = measure(m, n, args.duration, args.fidelity)
    print(json.dumps(res))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="8,16,32,64,128")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fidelity", default="graph")
    ap.add_argument("--maps", default=",".join(_maps()))
    ap.add_argument(
        "--code",
        nargs="*",
        default=[str(HERE.parents[1])],
        help="checkouts to compare (default: this one)",
    )
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args)
        return
    runs: dict[str, list[dict]] = {c: [] for c in args.code}
    for _ in range(args.repeats):
        for code in args.code:
            env = dict(os.environ, PYTHONPATH=code)
            cmd = [
                sys.executable,
                str(HERE),
                "--child",
                "--robots",
                args.robots,
                "--duration",
                str(args.duration),
                "--fidelity",
                args.fidelity,
                "--maps",
                args.maps,
            ]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=code)
            runs[code].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(
        f"cost per robot-second (us), {args.duration:.0f} s episodes, random neighbour, "
        f"fidelity {args.fidelity}, median of {args.repeats}"
        + (", checkouts interleaved" if len(args.code) > 1 else "")
    )
    keys = list(runs[args.code[0]][0])
    for code in args.code:
        print(f"[{code}]")
        print(f"  {'map':<10} {'robots':>6} {'core':>8} {'step':>8}   (x the 8-robot row)")
        base: dict[str, dict] = {}
        for k in keys:
            m, n = k.split("/")
            med = {w: statistics.median(r[k][w] for r in runs[code]) for w in ("core", "step")}
            b = base.setdefault(m, med)
            print(
                f"  {m:<10} {n:>6} {med['core']:8.2f} {med['step']:8.2f}   "
                f"({med['core'] / b['core']:4.2f}x, {med['step'] / b['step']:4.2f}x)"
            )


if __name__ == "__main__":
    main()
