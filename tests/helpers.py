"""Shared helpers for the tests: small hand-made graphs and the shared map folder."""

from __future__ import annotations

import os
from pathlib import Path

import networkx as nx
import pytest

from patrol_env.maps import from_networkx

#: the shared maps: ``../shared/maps/patrolling_sim`` beside the project, or the first entry of
#: ``PATROL_ENV_MAPS`` when set (e.g. for a git worktree elsewhere)
MAPS_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "maps" / "patrolling_sim"
if os.environ.get("PATROL_ENV_MAPS"):
    MAPS_DIR = Path(os.environ["PATROL_ENV_MAPS"].split(os.pathsep)[0])
NO_MAPS = f"patrolling_sim reference maps not found at {MAPS_DIR}"
#: every shared .graph file (empty when the folder is absent: parametrized tests then skip)
GRAPH_FILES = sorted(MAPS_DIR.glob("*.graph")) if MAPS_DIR.is_dir() else []


def shared_map(name: str) -> Path:
    """Path of a patrolling_sim map in ../shared, or skip the test with the reason."""
    p = MAPS_DIR / f"{name}.graph"
    if not p.is_file():
        pytest.skip(f"patrolling_sim map {p} not present (../shared/maps/patrolling_sim)")
    return p


def line_graph(lengths: list[float], name: str = "line"):
    """Vertices 0..k on the x axis, consecutive edges of the given lengths (metres)."""
    G = nx.Graph()
    x = 0.0
    G.add_node(0, pos=(0.0, 0.0))
    for k, L in enumerate(lengths):
        x += L
        G.add_node(k + 1, pos=(x, 0.0))
        G.add_edge(k, k + 1, length=L)
    return from_networkx(G, name=name)


def star_graph(arms: list[float], name: str = "star"):
    """Centre 0 and one leaf per arm, leaves spread around the centre."""
    import math

    G = nx.Graph()
    G.add_node(0, pos=(0.0, 0.0))
    for k, L in enumerate(arms):
        a = 2 * math.pi * k / len(arms)
        G.add_node(k + 1, pos=(L * math.cos(a), L * math.sin(a)))
        G.add_edge(0, k + 1, length=L)
    return from_networkx(G, name=name)


def run(env, plan: dict[str, list[int]], seed: int = 0, before_step=None):
    """Drive env with fixed goal sequences per robot (each deciding robot takes the next goal
    of its list; a robot whose list is used up ends the run); ``before_step(env)`` is called
    before every step.  Returns the last infos."""
    obs, infos = env.reset(seed=seed)
    queues = {a: list(g) for a, g in plan.items()}
    while env.agents:
        actions = {}
        for a, inf in infos.items():
            if inf["decision"]:
                if not queues[a]:
                    return infos
                actions[a] = queues[a].pop(0)
            else:
                actions[a] = inf["goal"]
        if before_step is not None:
            before_step(env)
        obs, rew, term, trunc, infos = env.step(actions)
    return infos


def random_walk(env, seed: int, cancel: bool = False):
    """Drive ``env``'s simulator core with random neighbour goals until the episode ends; with
    ``cancel``, at every decision instant also cancel one random travelling robot's leg.
    Returns the simulator (one generator of ``seed`` for the choices, one for the episode)."""
    import numpy as np

    sim = env.unwrapped.sim
    nb = env.unwrapped.graph.neighbors
    rng = np.random.default_rng(seed)
    sim.reset(np.random.default_rng(seed))
    while not sim.done:
        if cancel:
            k = int(rng.integers(sim.n))
            if k not in sim.pending and sim.now < sim.arrival[k] and not sim.cancelling[k]:
                sim.cancel(k)
        for i in list(sim.pending):
            n = nb[sim.vertex[i]]
            sim.decide(i, n[int(rng.integers(len(n)))])
        sim.advance()
    return sim
