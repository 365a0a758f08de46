"""Learned patrollers under faults: the per-robot idleness of the graph observation
(``obs_idleness="known"``), the decision view's episode variants, ``patrol-env train --set`` /
``--variant`` and the committed fault-trained model (docs/agents.md, "Learned patrollers under
faults")."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import patrol_env
from agents.decision_env import PatrolDecisionEnv
from patrol_env.config import ConfigError, PatrolConfig
from tests.helpers import run_rand

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "examples" / "models" / "graph_resilience"


def _options(**extra):
    return dict(n_robots=4, fidelity="ros", duration=400.0, obs_mode="graph", **extra)


def _idleness_columns(env, obs) -> dict[int, np.ndarray]:
    m = env.unwrapped.n_vertices
    return {
        int(a.split("_")[1]): np.array(o["observation"]["nodes"][:m, 0]) for a, o in obs.items()
    }


def test_known_idleness_is_the_shared_one_without_message_loss():
    """With a lossless message channel every visit reaches every robot: the per-robot tables
    are the team-wide last visits, observation for observation."""
    known = patrol_env.make("office", **_options(obs_idleness="known"))
    shared = patrol_env.make("office", **_options())
    a, b = [], []
    run_rand(known, 5, lambda o: a.append(_idleness_columns(known, o)))
    run_rand(shared, 5, lambda o: b.append(_idleness_columns(shared, o)))
    assert len(a) == len(b) > 10
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for i in x:
            np.testing.assert_array_equal(x[i], y[i])
    assert known.unwrapped.sim.message_draws == 0


def test_known_idleness_under_total_loss_is_each_robots_own_visits():
    """message_loss=1 delivers nothing: robot i's idleness of v is the time since its own last
    visit of v (0 at reset for every vertex, as the simulator's tables start)."""
    env = patrol_env.make("office", **_options(obs_idleness="known", message_loss=1.0))
    sim = env.unwrapped.sim
    scale = env.unwrapped.config.idleness_scale
    checked = []

    def check(obs):
        for i, col in _idleness_columns(env, obs).items():
            own = (sim.now - sim.last_visit_by[i]) / scale
            np.testing.assert_allclose(col, own, rtol=1e-6, atol=1e-5)
            shared = (sim.now - np.asarray(sim.last_visit)) / scale
            assert (col >= shared - 1e-5).all()
            checked.append(i)

    run_rand(env, 2, check)
    assert len(checked) > 20
    assert sim.messages_lost == sim.message_draws > 0


def test_known_idleness_rebuilds_from_the_visit_and_message_logs():
    """Under Bernoulli loss each robot's table is its own visits plus the visits whose message
    reached it: rebuilt by hand from the simulator's visit log and the message channel's draws
    (one per visit and other working robot, in visit order and receiver id order)."""
    env = patrol_env.make(
        "office", **_options(obs_idleness="known", message_loss=0.5, record_series=True)
    )
    sim = env.unwrapped.sim
    n = env.unwrapped.config.n_robots
    last = []
    run_rand(env, 3, lambda o: last.append((sim.now, _idleness_columns(env, o))))
    draws = sim.message_draws_log
    visits = sim.visit_log
    start = sum(1 for t, _, _ in visits if t == 0.0)  # the start vertices, before the tables

    def tables(until: float) -> np.ndarray:
        known = np.zeros((n, env.unwrapped.n_vertices))
        k = 0
        for t, r, v in visits[start:]:
            if t > until:
                break
            known[r, v] = max(known[r, v], t)
            for q in range(n):
                if q != r:
                    dt, link, _, ok = draws[k]
                    k += 1
                    assert (dt, link) == (t, (r, q))
                    if ok:
                        known[q, v] = max(known[q, v], t)
        return known

    assert len(draws) == (n - 1) * (len(visits) - start)
    assert 0 < sim.messages_lost < len(draws)
    checked = 0
    for now, cols in last:
        expected = tables(now)
        for i, col in cols.items():
            np.testing.assert_allclose(col, (now - expected[i]) / 100.0, atol=1e-4)
            checked += 1
    assert checked > 20


def test_known_idleness_skips_failed_receivers():
    """A robot that failed receives no visit messages: no draw is made for it."""
    env = patrol_env.make(
        "office",
        **_options(
            obs_idleness="known", message_loss=0.5, failures=((0.0, 1),), record_series=True
        ),
    )
    run_rand(env, 1, lambda o: None)
    receivers = {link[1] for _, link, _, _ in env.unwrapped.sim.message_draws_log}
    assert receivers and 1 not in receivers


def test_known_idleness_needs_the_graph_observation():
    with pytest.raises(ConfigError, match="obs_idleness"):
        PatrolConfig(obs_idleness="known")
    with pytest.raises(ConfigError, match="obs_idleness"):
        PatrolConfig(obs_mode="graph", obs_idleness="mine")
    assert PatrolConfig.from_dict({"obs_mode": "graph"}).obs_idleness == "shared"


def test_decision_view_draws_one_variant_per_episode():
    """Each reset draws a variant from the view's generator: the episode's config carries its
    fields; the same seed gives the same sequence of variants."""
    variants = [{"message_loss": 0.0, "exchange_loss": 0.0}, {"message_loss": 0.9}]

    def episodes(seed):
        env = PatrolDecisionEnv(
            "ring", n_robots=2, duration=30.0, fidelity="ros", variants=variants
        )
        env.reset(seed=seed)
        out = []
        for ep in range(8):
            if ep:
                env.reset()
            out.append((env.config.message_loss, env.config.exchange_loss))
            done = False
            while not done:
                _, _, _, done, _ = env.step(int(np.flatnonzero(env.action_masks())[0]))
        return out

    first = episodes(4)
    assert set(first) == {(0.0, 0.0), (0.9, 0.0)}
    assert episodes(4) == first


def test_decision_view_rejects_bad_variants():
    with pytest.raises(ValueError, match="variants"):
        PatrolDecisionEnv("ring", n_robots=2, variants={"message_loss": 0.5})
    with pytest.raises(ValueError, match="variants"):
        PatrolDecisionEnv("ring", n_robots=2, variants=[])
    with pytest.raises(ConfigError, match="message_loss"):
        PatrolDecisionEnv("ring", n_robots=2, fidelity="ros", variants=[{"message_loss": 2.0}])
    with pytest.raises(ValueError, match="spaces"):
        PatrolDecisionEnv(
            "ring", n_robots=2, obs_mode="graph", variants=[{}, {"obs_visit_stats": True}]
        )


def test_train_set_and_variant_flags_build_the_train_config():
    pytest.importorskip("sb3_contrib", reason="the RL extras (patrol_env[rl]) are not installed")
    from agents.cli import train_config
    from agents.train import TrainConfig, TrainConfigError
    from patrol_env.cli import build_parser

    args = build_parser().parse_args(
        [
            "train",
            "--policy",
            "graph",
            "--out",
            "x",
            "--fidelity",
            "ros",
            "--set",
            "failure_rate=0.67",
            "--set",
            "obs_idleness=known",
            "--variant",
            "message_loss=0.5 exchange_loss=0.5",
            "--variant",
            "message_loss=0",
        ]
    )
    cfg = train_config(args)
    assert cfg.env_options["failure_rate"] == 0.67
    assert cfg.env_options["obs_idleness"] == "known"
    assert [dict(v) for v in cfg.variants] == [
        {"message_loss": 0.5, "exchange_loss": 0.5},
        {"message_loss": 0},
    ]
    assert TrainConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(TrainConfigError, match="variants"):
        TrainConfig(variants=[{"map": "ring"}])
    with pytest.raises(TrainConfigError, match="message_loss"):
        TrainConfig(env_options={"fidelity": "ros"}, variants=[{"message_loss": -1.0}])


@pytest.mark.slow
def test_batched_env_reads_the_same_known_idleness_as_the_parallel_env():
    """The batched env writes each robot's own table too: row for row the parallel env's
    observations under message loss and robot failures, across automatic resets."""
    from tests.test_batch import _same_trajectories

    _same_trajectories(
        dict(
            n_robots=3,
            duration=120.0,
            fidelity="ros",
            obs_mode="graph",
            obs_idleness="known",
            message_loss=0.5,
            failures=[(30.0, 1)],
        ),
        faults=True,
    )


def test_the_committed_fault_model_runs_with_failures_and_loss(tmp_path):
    """examples/models/graph_resilience loads from another folder and drives a team through
    failures and message/exchange loss: every deciding robot gets a valid goal."""
    pytest.importorskip("sb3_contrib", reason="the RL extras (patrol_env[rl]) are not installed")
    from agents import load_policy

    copy = tmp_path / "elsewhere"
    shutil.copytree(MODEL, copy)
    policy = load_policy("ppo", copy)
    assert policy.env_options["obs_idleness"] == "known"
    config = PatrolConfig(
        map="cumberland",
        n_robots=6,
        fidelity="ros",
        duration=600.0,
        failures=((100.0, 2), (300.0, 4)),
        message_loss=0.9,
        exchange_loss=0.9,
    ).replace(action_mode=policy.action_mode, **policy.env_options)
    env = patrol_env.make("cumberland", config=config)
    obs, infos = env.reset(seed=0)
    policy.reset(env, seed=0)
    decisions = 0
    while env.agents:
        actions = policy.act(obs, infos)
        for agent, info in infos.items():
            if info["decision"]:
                mask = obs[agent]["action_mask"]
                assert mask[actions[agent]] == 1
                decisions += 1
        obs, _, _, _, infos = env.step(actions)
    summary = env.unwrapped.summary()
    assert decisions > 50
    assert summary["robots_remaining"] == 4 and summary["robot_failures"] == 2
    assert summary["messages_lost"] > 0
