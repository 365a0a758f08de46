"""The PettingZoo environment contract (docs/env.md)."""

from __future__ import annotations

import importlib
import re

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, render_test

import patrol_env
from tests.helpers import line_graph, patrolling_sim_map


def small_env(**kw):
    opts = dict(n_robots=3, duration=300.0)
    opts.update(kw)
    return patrol_env.make("office", **opts)


def test_parallel_api():
    """PettingZoo's parallel API test passes."""
    parallel_api_test(small_env(), num_cycles=2000)


def test_parallel_api_any_mode():
    """The API test also passes with goals anywhere on the graph."""
    parallel_api_test(small_env(action_mode="any"), num_cycles=500)


def test_aec_api():
    """The AEC form from patrol_env.env passes PettingZoo's AEC API test."""
    api_test(patrol_env.env("office", n_robots=3, duration=200.0), num_cycles=300)


@pytest.mark.slow
def test_render():
    """PettingZoo's render test passes and the frame is an HxWx3 uint8 image."""

    def fn(render_mode=None):
        return patrol_env.env("office", n_robots=3, duration=100.0, render_mode=render_mode)

    render_test(fn)
    e = small_env(render_mode="rgb_array")
    e.reset(seed=0)
    img = e.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 0  # something was drawn


def random_rollout(env, seed, steps=None):
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = []
    k = 0
    while env.agents and (steps is None or k < steps):
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(acts)
        a0 = env.possible_agents[0]
        trace.append(
            (
                infos[a0]["time"],
                tuple(sorted(rew.items())),
                tuple(o["observation"].tobytes() for o in obs.values()),
                tuple(i["decision"] for i in infos.values()),
                infos[a0]["f_score"],
                infos[a0]["exchanges"],
            )
        )
        k += 1
    return trace


def test_determinism_multi_step():
    """Two envs with the same seed give identical observations, rewards and metrics every step."""
    kw = dict(n_robots=4, noise=0.2, duration=900.0)
    t1 = random_rollout(small_env(**kw), seed=7)
    t2 = random_rollout(small_env(**kw), seed=7)
    assert len(t1) > 100
    assert t1 == t2
    e = small_env(**kw)
    assert random_rollout(e, seed=7) == random_rollout(e, seed=7)  # reset(seed) replays


def test_different_seeds_differ():
    """With sensor noise, different seeds give different episodes."""
    kw = dict(n_robots=4, noise=0.2, duration=600.0)
    assert random_rollout(small_env(**kw), 1) != random_rollout(small_env(**kw), 2)


def test_masks_never_empty_and_single_for_travellers():
    """Deciding robots may pick neighbours; every other robot has exactly one valid action."""
    env = small_env()
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    g = env.unwrapped.graph
    for _ in range(200):
        if not env.agents:
            break
        for a in env.agents:
            mask = obs[a]["action_mask"]
            assert mask.dtype == np.int8 and mask.sum() >= 1
            if infos[a]["decision"]:
                assert set(np.flatnonzero(mask)) == set(g.neighbors[infos[a]["vertex"]])
            else:
                assert mask.sum() == 1 and mask[infos[a]["goal"]] == 1
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, _, _, _, infos = env.step(acts)


def test_invalid_action_error_names_robot_action_and_valid_set():
    """With invalid_action="raise" a non-neighbour goal from a deciding robot raises with
    robot, action and valid set."""
    env = patrol_env.make(
        line_graph([5.0, 5.0]), n_robots=1, start_vertices=(0,), invalid_action="raise"
    )
    env.reset(seed=0)
    with pytest.raises(
        ValueError,
        match=re.escape("robot_0 at vertex 0, t=0.000: action 2 is not valid; valid actions: [1]"),
    ):
        env.step({"robot_0": 2})


def test_missing_action_is_an_error():
    """A deciding robot without an action is an error naming it."""
    env = small_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="robot_1 must decide"):
        env.step({"robot_0": env.unwrapped.graph.neighbors[env.unwrapped.view.vertex[0]][0]})


def test_lenient_mode_replaces_and_counts():
    """invalid_action='keep' (the default) replaces an invalid action by the lowest valid one
    and counts it."""
    env = patrol_env.make(line_graph([5.0, 5.0]), n_robots=1, start_vertices=(0,))
    assert env.config.invalid_action == "keep"
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"robot_0": 2})
    assert infos["robot_0"]["goal"] == 1
    assert infos["robot_0"]["invalid_actions"] == 1


def test_infos_carry_live_metrics():
    """Every agent's info has the decision flag and the live team metrics of docs/metrics.md as flat
    floats (NaN where undefined); env.metrics() gives the full dict."""
    env = small_env()
    obs, infos = env.reset(seed=0)
    keys = {
        "time",
        "avg_idleness",
        "worst_idleness",
        "system_error",
        "f_score",
        "f_score_quorum",
        "consensus_time",
        "tp_consensus",
        "fp_consensus",
        "algebraic_connectivity",
        "exchanges",
        "longest_gap",
    }
    for a in env.possible_agents:
        assert keys <= set(infos[a])
        assert infos[a]["decision"] is True
        assert all(isinstance(v, (bool, int, float)) for v in infos[a].values())
    assert infos["robot_0"]["system_error"] == pytest.approx(
        0.5 - 0.5 * 3 / (3 * env.unwrapped.n_vertices)
    )
    assert infos["robot_0"]["avg_idleness"] == -1.0  # undefined: no revisit yet at t = 0
    assert infos["robot_0"]["consensus_time"] == -1.0
    full = env.unwrapped.metrics()
    assert full["avg_idleness"] is None and set(full["belief_counts"]) == {
        "tp",
        "tn",
        "fp",
        "fn",
        "u",
    }


