"""Decisions per second through the single-agent decision view, random masked actions.

    python benchmarks/bench_decision_view.py [MAP.graph] [--robots 8] [--episodes 3] [--profile]

Prints three rates on the same episodes (same seeds, same action stream), each the best of
``--rounds`` interleaved repetitions (the CPU is shared):
``core``   the parallel env's own layer that the view drives (``apply_goals`` + ``advance``
           + ``observe`` of the deciding robot), i.e. the floor set by the simulator;
``view``   :class:`agents.PatrolDecisionEnv` used directly (what SB3's vec envs call);
``gym``    the same through ``gymnasium.make`` (adds the passive checker / order wrappers).
The share of the view's time not spent in the core is the cost of the decision layer.
``--profile`` prints the top functions of the ``view`` run (cProfile).  Target: >= 40,000
decisions/s on cumberland with 8 robots; ``--vec N`` adds
``agents.vec_env.PatrolVecEnv`` (N episodes in one process), target within 1.3x per decision.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import gymnasium
import numpy as np

import agents
import patrol_env

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map


def run_view(env, episodes: int) -> int:
    """Episodes of random masked actions through a decision view; returns decisions."""
    u = env.unwrapped
    rng = np.random.default_rng(0)
    k = 0
    for ep in range(episodes):
        env.reset(seed=ep)
        done = False
        while not done:
            nz = np.flatnonzero(u.action_masks())
            _, _, term, trunc, _ = env.step(int(nz[rng.integers(len(nz))]))
            done = term or trunc
            k += 1
    return k


def run_core(par, episodes: int) -> int:
    """The same action stream straight on the parallel env's apply_goals/advance layer."""
    rng = np.random.default_rng(0)
    view = par.view
    k = 0
    for ep in range(episodes):
        par.reset(seed=ep)
        while not par.sim.done:
            goals = {}
            for i in view.deciding:
                par.observe(i)
                nz = np.flatnonzero(par.action_mask(i))
                goals[i] = int(nz[rng.integers(len(nz))])
                k += 1
            par.apply_goals(goals)
            par.advance()
    return k


def run_vec(venv, episodes: int) -> int:
    """Random masked actions through ``agents.vec_env.PatrolVecEnv`` (n_envs episodes side by
    side in this process) for as many decisions as ``episodes`` episodes of one env take."""
    rng = np.random.default_rng(0)
    venv.seed(0)
    venv.reset()
    target = episodes * _decisions_per_episode(venv)
    k = 0
    while k < target:
        masks = venv.action_masks()
        acts = np.array(
            [int(nz[rng.integers(len(nz))]) for nz in (np.flatnonzero(m) for m in masks)]
        )
        venv.step(acts)
        k += venv.num_envs
    return k


def _decisions_per_episode(venv) -> int:
    if not hasattr(venv, "_per_episode"):
        env = agents.PatrolDecisionEnv(
            venv.envs[0].unwrapped.par.config.world.map, n_robots=venv.envs[0].unwrapped.n
        )
        venv._per_episode = run_view(env, 1)
    return venv._per_episode


def rate(fn, *args) -> tuple[float, int, float]:
    t = time.perf_counter()
    k = fn(*args)
    dt = time.perf_counter() - t
    return k / dt, k, dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("map", nargs="?", default=str(DEFAULT_MAP))
    p.add_argument("--robots", type=int, default=8)
    p.add_argument("--episodes", type=int, default=2, help="3600 s episodes per measurement")
    p.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="interleaved repetitions; the best rate of each is kept (shared CPU)",
    )
    p.add_argument(
        "--vec",
        type=int,
        default=4,
        help="also time agents.vec_env.PatrolVecEnv with this many envs (0: skip)",
    )
    p.add_argument("--profile", action="store_true")
    args = p.parse_args()
    opts = {"n_robots": args.robots}
    par = patrol_env.make(args.map, **opts)
    view = agents.PatrolDecisionEnv(args.map, **opts)
    gym = gymnasium.make(agents.ENV_ID, map=args.map, **opts)
    runs = [("core", run_core, par), ("view", run_view, view), ("gym", run_view, gym)]
    if args.vec:
        from agents.vec_env import PatrolVecEnv

        runs.append((f"vec{args.vec}", run_vec, PatrolVecEnv(args.vec, map=args.map, **opts)))
    results: dict[str, tuple[float, int, float]] = {}
    for _ in range(args.rounds):
        for name, fn, env in runs:
            res = rate(fn, env, args.episodes)
            if name not in results or res[0] > results[name][0]:
                results[name] = res
    for name, (r, k, dt) in results.items():
        print(
            f"{name:<5} {r:>9,.0f} decisions/s  ({k} decisions in {dt:.2f} s, best of "
            f"{args.rounds})"
        )
    core, v = results["core"][0], results["view"][0]
    print(
        f"decision-layer share of the view's time: {1 - v / core:.0%} "
        f"(target 40,000 decisions/s: {'met' if v >= 40_000 else 'not met'})"
    )
    if args.vec:
        vr = results[f"vec{args.vec}"][0]
        print(
            f"vec env ({args.vec} envs) per decision: {v / vr:.2f}x the view's time "
            f"(target <= 1.3x)"
        )
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        run_view(view, 1)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
