"""The env's reward layer (patrol_env/reward.py; docs/env.md, "Reward knobs"): the
average-idleness term ``reward_interval_weight`` by hand, in every env, and passed through by
the decision view (whose own term it was: ``tests/test_reward_pins.py`` pins the view's
rewards computed before it moved)."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from patrol_env.config import ConfigError, PatrolConfig
from tests.helpers import line_graph, random_masked_actions


def shuttle(env) -> tuple[list[float], list[float]]:
    """One episode (seed 0) of one robot on one edge (a single valid goal per decision): the
    reward of each parallel step and the time each step ended."""
    obs, _ = env.reset(seed=0)
    rewards, times = [], []
    while env.agents:
        (goal,) = np.flatnonzero(obs["robot_0"]["action_mask"])
        obs, rew, _, _, infos = env.step({"robot_0": int(goal)})
        rewards.append(rew["robot_0"])
        times.append(infos["robot_0"]["time"])
    return rewards, times


def test_the_interval_term_by_hand_on_one_edge():
    """One robot shuttles on a 10 m edge from vertex 0 (m = 2, s = 100, T = 95 s, w = 2,
    reward "none"): each step ends at an arrival t1 < ... < t6 (a visit), then at T.  The visits
    close these intervals: 1 at t1 (its first visit, none), 0 at t2 (first interval t2: its
    mean 0 -> t2), 1 at t3 (0 -> t3 - t1), 0 at t4 (t2 -> t4 / 2), 1 at t5 (t3 - t1 ->
    (t5 - t1) / 2), 0 at t6 (t4 / 2 -> t6 / 3); the step ending at t_k pays -w T / (m s^2)
    times the change, the last step nothing, and the terms sum to -w T / s^2 times the
    average idleness (t6 / 3 + (t5 - t1) / 2) / 2."""
    w, T = 2.0, 95.0
    opts = dict(reward="none", n_robots=1, duration=T, start_vertices=[0])
    env = patrol_env.make(line_graph([10.0]), reward_interval_weight=w, **opts)
    rewards, times = shuttle(env)
    assert len(times) == 7 and times[-1] == T and times[5] < T < times[5] + 15.0
    t1, t2, t3, t4, t5, t6, _ = times
    assert [v for _, _, v in env.sim.visit_log] == [0, 1, 0, 1, 0, 1, 0]
    changes = [0.0, t2, t3 - t1, t4 / 2 - t2, (t5 - t1) / 2 - (t3 - t1), t6 / 3 - t4 / 2, 0.0]
    c = w * T / (2 * 100.0**2)
    assert rewards == pytest.approx([-c * d for d in changes], abs=1e-12)
    ai = (t6 / 3 + (t5 - t1) / 2) / 2
    assert env.summary()["avg_idleness"] == pytest.approx(ai)
    assert sum(rewards) == pytest.approx(-w * T / 100.0**2 * ai, abs=1e-12)
    # the term adds to the base reward and changes nothing else: same steps, same episode
    base = patrol_env.make(line_graph([10.0]), **{**opts, "reward": "idleness"})
    both = patrol_env.make(
        line_graph([10.0]), **{**opts, "reward": "idleness"}, reward_interval_weight=w
    )
    r0, times0 = shuttle(base)
    r1, times1 = shuttle(both)
    assert times0 == times1 == times
    assert np.asarray(r1) == pytest.approx(np.asarray(r0) + np.asarray(rewards), abs=1e-12)


def code_average_idleness(visit_log, m: int) -> float:
    """The mean over the m vertices of each vertex's mean revisit interval, 0 for a vertex
    never revisited, from a complete visit log."""
    times = [[] for _ in range(m)]
    for t, _, v in visit_log:
        times[v].append(t)
    return sum(float(np.mean(np.diff(ts))) if len(ts) > 1 else 0.0 for ts in times) / m


def test_every_env_pays_the_interval_term():
    """Random episodes on the office map: the parallel env's and the batched env's summed team
    terms are -w T / s^2 times each episode's average idleness, computed from its visit log
    (a vertex never revisited counting 0; for an episode not yet finished, from its visits so
    far)."""
    w, s, T = 0.5, 50.0, 900.0
    opts = dict(n_robots=3, duration=T, reward="none", idleness_scale=s, record_series=True)
    env = patrol_env.make("office", reward_interval_weight=w, **opts)
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(2)
    total = 0.0
    while env.agents:
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, rew, *_ = env.step(acts)
        assert len(set(rew.values())) == 1  # a team term
        total += rew["robot_0"]
    ai = code_average_idleness(env.sim.visit_log, env.n_vertices)
    assert ai > 0 and len(env.sim.visit_log) == env.sim.n_visits
    assert total == pytest.approx(-w * T / s**2 * ai, rel=1e-9)

    benv = patrol_env.make_batch(
        "office", 2, autoreset_mode="disabled", reward_interval_weight=w, **opts
    )
    obs, _ = benv.reset(seed=5)
    sums = np.zeros(2)
    while True:
        obs, rew, _, trunc, _ = benv.step(random_masked_actions(obs["action_mask"], rng))
        sums += rew[:, 0]
        if trunc.any():  # the other episode is mid-way: its terms so far, the same rule
            break
    for k, episode in enumerate(benv.envs):
        ai = code_average_idleness(episode.sim.visit_log, episode.n_vertices)
        assert sums[k] == pytest.approx(-w * T / s**2 * ai, rel=1e-9)


def test_the_decision_view_passes_its_keyword_to_the_env():
    gym = pytest.importorskip("gymnasium")
    del gym
    from agents.decision_env import ExperimentalReward, PatrolDecisionEnv

    view = PatrolDecisionEnv("office", n_robots=3, reward_interval_weight=0.5)
    assert view.par.config.env.reward.interval_weight == 0.5 == view.reward_interval_weight
    same = PatrolDecisionEnv(
        "office", config=PatrolConfig(n_robots=3, reward_interval_weight=0.5)
    )  # the option on the config: the same env
    assert same.par.config == view.par.config and same.reward_interval_weight == 0.5
    assert (
        PatrolDecisionEnv(
            "office", n_robots=3, reward_interval_weight=0.5, config=view.par.config
        ).par.config
        == view.par.config
    )  # a saved config with the keyword again
    with pytest.raises(ValueError, match="give it once"):
        PatrolDecisionEnv(
            "office", reward_interval_weight=0.5, config=PatrolConfig(reward_interval_weight=1.0)
        )
    linear = ExperimentalReward(interval_form="linear")
    own = PatrolDecisionEnv("office", reward_interval_weight=0.5, experimental=linear)
    assert own.par.config.env.reward.interval_weight == 0.0  # the view's own form
    with pytest.raises(ValueError, match="pays the exact form"):
        PatrolDecisionEnv(
            "office",
            experimental=linear,
            reward_interval_weight=0.5,
            config=(PatrolConfig(reward_interval_weight=0.5)),
        )


def test_a_learner_changes_the_weight_between_steps():
    """``episode_reward.set_interval_weight`` (the decision view's dual ascent): the next steps
    pay the new weight; only an env built with a weight > 0 keeps the sums; a bad weight is an
    error naming the option and changes nothing."""
    opts = dict(reward="none", n_robots=1, duration=95.0, start_vertices=[0])
    rewards, _ = shuttle(patrol_env.make(line_graph([10.0]), reward_interval_weight=2.0, **opts))
    env = patrol_env.make(line_graph([10.0]), reward_interval_weight=2.0, **opts)
    obs, _ = env.reset(seed=0)
    got = []
    while env.agents:
        if len(got) == 3:
            env.episode_reward.set_interval_weight(1.0)
        obs, rew, *_ = env.step({"robot_0": int(np.flatnonzero(obs["robot_0"]["action_mask"])[0])})
        got.append(rew["robot_0"])
    want = rewards[:3] + [r / 2 for r in rewards[3:]]
    assert got == pytest.approx(want, abs=1e-12)
    with pytest.raises(ValueError, match=r"reward_interval_weight=-1\.0"):
        env.episode_reward.set_interval_weight(-1.0)
    assert env.episode_reward.interval_weight == 1.0
    plain = patrol_env.make(line_graph([10.0]), **opts)
    with pytest.raises(ValueError, match="reward_interval_weight > 0"):
        plain.episode_reward.set_interval_weight(1.0)
    plain.episode_reward.set_interval_weight(0.0)  # off stays possible


def test_the_option_is_validated_and_stays_in_the_env_layer():
    for bad in (-1.0, float("nan"), "1"):
        with pytest.raises(ConfigError, match=r"^PatrolConfig\.reward_interval_weight = "):
            PatrolConfig(reward_interval_weight=bad)
    cfg = PatrolConfig(reward_interval_weight=0.5)
    assert cfg.env.reward.interval_weight == 0.5
    assert cfg.world == PatrolConfig().world  # the simulator never sees it
    assert PatrolConfig.from_dict(cfg.to_dict()) == cfg
    assert PatrolConfig.from_dict({"noise": 0.1}).reward_interval_weight == 0.0  # older saves