def test_idleness_reward_integrates_to_time_avg_idleness():
    """The default team reward sums to -duration * time_avg_idleness / scale**2."""
    env = small_env(duration=500.0)
    obs, infos = env.reset(seed=3)
    rng = np.random.default_rng(3)
    total = 0.0
    while env.agents:
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, rew, _, _, infos = env.step(acts)
        total += rew["robot_0"]
    m = env.unwrapped.summary()
    assert total == pytest.approx(-500.0 * m["time_avg_idleness"] / 100.0**2)


def test_observation_layout_matches_docstring():
    """The documented observation fields sit where the docstring says."""
    env = patrol_env.make(
        line_graph([10.0, 10.0]), n_robots=2, start_vertices=(0, 2), anomalies=(2,)
    )
    obs, _ = env.reset(seed=0)
    m = 3
    o = obs["robot_1"]["observation"]
    assert o.shape == (5 * m + 1,) == env.observation_space("robot_1")["observation"].shape
    assert o[:m].tolist() == [0, 0, 1]  # vertex one-hot
    assert o[m : 2 * m].tolist() == [0, 0, 1]  # goal one-hot (its vertex while deciding)
    assert o[2 * m : 3 * m].tolist() == [0, 0, 0]  # idleness at t = 0
    assert o[3 * m : 4 * m].tolist() == [0, 0, 1]  # own beliefs: measured its start vertex
    assert o[4 * m : 5 * m].tolist() == [1, 0, 0]  # robot 0's intention (its vertex)
    assert o[-1] == 0.0


def test_docstring_documents_the_real_spaces():
    """The env docstring's observation shape and version match the code."""
    doc = importlib.import_module("patrol_env.env").__doc__
    assert "(5m+1,) float32" in doc and "patrol_v0" in doc
    env = small_env()
    m = env.unwrapped.n_vertices
    sp = env.observation_space("robot_0")
    assert sp["observation"].shape == (5 * m + 1,) and sp["observation"].dtype == np.float32
    assert sp["action_mask"].shape == (m,) and sp["action_mask"].dtype == np.int8
    assert env.action_space("robot_0").n == m
    assert env.metadata["name"] == "patrol_v0"


def test_version_history_ends_the_docstring_and_names_the_current_version():
    """The docstring's last section is the Version History, and its newest entry is the
    version in ``metadata["name"]`` (a bump without an entry, or an entry without a bump, fails)."""
    import re

    doc = importlib.import_module("patrol_env.env").__doc__
    sections = re.findall(r"^(\S[^\n]*)\n-{3,}$", doc, flags=re.M)
    assert sections[-1] == "Version History"
    history = doc.split("Version History\n---------------\n", 1)[1]
    versions = [int(v) for v in re.findall(r"^\* v(\d+),", history, flags=re.M)]
    assert versions and versions == sorted(versions)
    name = small_env().metadata["name"]
    assert name == f"patrol_v{versions[-1]}"


@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"noise": -0.1}, "noise"),
        ({"comm_range": 0.0}, "comm_range"),
        ({"n_robots": 0}, "n_robots"),
        ({"start_vertices": (0, 99, 1)}, "vertex 99"),
        ({"anomalies": (40,)}, "vertex 40"),
        ({"action_mode": "teleport"}, "action_mode"),
        ({"duration": float("nan")}, "duration"),
    ],
)
def test_bad_config_is_rejected_at_construction(kw, msg):
    """Out-of-range options raise a ValueError naming the option at construction."""
    opts = dict(n_robots=3)
    opts.update(kw)
    with pytest.raises(ValueError, match=msg):
        patrol_env.make("office", **opts)


def test_misspelt_option_raises():
    """An unknown option raises TypeError naming it (no silent typo)."""
    with pytest.raises(TypeError, match="comm_rnage"):
        patrol_env.make("office", comm_rnage=3.0)


def test_cumberland_start_vertices_and_episode():
    """Cumberland with 8 robots starts at 30, 0, 12, 22, 33, 4, 26, 6 and runs to 3600 s."""
    env = patrol_env.make(patrolling_sim_map("cumberland"), anomalies=(30,))
    assert env.unwrapped.sim.start_vertices == (30, 0, 12, 22, 33, 4, 26, 6)
    random_rollout(env, seed=0)
    s = env.unwrapped.summary()
    assert s["time"] == 3600.0
    assert s["vertices_not_revisited"] == 0
    assert s["algebraic_connectivity"] > 0


def test_light_step_mode_gives_the_same_episode():
    """rollout's light mode (no observations, end-only metrics) changes nothing in the result."""
    import baselines

    summaries = []
    for mode in ("full", "light"):
        env = small_env(noise=0.1, duration=600.0)
        pol = baselines.make("SEBS")
        if mode == "full":
            pol.needs_observations = True  # forces the full path
        s = patrol_env.rollout(env, pol, seed=4)
        s.pop("wall_time")
        summaries.append(s)
    assert summaries[0] == summaries[1]


def test_record_before_reset_is_a_clear_error():
    """record() before any episode says to call reset()."""
    with pytest.raises(RuntimeError, match="reset"):
        small_env().record()


def test_replay_from_saved_config_and_seed():
    """A run rebuilt from its saved config JSON and seed reproduces the same summary."""
    import baselines
    from patrol_env.config import PatrolConfig

    env = patrol_env.make("office", n_robots=4, noise=0.2, duration=900.0)
    first = patrol_env.rollout(env, baselines.make("CR"), seed=11)
    saved = env.unwrapped.config.to_json()
    cfg = PatrolConfig.from_json(saved)
    again = patrol_env.rollout(patrol_env.make(cfg.map, config=cfg), baselines.make("CR"), seed=11)
    first.pop("wall_time")
    again.pop("wall_time")
    assert first == again
