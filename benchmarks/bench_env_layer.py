"""Benchmark: the env layer's two hot loops, CPU time and wall, checkouts interleaved.

    python benchmarks/bench_env_layer.py [--code PATH ...] [--rounds 6] [--only batch|step]

``batch``, ``batch64``  frames/s of :func:`patrol_env.make_batch` (B = 16, 64; cumberland, 8 robots, random
           masked actions), 1,000 steps after 200 warm-up steps, per CPU second and per wall
           second (one frame is one episode's step)
``snapshot``  per batched step (B = 16 and 64), the encoder's snapshot with the robots'
           positions (``Snapshot.take(..., motion=True)``) robot by robot and through a
           ``LegTable`` refreshed every step, both taken at every step of one run (after 300
           steps), microseconds of CPU (a checkout without ``LegTable`` reports nothing)
``step``   one 3600 s ``env.step`` episode (cumberland, 8 robots, default infos, random masked
           actions, every agent's ``decision`` read), CPU and wall seconds, two episodes
           after one warm-up episode

Every measurement runs in a fresh subprocess importing one checkout (``--code``, default this
one; e.g. ``--code /tmp/base .``); the checkouts alternate round by round, and the medians
over the rounds are printed.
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

HERE = Path(__file__).resolve()
CUMBERLAND = str(HERE.parents[1].parent / "shared/maps/patrolling_sim/cumberland.graph")


def m_batch(reps: int, B: int = 16) -> list[tuple[float, float]]:
    import numpy as np

    import patrol_env

    benv = patrol_env.make_batch(CUMBERLAND, B, n_robots=8)
    obs, _ = benv.reset(seed=0)
    rng = np.random.default_rng(0)

    def run(steps):
        nonlocal obs
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(steps):
            m = obs["action_mask"]
            obs, *_ = benv.step((rng.random(m.shape) * m).argmax(-1))
        return steps * B / (time.process_time() - c0), steps * B / (time.perf_counter() - t0)

    run(200)
    return [run(1000) for _ in range(reps)]


def m_step(reps: int) -> list[tuple[float, float]]:
    import numpy as np

    import patrol_env

    env = patrol_env.make(CUMBERLAND, n_robots=8, duration=3600.0)

    def episode(seed):
        rng = np.random.default_rng(seed)
        c0, t0 = time.process_time(), time.perf_counter()
        obs, infos = env.reset(seed=seed)
        while env.agents:
            acts = {}
            for a in env.agents:
                info = infos[a]
                if info["decision"]:
                    valid = np.flatnonzero(obs[a]["action_mask"])
                    acts[a] = int(valid[int(rng.random() * len(valid))])
                else:
                    acts[a] = info["goal"]
            obs, _, _, _, infos = env.step(acts)
        return time.process_time() - c0, time.perf_counter() - t0

    episode(10_000)
    return [episode(s) for s in range(reps)]


def m_snapshot(reps: int) -> list[tuple[float, float]]:
    import numpy as np

    import patrol_env
    from patrol_env.encode import Snapshot

    try:
        from patrol_env.encode.leg_table import LegTable
    except ImportError:
        return []
    out = []
    for B in (16, 64):
        benv = patrol_env.make_batch(CUMBERLAND, B, n_robots=8)
        obs, _ = benv.reset(seed=0)
        rng = np.random.default_rng(0)
        table = LegTable(min_robots=0)  # every step through the table
        loop = vec = 0.0
        for step in range(300 + 500 * reps):
            m = obs["action_mask"]
            obs, *_ = benv.step((rng.random(m.shape) * m).argmax(-1))
            sims, consts = [sl.sim for sl in benv._slots], benv._batch_constants()
            c0 = time.process_time()
            Snapshot.take(sims, consts, motion=True, legs=table)
            c1 = time.process_time()
            Snapshot.take(sims, consts, motion=True)
            c2 = time.process_time()
            if step >= 300:
                vec, loop = vec + c1 - c0, loop + c2 - c1
        steps = 500 * reps
        out.append((loop / steps * 1e6, vec / steps * 1e6))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", nargs="+", default=[str(HERE.parents[1])])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument(
        "--only",
        choices=("batch", "batch64", "step", "snapshot"),
        nargs="+",
        default=["batch", "step"],
    )
    ap.add_argument("--worker", nargs=2, metavar=("WHAT", "REPS"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        what, reps = args.worker
        fn = {
            "batch": m_batch,
            "batch64": lambda reps: m_batch(reps, 64),
            "step": m_step,
            "snapshot": m_snapshot,
        }[what]
        print(json.dumps(fn(int(reps))))
        return
    results: dict[tuple[str, str], list] = {}
    for _ in range(args.rounds):
        for code in args.code:
            for what in args.only:
                out = subprocess.run(
                    [sys.executable, str(HERE), "--worker", what, "2"],
                    env={**os.environ, "PYTHONPATH": str(Path(code).resolve())},
                    capture_output=True,
                    text=True,
                    check=True,
                )
                results.setdefault((what, code), []).extend(json.loads(out.stdout))
    for (what, code), runs in results.items():
        if what == "snapshot":
            for B, pair in zip((16, 64), (runs[0::2], runs[1::2])):
                loop = statistics.median(r[0] for r in pair)
                vec = statistics.median(r[1] for r in pair)
                print(f"snapshot B={B} {code}: robot by robot {loop:.0f} us, LegTable {vec:.0f} us")
            continue
        cpu = statistics.median(r[0] for r in runs)
        wall = statistics.median(r[1] for r in runs)
        unit = "s per episode" if what == "step" else "frames/s"
        print(f"{what:5s} {code}: CPU {cpu:.4g}, wall {wall:.4g} {unit} (median of {len(runs)})")


if __name__ == "__main__":
    main()
