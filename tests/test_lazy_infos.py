"""The parallel env's infos and observations are made when read: the team metrics once per
step at most, per-agent entries only for the agents looked up; the values are unchanged."""

from __future__ import annotations

import copy
import json
import math
import pickle

import numpy as np
import pytest

import baselines
import patrol_env
from patrol_env.env import StaleInfoError, info_scalars


def counting(env):
    """Count the simulator's metrics() calls (the expensive read-out behind the infos)."""
    sim = env.sim
    calls = [0]
    real = sim.metrics

    def metrics():
        calls[0] += 1
        return real()

    sim.metrics = metrics
    return calls


def same(a, b) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
def test_team_metrics_once_per_step_and_only_when_read(fidelity):
    env = patrol_env.make("office", n_robots=5, noise=0.1, duration=400.0, fidelity=fidelity)
    calls = counting(env)
    obs, infos = env.reset(seed=2)
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        before = calls[0]
        # the per-robot entries: no metrics computed
        acts = {
            a: (
                int(rng.choice(np.flatnonzero(obs[a]["action_mask"])))
                if infos[a]["decision"]
                else infos[a]["goal"]
            )
            for a in env.agents
        }
        assert calls[0] == before
        if steps % 2:  # every other step, read every agent's team metrics
            expect = info_scalars(env.metrics())
            calls_now = calls[0]
            for a in env.possible_agents:
                assert all(same(infos[a][k], v) for k, v in expect.items())
            assert calls[0] == calls_now + 1  # one conversion shared by all agents
        obs, _, _, _, infos = env.step(acts)
        steps += 1
    assert steps > 20


def test_no_per_agent_entries_unless_looked_up():
    """A step makes no per-agent info or observation entries by itself, and a scripted
    policy's act reads only the deciding robots'."""
    env = patrol_env.make("office", n_robots=32, duration=300.0)
    pol = baselines.make("RAND")
    obs, infos = env.reset(seed=0)
    pol.reset(env, seed=0)
    for _ in range(30):
        actions = pol.act(obs, infos)
        assert dict.__len__(infos) <= len(infos.deciding)  # none for the travelling robots
        obs, _, _, _, infos = env.step(actions)
        assert dict.__len__(infos) == 0 and dict.__len__(obs) == 0
        assert len(infos) == len(obs) == 32


def test_stale_team_metrics_raise_but_robot_entries_stay():
    env = patrol_env.make("office", n_robots=2)
    obs, infos0 = env.reset(seed=0)
    acts = {a: int(np.flatnonzero(obs[a]["action_mask"])[0]) for a in env.agents}
    _, _, _, _, infos1 = env.step(acts)
    assert infos0["robot_0"]["time"] == 0.0 and infos0["robot_1"]["decision"] is True
    with pytest.raises(StaleInfoError):
        infos0["robot_0"]["avg_idleness"]
    assert infos1["robot_0"]["time"] == env.sim.now  # the current step's are fine


def test_infos_behave_as_plain_dicts():
    env = patrol_env.make("office", n_robots=3)
    obs, infos = env.reset(seed=1)
    plain = {a: dict(i) for a, i in infos.items()}
    assert isinstance(infos, dict) and isinstance(infos["robot_0"], dict)
    assert infos == plain and copy.deepcopy(infos) == plain
    assert type(copy.deepcopy(infos)["robot_0"]) is dict
    back = pickle.loads(pickle.dumps(infos))
    assert type(back) is dict and back.keys() == plain.keys()
    assert all(
        back[a].keys() == plain[a].keys() and all(same(back[a][k], v) for k, v in plain[a].items())
        for a in plain
    )
    assert (
        json.loads(json.dumps(infos["robot_2"], allow_nan=True)).keys() == plain["robot_2"].keys()
    )
    assert "robot_9" not in infos and infos.get("robot_9") is None
    with pytest.raises(KeyError):
        infos["robot_9"]
    info = infos["robot_1"]
    info["mine"] = 1.0  # a caller may add entries (the dict is then filled)
    assert info["mine"] == 1.0 and info["goal"] == plain["robot_1"]["goal"]
    o = copy.deepcopy(obs)
    del o["robot_0"]["action_mask"]  # TorchRL's wrapper edits its deep copy
    assert "action_mask" in obs["robot_0"]
    assert list(obs) == list(infos) == env.possible_agents
