"""The pair index (sim/contacts.py, large teams) gives exactly the episodes of the full search."""

from __future__ import annotations

import pytest

import patrol_env
from tests.helpers import random_walk


def _episode(index: bool, seed: int, cancel: bool = False, **options) -> tuple[dict, list, int]:
    env = patrol_env.make("grid", **options)
    sim = env.unwrapped.sim
    sim.index_from = 2 if index else 10**9
    random_walk(env, seed, cancel)
    assert (sim.pairs.links is not None) == index
    return sim.summary(), list(sim.exchange_log), sum(sim.blocks) + 1000 * sum(sim.cancels)


@pytest.mark.parametrize(
    "options",
    [
        dict(fidelity="graph"),
        dict(fidelity="ros"),
        dict(fidelity="ros", blocking="yield", comm_range=3.0),
        dict(fidelity="graph", interference_mode="pause", comm_timeout=5.0),
        dict(fidelity="ros_2014"),
    ],
)
@pytest.mark.slow
def test_index_matches_full_search(options):
    for seed in range(2):
        a = _episode(True, seed, n_robots=24, duration=600.0, **options)
        b = _episode(False, seed, n_robots=24, duration=600.0, **options)
        assert a == b
        assert a[0]["exchanges"] > 0 and a[0]["interference"] > 0
        assert a[2] > 0 or options.get("blocking") != "yield"


@pytest.mark.parametrize(
    "options",
    [
        dict(fidelity="graph"),
        dict(fidelity="ros", blocking="yield", comm_range=3.0),
        dict(fidelity="graph", interference_mode="pause", comm_timeout=5.0),
        dict(fidelity="ros_2014"),
    ],
)
@pytest.mark.slow
def test_index_matches_full_search_with_cancels(options):
    """Legs cancelled at random (sim.cancel: braking, then a new leg from the rest point) keep
    the pair index and the full search in step: the same episode either way."""
    for seed in range(2):
        a = _episode(True, seed, cancel=True, n_robots=24, duration=600.0, **options)
        b = _episode(False, seed, cancel=True, n_robots=24, duration=600.0, **options)
        assert a == b
        assert a[2] >= 1000 * 50 and a[0]["exchanges"] > 0
