"""Robot failures through the env layer: terminations and agents, the failed-robot rule (every
possible agent in every step dict), observations and state of a failed robot, the AEC form,
the decision view, PettingZoo's API tests (docs/env.md; patrol_env.env)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import patrol_env
from agents.decision_env import PatrolDecisionEnv
from patrol_env.state import build_state


def small(**kw):
    opts = dict(n_robots=3, duration=200.0, noise=0.1)
    opts.update(kw)
    return patrol_env.make("office", **opts)


@pytest.mark.parametrize("mode", ["stop", "vanish"])
@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_parallel_api_with_early_failures(mode, obs_mode):
    """PettingZoo's parallel API test passes; failed agents stay in the dicts (the env's
    rule), which it reports only as warnings that a dead agent was given entries."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(
            small(failures=[(5.0, 1), (20.0, 0)], failure_mode=mode, obs_mode=obs_mode),
            num_cycles=1000,
        )
    msgs = {str(w.message) for w in caught}
    assert not [m for m in msgs if "Live agent was not given" in m], msgs
    assert "Agent was given observation but was dead last turn" in msgs


@pytest.mark.parametrize("step_mode", ["full", "light"])
@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_step_dicts_hold_every_possible_agent(step_mode, obs_mode):
    """The failed-robot rule: every step's five dicts hold every possible agent; a failed
    robot's observation is finite, its mask has exactly one valid action, its reward is the
    team reward, it is terminated and not in ``agents``; a recovered one rejoins."""
    env = small(failures=[(5.0, 1), (30.0, 2)], failure_recovery_time=60.0, obs_mode=obs_mode)
    env.unwrapped.step_mode = step_mode
    obs, infos = env.reset(seed=0)
    possible = set(env.possible_agents)
    saw_failed = saw_back = False
    while env.agents:
        before = list(env.agents)
        acts = {a: int(env.sim.goal[env._index[a]]) for a in before}
        for i in env.sim.pending:
            acts[env.possible_agents[i]] = int(np.flatnonzero(env.action_mask(i))[0])
        obs, rew, terms, truncs, infos = env.step(acts)
        assert set(rew) == set(obs) == set(infos) == set(truncs) == set(terms) == possible
        assert len(list(infos)) == len(infos) == len(possible)
        team = rew["robot_0"]
        for a in env.possible_agents:
            i = env._index[a]
            live = env.sim.alive[i] and not env.sim.done
            assert terms[a] is (not env.sim.alive[i]) and (a in env.agents) is live
            assert rew[a] == team and math.isfinite(rew[a]) and "decision" in infos[a]
            if not env.sim.alive[i]:
                saw_failed = True
                assert infos[a]["decision"] is False and not truncs[a]
                if step_mode == "full":
                    o = obs[a]
                    assert int(o["action_mask"].sum()) == 1
                    leaves = (
                        o["observation"].values() if obs_mode == "graph" else [o["observation"]]
                    )
                    assert all(np.isfinite(np.asarray(x, dtype=float)).all() for x in leaves)
            elif a not in before:
                saw_back = True
    assert saw_failed and saw_back


def test_aec_failed_agent_leaves_after_its_last_step():
    """The AEC form: a failed agent is selected once, terminated, takes step(None) and does
    not come back in later cycles (PettingZoo's api_test passes with failures too)."""
    env = patrol_env.env("office", n_robots=3, duration=200.0, failures=[(5.0, 1)])
    env.reset(seed=0)
    dead_steps = 0
    for agent in env.agent_iter(3000):
        obs, rew, term, trunc, info = env.last()
        assert np.isfinite(obs["observation"]).all()
        if term or trunc:
            dead_steps += agent == "robot_1" and term
            env.step(None)
            continue
        env.step(int(np.flatnonzero(obs["action_mask"])[0]))
        if "robot_1" not in env.agents:
            assert "robot_1" not in env.rewards and "robot_1" not in env.terminations
    assert dead_steps == 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(
            patrol_env.env("office", n_robots=3, duration=200.0, failures=[(5.0, 1), (20.0, 0)]),
            num_cycles=1000,
        )


def _lowest(obs, infos, agents):
    acts = {}
    for a in agents:
        if infos[a]["decision"]:
            acts[a] = int(np.flatnonzero(obs[a]["action_mask"])[0])
    return acts


