"""The batch's vectorised edge location (patrol_env/encode/leg_table.py): over random masked
episodes of several fidelities, the travelling robots' (edge start, edge end, progress) with a
:class:`LegTable` are byte for byte those of the per-robot path (``robot_edge``), including
legs from a rest point on an edge and legs with several covered-path pieces; and so are those
of the snapshot's robot-by-robot loop (no table), whose common case is written inline."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from patrol_env.encode import Snapshot, robot_edge
from patrol_env.encode.leg_table import LegTable


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"fidelity": "ros"},
        {"fidelity": "ros", "failure_rate": 30.0},
    ],
    ids=["graph", "ros", "ros-failures"],
)
def test_leg_table_locates_robots_as_robot_edge(options):
    benv = patrol_env.make_batch("office", 3, n_robots=4, **options)
    obs, _ = benv.reset(seed=5)
    rng = np.random.default_rng(1)
    table = LegTable(min_robots=0)  # every step through the table
    travelling = from_rest = pieces = 0
    for _ in range(300):
        m = obs["action_mask"]
        obs, *_ = benv.step((rng.random(m.shape) * m).argmax(-1))
        sims = [sl.sim for sl in benv._slots]
        snap = Snapshot.take(sims, benv._batch_constants(), motion=True, legs=table)
        starts, ends, progress = snap.edge
        for k, sim in enumerate(sims):
            for i in range(sim.n):
                a, b, p = robot_edge(sim, i)
                assert (starts[k, i], ends[k, i]) == (a, b)
                assert progress[k, i].tobytes() == np.float64(p).tobytes()
                if sim.depart[i] <= sim.now < sim.arrival[i] and sim.travel[i] > 0:
                    travelling += 1
                    from_rest += sim.leg[i][0][0] < 0
                    pieces += len(sim.robots.leg_arcs[i]) != 1
    assert travelling > 500
    if options:  # the ros presets stop robots on their legs and leave them at rest points
        assert from_rest > 0 and pieces > 0


@pytest.mark.parametrize(
    "options",
    [{}, {"fidelity": "ros"}, {"fidelity": "ros", "failure_rate": 30.0, "goal_tolerance": 0.3}],
    ids=["graph", "ros", "ros-failures-tolerance"],
)
def test_robot_by_robot_loop_locates_robots_as_robot_edge(options):
    benv = patrol_env.make_batch("office", 3, n_robots=4, **options)
    obs, _ = benv.reset(seed=7)
    rng = np.random.default_rng(2)
    travelling = from_rest = pieces = 0
    for _ in range(300):
        m = obs["action_mask"]
        obs, *_ = benv.step((rng.random(m.shape) * m).argmax(-1))
        sims = [sl.sim for sl in benv._slots]
        starts, ends, progress = Snapshot.take(sims, benv._batch_constants(), motion=True).edge
        for k, sim in enumerate(sims):
            for i in range(sim.n):
                a, b, p = robot_edge(sim, i)
                assert (starts[k, i], ends[k, i]) == (a, b)
                assert progress[k, i].tobytes() == np.float64(p).tobytes()
                if sim.depart[i] <= sim.now < sim.arrival[i] and sim.travel[i] > 0:
                    travelling += 1
                    from_rest += sim.leg[i][0][0] < 0
                    pieces += len(sim.robots.leg_arcs[i]) != 1
    assert travelling > 500
    if options:  # both the inline case and the fallback are exercised
        assert from_rest > 0 and pieces > 0


def test_few_travelling_robots_skip_the_table():
    benv = patrol_env.make_batch("office", 2, n_robots=2)
    obs, _ = benv.reset(seed=0)
    m = obs["action_mask"]
    benv.step(m.argmax(-1))
    sims = [sl.sim for sl in benv._slots]
    table = LegTable(min_robots=100)
    loop = Snapshot.take(sims, benv._batch_constants(), motion=True).edge
    skipped = Snapshot.take(sims, benv._batch_constants(), motion=True, legs=table).edge
    assert table._shape is None  # never refreshed
    for x, y in zip(loop, skipped):
        assert x.tobytes() == y.tobytes()
