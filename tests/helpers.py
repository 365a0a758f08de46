"""Shared helpers for the tests: small hand-made graphs and the packaged patrolling_sim maps."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np

from patrol_env.maps import PACKAGED_MAP_DIR, from_networkx

#: the patrolling_sim maps installed with the package (the tests never depend on ../shared)
MAPS_DIR = PACKAGED_MAP_DIR
#: every packaged .graph file
GRAPH_FILES = sorted(MAPS_DIR.glob("*.graph"))


def patrolling_sim_map(name: str) -> Path:
    """Path of a packaged patrolling_sim map (AssertionError when the package lacks it)."""
    p = MAPS_DIR / f"{name}.graph"
    assert p.is_file(), f"patrolling_sim map {name!r} is not packaged ({MAPS_DIR})"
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


def run_rand(env, seed: int, on_step) -> None:
    """Run ``env`` with RAND (it reads no observation, so an observation option cannot change
    its trajectory), calling ``on_step(obs)`` after the reset and after every step."""
    from patrol_env.policies import resolve_policy

    policy = resolve_policy("RAND")
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed=seed)
    on_step(obs)
    while env.agents:
        obs, _, _, _, infos = env.step(policy.act(obs, infos))
        on_step(obs)


def random_masked_actions(mask, rng):
    """One uniformly drawn valid action per episode and robot of a batched ``action_mask``
    (B, n, A), in the generator's order (episode by episode, robot by robot)."""
    acts = np.zeros(mask.shape[:2], dtype=np.int64)
    for k in range(mask.shape[0]):
        for i in range(mask.shape[1]):
            acts[k, i] = rng.choice(np.flatnonzero(mask[k, i]))
    return acts
