"""Benchmark: peak traced memory of one episode as it gets longer (flat = no growing logs).

    python benchmarks/bench_memory.py [--hours 1,10] [--robots 8] [--map PATH]

Random-neighbour episodes on the simulator core (cumberland by default); tracemalloc's peak
over the episode, after a warm-up episode has filled the path caches.  With
``record_series=True`` (``--record``) the logs are kept whole and memory grows with length.
"""

from __future__ import annotations

import argparse
import tracemalloc
from pathlib import Path

import numpy as np

import patrol_env

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map


def episode(env, seed: int) -> None:
    sim = env.unwrapped.sim
    nb = env.unwrapped.graph.neighbors
    rng = np.random.default_rng(seed)
    sim.reset(np.random.default_rng(seed))
    while not sim.done:
        for i in list(sim.pending):
            k = nb[sim.vertex[i]]
            sim.decide(i, k[int(rng.random() * len(k))])
        sim.advance()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", default="1,10")
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--record", action="store_true", help="record_series=True (whole logs)")
    args = ap.parse_args()
    for h in (float(x) for x in args.hours.split(",")):
        env = patrol_env.make(
            args.map, n_robots=args.robots, duration=3600.0 * h, record_series=args.record
        )
        episode(env, 1)  # warm-up: route and shape caches
        tracemalloc.start()
        episode(env, 0)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(
            f"{Path(args.map).stem}, {args.robots} robots, {h:g} h: peak traced "
            f"{peak / 2**20:.2f} MiB (visits {env.unwrapped.sim.metrics()['visits']})"
        )


if __name__ == "__main__":
    main()
