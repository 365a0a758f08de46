"""Benchmark: one 3600 s cumberland episode, 8 robots, random-neighbour policy.

Measures the median wall time per episode through ``env.step`` (PettingZoo layer) and driven
directly on the simulator core, decisions per second, and peak memory (tracemalloc of one
episode, plus the process's max RSS).  With ``--algorithms`` it also times every baseline.

    python benchmarks/bench_core.py [--map PATH] [--episodes 7] [--algorithms]
                                    [--fidelity graph,ros] [--info-metrics step|end]

With several ``--fidelity`` presets the episodes of the presets are interleaved (episode s of
every preset, then s + 1, ...) so machine load hits them alike, and the ratio to the first
preset is printed.

Targets on the 2-core reference machine: <= 100 ms per episode through env.step, <= 30 ms on
the core; every baseline within 2x of RAND.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np

import patrol_env

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map


def env_episode(env, seed: int) -> tuple[float, int]:
    """Random neighbour for each deciding robot via env.step; (seconds, decisions)."""
    rng = np.random.default_rng(seed)
    nb = env.unwrapped.graph.neighbors
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    while env.agents:
        acts = {}
        for a, inf in infos.items():
            if inf["decision"]:
                n = nb[inf["vertex"]]
                acts[a] = n[int(rng.random() * len(n))]
            else:
                acts[a] = inf["goal"]
        obs, _, _, _, infos = env.step(acts)
    dt = time.perf_counter() - t0
    return dt, env.unwrapped.sim.metrics()["decisions"]


def core_episode(env, seed: int) -> tuple[float, int]:
    """The same policy on the bare simulator core (no observations, infos or rewards)."""
    rng = np.random.default_rng(seed)
    sim = env.unwrapped.sim
    nb = env.unwrapped.graph.neighbors
    t0 = time.perf_counter()
    sim.reset(np.random.default_rng(seed))
    while not sim.done:
        for i in list(sim.pending):
            n = nb[sim.vertex[i]]
            sim.decide(i, n[int(rng.random() * len(n))])
        sim.advance()
    dt = time.perf_counter() - t0
    return dt, sum(sim.decisions)


def median_run(fn, env, episodes: int) -> tuple[float, float]:
    fn(env, 10_000)  # warm-up: path cache, imports
    times, decisions = [], []
    for s in range(episodes):
        dt, d = fn(env, s)
        times.append(dt)
        decisions.append(d / dt)
    return statistics.median(times), statistics.median(decisions)


def interleaved(envs: dict[str, object], episodes: int) -> dict[str, tuple[float, ...]]:
    """Median (env ms, env decisions/s, core ms, core decisions/s) per preset, interleaved."""
    runs: dict[str, list[list[float]]] = {k: [[], [], [], []] for k in envs}
    for env in envs.values():
        env_episode(env, 10_000)
        core_episode(env, 10_000)
    for s in range(episodes):
        for k, env in envs.items():
            dt, d = env_episode(env, s)
            ct, cd = core_episode(env, s)
            for lst, x in zip(runs[k], (dt, d / dt, ct, cd / ct)):
                lst.append(x)
    return {k: tuple(statistics.median(x) for x in v) for k, v in runs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--episodes", type=int, default=7)
    ap.add_argument("--algorithms", action="store_true", help="also time every baseline")
    ap.add_argument("--fidelity", default="graph", help="preset(s), e.g. graph,ros")
    ap.add_argument(
        "--info-metrics",
        default="step",
        choices=("step", "end"),
        help="make(info_metrics=...): team metrics in every step's infos or at the end only",
    )
    args = ap.parse_args()
    fids = [f.strip() for f in args.fidelity.split(",") if f.strip()]
    # info_metrics only when not the default, so the script also runs on checkouts older
    # than the option (before/after comparisons with PYTHONPATH=CHECKOUT)
    extra = {"info_metrics": args.info_metrics} if args.info_metrics != "step" else {}
    envs = {
        f: patrol_env.make(
            args.map,
            n_robots=8,
            fidelity=f,
            anomalies=(30,) if "cumberland" in args.map else None,
            **extra,
        )
        for f in fids
    }
    res = interleaved(envs, args.episodes)
    print(
        f"map {Path(args.map).stem}, 8 robots, 3600 s, random neighbour, "
        f"info_metrics={args.info_metrics!r}, median of {args.episodes} episodes"
        + (", presets interleaved" if len(fids) > 1 else "")
    )
    for f in fids:
        t_env, d_env, t_core, d_core = res[f]
        r_env, r_core = res[f][0] / res[fids[0]][0], res[f][2] / res[fids[0]][2]
        tag = f"  [{f}]" if len(fids) > 1 else ""
        print(f"{tag}")
        print(
            f"  env.step : {t_env * 1000:7.1f} ms/episode  {d_env:9.0f} decisions/s"
            + (f"  ({r_env:4.2f} x {fids[0]})" if len(fids) > 1 else "")
        )
        print(
            f"  core     : {t_core * 1000:7.1f} ms/episode  {d_core:9.0f} decisions/s"
            + (f"  ({r_core:4.2f} x {fids[0]})" if len(fids) > 1 else "")
        )
    env = envs[fids[0]]
    tracemalloc.start()
    env_episode(env, 0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"  peak traced memory of one episode {peak / 2**20:.1f} MiB; process max RSS {rss:.0f} MiB"
    )
    if args.algorithms:
        import baselines

        print("  per algorithm (patrol_env.rollout, median wall time per episode):")
        base = None
        for name in baselines.ALGORITHMS:
            pol = baselines.make(name)
            e = patrol_env.make(
                args.map,
                n_robots=8,
                action_mode=pol.action_mode,
                fidelity=fids[0],
                anomalies=(30,) if "cumberland" in args.map else None,
            )
            patrol_env.rollout(e, pol, seed=10_000)
            ts = [patrol_env.rollout(e, pol, seed=s)["wall_time"] for s in range(args.episodes)]
            med = statistics.median(ts)
            base = base or med
            print(f"    {name:<5} {med * 1000:7.1f} ms  ({med / base:4.2f} x RAND)")


if __name__ == "__main__":
    main()
