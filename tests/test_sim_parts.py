"""PatrolSim owns its parts and its state as data (docs/architecture.md, "Simulator"): no mixin,
and every name its callers read is its owner's own state, through an episode with the
mechanisms on."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from patrol_env.sim import core
from patrol_env.sim.core import PatrolSim


def test_patrol_sim_inherits_from_nothing():
    assert PatrolSim.__bases__ == (object,)


def _run(env, seed: int, stop_at: float | None = None):
    """Random neighbours on the bare simulator, up to ``stop_at`` (or the end)."""
    sim = env.unwrapped.sim
    nb = env.unwrapped.graph.neighbors
    rng = np.random.default_rng(seed)
    sim.reset(np.random.default_rng(seed))
    while not sim.done and (stop_at is None or sim.now < stop_at):
        for i in list(sim.pending):
            n = nb[sim.vertex[i]]
            sim.decide(i, n[int(rng.random() * len(n))])
        sim.advance()
    return sim


def _owner(sim, part: str):
    obj = sim
    for name in part.split("."):
        obj = getattr(obj, name)
    return obj


@pytest.mark.parametrize(
    "kw",
    [
        dict(
            fidelity="ros", failure_rate=20.0, failure_recovery_time=30.0, record_trajectories=True
        ),
        dict(fidelity="ros_2014", failures=[(40.0, 1)], failure_mode="vanish"),
        dict(fidelity="fork", exchange_loss=0.3, message_channel="agent_loop", message_loss=0.2),
    ],
)
def test_every_name_read_on_the_simulator_is_its_owners_state(kw):
    """The containers on PatrolSim are the very objects of their owners, mid-episode and at
    the end (so no part ever replaces one), and the numbers read and write their owner's."""
    env = patrol_env.make("office", n_robots=5, duration=300.0, **kw)
    for stop in (150.0, None):
        sim = _run(env, seed=4, stop_at=stop)
        for part, names in core._SHARED.items():
            owner = _owner(sim, part)
            for name in names.split():
                assert getattr(sim, name) is getattr(owner, name), (part, name, stop)
        for part, names in core._SCALARS.items():
            owner = _owner(sim, part)
            for name in names.split():
                assert getattr(sim, name) == getattr(owner, name), (part, name, stop)
    assert sim.n_visits == len(sim.visit_log) > 0  # record_trajectories or a short episode
    sim.now = 12.5  # a number written on the simulator is its owner's
    assert sim.events.now == 12.5
    sim.invalid_actions += 2
    assert sim.world.invalid_actions == 2


def test_the_parts_methods_are_the_simulators():
    """decide, metrics, ... on PatrolSim are the owning part's bound methods."""
    env = patrol_env.make("office", n_robots=3, duration=50.0)
    sim = _run(env, seed=0)
    for part, names in core._CALLS.items():
        for name in names.split():
            assert getattr(sim, name) == getattr(getattr(sim, part), name), (part, name)
    assert sim.metrics() == sim.readout.metrics()
