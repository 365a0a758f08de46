"""The pair index (sim/contacts.py, large teams) gives exactly the episodes of the full search."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env


def _episode(index: bool, seed: int, **options) -> tuple[dict, list, int]:
    env = patrol_env.make("grid", **options)
    sim = env.unwrapped.sim
    sim.index_from = 2 if index else 10**9
    rng = np.random.default_rng(seed)
    nb = env.unwrapped.graph.neighbors
    sim.reset(np.random.default_rng(seed))
    assert (sim._links is not None) == index
    while not sim.done:
        for i in list(sim.pending):
            n = nb[sim.vertex[i]]
            sim.decide(i, n[int(rng.integers(len(n)))])
        sim.advance()
    return sim.summary(), list(sim.exchange_log), sum(sim.blocks)


@pytest.mark.parametrize("options", [
    dict(fidelity="graph"),
    dict(fidelity="ros"),
    dict(fidelity="ros", blocking="yield", comm_range=3.0),
    dict(fidelity="graph", interference_mode="pause", comm_timeout=5.0),
])
def test_index_matches_full_search(options):
    for seed in range(2):
        a = _episode(True, seed, n_robots=24, duration=600.0, **options)
        b = _episode(False, seed, n_robots=24, duration=600.0, **options)
        assert a == b
        assert a[0]["exchanges"] > 0 and a[0]["interference"] > 0
        assert a[2] > 0 or options.get("blocking") != "yield"
