"""The lazy per-step metrics of infos: exact when read during their step, loud when stale."""

from __future__ import annotations

import copy
import pickle

import pytest

import patrol_env
from patrol_env.livemetrics import LiveMetrics, StaleMetricsError


def _keep(env, infos):
    return {a: inf["goal"] if not inf["decision"] else
            env.unwrapped.graph.neighbors[inf["vertex"]][0] for a, inf in infos.items()}


def test_lazy_metrics_equal_the_simulator_at_their_step():
    env = patrol_env.make("office", n_robots=3, duration=300.0)
    obs, infos = env.reset(seed=1)
    steps = 0
    while env.agents:
        m = infos["robot_0"]["metrics"]
        assert isinstance(m, LiveMetrics)
        if steps % 3 == 0:  # read some steps, skip others
            assert dict(m) == env.unwrapped.sim.metrics()
            assert m["time"] == env.unwrapped.sim.now
        obs, _, _, _, infos = env.step(_keep(env, infos))
        steps += 1
    assert infos["robot_1"]["metrics"]["time"] == 300.0


def test_read_values_survive_the_next_step_and_unread_ones_raise():
    env = patrol_env.make("office", n_robots=3, duration=300.0)
    _, infos = env.reset(seed=0)
    read = infos["robot_0"]["metrics"]
    before = dict(read)
    _, _, _, _, infos2 = env.step(_keep(env, infos))
    unread = infos2["robot_0"]["metrics"]
    env.step(_keep(env, infos2))
    assert dict(read) == before  # read during its step: kept
    with pytest.raises(StaleMetricsError, match="before the next step"):
        unread["time"]


def test_copies_and_pickles_are_plain_dicts():
    env = patrol_env.make("office", n_robots=2, duration=100.0)
    _, infos = env.reset(seed=0)
    m = infos["robot_0"]["metrics"]
    for c in (copy.copy(m), copy.deepcopy(m), pickle.loads(pickle.dumps(m))):
        assert type(c) is dict and c == dict(m)
