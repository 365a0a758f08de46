"""make(api="agilerl"): the convention of PettingZoo's AgileRL tutorials (plain Box
observations, the mask and env-defined actions in the infos), the same episodes as the parallel
env; AgileRL's IPPO and MADDPG train on it through its async vector env (those two tests need
the ``agilerl`` extra, installed in its own venv: its pins conflict with the ``marl`` extra)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import patrol_env
from patrol_env.integrations.agilerl import AgileRLParallelEnv

SMALL = {"n_robots": 3, "duration": 300.0}


def _lowest(mask) -> int:
    return int(np.flatnonzero(mask)[0])


def test_same_episode_as_the_parallel_env_with_mask_and_env_defined_actions_in_infos():
    ag = patrol_env.make("office", api="agilerl", **SMALL)
    par = patrol_env.make("office", **SMALL)
    aobs, ainfos = ag.reset(seed=3)
    pobs, pinfos = par.reset(seed=3)
    assert isinstance(
        ag.observation_space("robot_0"), type(par.observation_space("robot_0")["observation"])
    )
    steps = 0
    while par.agents:
        assert ag.agents == par.agents
        for a in par.agents:
            np.testing.assert_array_equal(aobs[a], pobs[a]["observation"])
            assert ag.observation_space(a).contains(aobs[a])
            np.testing.assert_array_equal(ainfos[a]["action_mask"], pobs[a]["action_mask"])
            eda = ainfos[a]["env_defined_actions"]
            if pinfos[a]["decision"]:
                assert math.isnan(eda)
            else:  # travelling: the env applies its goal, the only valid action
                assert eda == float(pinfos[a]["goal"])
                assert np.flatnonzero(ainfos[a]["action_mask"]).tolist() == [int(eda)]
        acts = {a: _lowest(pobs[a]["action_mask"]) for a in par.agents}
        aobs, arew, aterm, atrunc, ainfos = ag.step(acts)
        pobs, prew, pterm, ptrunc, pinfos = par.step(acts)
        assert arew == prew and aterm == pterm and atrunc == ptrunc
        steps += 1
    assert steps > 5
    a, p = ag.unwrapped.summary(), par.summary()
    for key in ("time_avg_idleness", "worst_idleness", "visits", "exchanges"):
        assert a[key] == p[key]


def test_team_metrics_only_at_reset_and_the_last_step_by_default():
    ag = patrol_env.make("office", api="agilerl", **SMALL)
    obs, infos = ag.reset(seed=0)
    assert "time_avg_idleness" in infos["robot_0"]
    middle = 0
    while ag.agents:
        obs, _, _, truncs, infos = ag.step({a: _lowest(infos[a]["action_mask"]) for a in ag.agents})
        if not all(truncs.values()):
            assert "time_avg_idleness" not in infos["robot_0"]
            middle += 1
    assert middle > 0
    assert infos["robot_0"]["time_avg_idleness"] == pytest.approx(
        ag.unwrapped.summary()["time_avg_idleness"]
    )
    every = patrol_env.make("office", api="agilerl", info_metrics="step", **SMALL)
    _, infos = every.reset(seed=0)
    _, _, _, _, infos = every.step({a: _lowest(infos[a]["action_mask"]) for a in every.agents})
    assert "time_avg_idleness" in infos["robot_0"]


def test_without_env_defined_actions():
    env = AgileRLParallelEnv(patrol_env.make("office", **SMALL), env_defined_actions=False)
    _, infos = env.reset(seed=0)
    assert "env_defined_actions" not in infos["robot_0"] and "action_mask" in infos["robot_0"]


def test_pettingzoo_parallel_api_test_passes():
    parallel_api_test(patrol_env.make("office", api="agilerl", **SMALL), num_cycles=200)


def test_refusals():
    with pytest.raises(ValueError, match="api="):
        patrol_env.make("office", api="rllib")
    with pytest.raises(ValueError, match="flat observation"):
        patrol_env.make("office", api="agilerl", obs_mode="graph")


def test_a_failed_robot_keeps_finite_entries_and_env_defines_its_action():
    env = patrol_env.make("office", api="agilerl", failures=((60.0, 1),), **SMALL)
    obs, infos = env.reset(seed=2)
    failed_seen = False
    while env.agents:
        obs, rew, terms, _, infos = env.step(
            {a: _lowest(infos[a]["action_mask"]) for a in env.agents}
        )
        assert set(obs) == set(env.possible_agents)
        assert all(np.isfinite(o).all() for o in obs.values())
        if terms["robot_1"]:
            failed_seen = True
            info = infos["robot_1"]
            assert info["action_mask"].sum() == 1
            assert info["env_defined_actions"] == float(np.flatnonzero(info["action_mask"])[0])
    assert failed_seen