def test_failed_agent_terminates_once_and_leaves_agents():
    env = small(failures=[(5.0, 1)])
    obs, infos = env.reset(seed=0)
    ended = []
    while env.agents:
        before = list(env.agents)
        obs, rew, terms, truncs, infos = env.step(_lowest(obs, infos, before))
        assert set(terms) == set(env.possible_agents)
        for a, t in terms.items():
            if t and a in before:  # terminates in this step (it stays terminated after)
                ended.append((env.sim.now, a))
                assert a not in env.agents
                assert infos[a]["decision"] == 0.0
        if env.agents:
            assert "robot_1" not in env.agents or env.sim.alive[1]
            assert infos["robot_0"]["robots_remaining"] == sum(env.sim.alive)
    assert [a for _, a in ended] == ["robot_1"]
    assert ended[0][0] >= 5.0
    s = env.unwrapped.summary()
    assert (s["robots_remaining"], s["robot_failures"]) == (2, 1)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"]


def test_recovered_agent_rejoins_and_decides():
    env = small(failures=[(5.0, 1)], failure_recovery_time=20.0)
    obs, infos = env.reset(seed=0)
    back = None
    while env.agents:
        before = list(env.agents)
        obs, rew, terms, truncs, infos = env.step(_lowest(obs, infos, before))
        if "robot_1" in env.agents and "robot_1" not in before:
            back = env.sim.now
            assert infos["robot_1"]["decision"] == 1.0 and not terms["robot_1"]
    assert back == pytest.approx(25.0)


def test_failed_robot_reads_like_an_absent_one():
    """Robot 2 fails; the others' intention counts and the state no longer hold it."""
    env = small(failures=[(5.0, 2)], duration=60.0)
    obs, infos = env.reset(seed=0)
    while env.agents:
        before = list(env.agents)
        obs, rew, terms, truncs, infos = env.step(_lowest(obs, infos, before))
        if terms.get("robot_2"):
            break
    sim, m = env.sim, env.n_vertices
    goals = [sim.goal[0], sim.goal[1]]
    for i in (0, 1):
        counts = obs[f"robot_{i}"]["observation"][4 * m : 5 * m]
        want = np.bincount([goals[1 - i]], minlength=m)
        np.testing.assert_array_equal(counts, want)
        np.testing.assert_array_equal(env.observe(i)[4 * m : 5 * m], want)
    np.testing.assert_array_equal(
        obs["robot_2"]["observation"][4 * m : 5 * m], np.bincount(goals, minlength=m)
    )
    s = build_state(sim, 60.0, env.config.idleness_scale)
    block = s[m + 2 * (4 * m + 1) : m + 3 * (4 * m + 1)]
    assert not block.any()
    assert s[m : m + 2 * (4 * m + 1)].any()
    gobs = small(failures=[(5.0, 2)], duration=60.0, obs_mode="graph")
    gobs.reset(seed=0)
    gobs.sim.events.now = 0.0
    gobs.sim.failures.fail(2, 0.0)
    nodes = gobs.observe(0)["nodes"]
    assert nodes[:, 2].sum() == 1.0  # robot 1 standing; robot 2 not counted
    assert nodes[:, 3].sum() == 1.0  # robot 1's goal only


@pytest.mark.parametrize("mode", ["stop", "vanish"])
def test_decision_view_runs_on_with_the_team_that_remains(mode):
    """Failed robots never decide; when every robot has failed the episode runs to its end."""
    env = PatrolDecisionEnv(
        "office",
        n_robots=3,
        duration=150.0,
        failures=[(10.0, 0), (20.0, 1), (30.0, 2)],
        failure_mode=mode,
    )
    obs, info = env.reset(seed=0)
    served = []
    truncated = False
    while not truncated:
        served.append((info["time"], info["robot"]))
        obs, r, term, truncated, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
    for t, i in served:
        assert t <= (10.0, 20.0, 30.0)[i]
    assert env.par.sim.now == 150.0
    assert info["episode_metrics"]["robots_remaining"] == 0
    assert info["episode_metrics"]["robot_failures"] == 3


def test_parallel_env_runs_to_the_end_when_every_robot_fails():
    """The step in which the last robot fails advances to ``duration``: agents empty only then."""
    env = small(failures=[(10.0, 0), (20.0, 1), (30.0, 2)], duration=150.0)
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, rew, terms, truncs, infos = env.step(_lowest(obs, infos, env.agents))
    assert env.sim.done and env.sim.now == 150.0
    s = env.unwrapped.summary()
    assert s["time"] == 150.0 and s["robots_remaining"] == 0
