"""The MARL-facing env surface: centralised state, reset options, graph observations, flat
infos, registration and the decision view's info mask (docs/env.md)."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test
from pettingzoo.test.state_test import state_test

import patrol_env
from agents import PatrolDecisionEnv
from patrol_env.graph_obs import NODE_FEATURES, VISIT_STAT_FEATURES
from patrol_env.state import robot_edge
from tests.helpers import line_graph


def random_steps(env, seed, steps=None):
    """Drive env with random masked actions; yield after each step."""
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    k = 0
    while env.agents and (steps is None or k < steps):
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, _, _, _, infos = env.step(acts)
        k += 1
        yield obs, infos


# ---- centralised state --------------------------------------------------------------------
def test_pettingzoo_state_test_passes():
    """PettingZoo's state test (AEC and parallel) accepts state() and state_space."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the state test samples actions without masks: the lenient mode keeps it running
        state_test(
            patrol_env.env("office", n_robots=3, duration=200.0, invalid_action="keep"),
            patrol_env.make("office", n_robots=3, duration=200.0),
            num_cycles=200,
        )


def test_state_holds_true_idleness_positions_goals_and_beliefs():
    """Every step: idleness and beliefs are the sim's; the (edge, progress) of each robot puts
    it exactly where the simulator says it is; the goal one-hot is its goal."""
    env = patrol_env.make("office", n_robots=4, noise=0.2, duration=600.0)
    sim, m, n = env.sim, env.n_vertices, 4
    xy = np.asarray(env.graph.pos, dtype=float)
    moving_seen = 0
    for _ in random_steps(env, seed=3):
        s = env.state()
        assert env.state_space.contains(s)
        np.testing.assert_allclose(s[:m], (sim.now - sim.last_visit) / 100.0, rtol=1e-6)
        for i in range(n):
            b = m + i * (4 * m + 1)
            a, z = int(np.argmax(s[b : b + m])), int(np.argmax(s[b + m : b + 2 * m]))
            prog = float(s[b + 2 * m])
            assert s[b : b + m].sum() == 1 and s[b + m : b + 2 * m].sum() == 1
            assert int(np.argmax(s[b + 2 * m + 1 : b + 3 * m + 1])) == sim.goal[i]
            np.testing.assert_array_equal(s[b + 3 * m + 1 : b + 4 * m + 1], sim.beliefs[i])
            here = xy[a] + prog * (xy[z] - xy[a])
            # the robot is on that edge where the simulator puts it (to float32 precision;
            # a straight-line edge drawing of the map, as the simulator moves along segments)
            assert np.allclose(here, sim.position(i), atol=1e-3), (i, a, z, prog)
            moving_seen += a != z
    assert moving_seen > 0  # the episode did catch robots on edges


@pytest.mark.parametrize("fidelity", ["ros", "fork"])
def test_state_positions_from_rest_points(fidelity):
    """With goal tolerance and abandoned legs robots start legs from rest points on edges:
    the state still gives one real edge per robot (no vertex -1) where the simulator puts it."""
    env = patrol_env.make("office", n_robots=4, duration=600.0, fidelity=fidelity)
    sim, m = env.sim, env.n_vertices
    xy = np.asarray(env.graph.pos, dtype=float)
    from_rest = 0
    for _ in random_steps(env, seed=2):
        for i in range(4):
            if not (sim.depart[i] <= sim.now < sim.arrival[i]) or sim.travel[i] <= 0:
                continue
            a, z, prog = robot_edge(sim, i)
            assert 0 <= a < m and 0 <= z < m and 0.0 <= prog <= 1.0
            from_rest += sim.leg[i][0][0] < 0 and a == sim.leg_edge0[i][0]
            assert np.allclose(xy[a] + prog * (xy[z] - xy[a]), sim.position(i), atol=1e-3)
    assert from_rest > 0  # the episode did catch robots leaving rest points


def test_robot_edge_while_standing_is_its_vertex():
    env = patrol_env.make("office", n_robots=2)
    env.reset(seed=0)
    assert robot_edge(env.sim, 0) == (env.sim.vertex[0], env.sim.vertex[0], 0.0)


# ---- reset options ------------------------------------------------------------------------
def test_reset_options_set_starts_and_anomalies_for_one_episode():
    env = patrol_env.make("office", n_robots=3)
    default = env.view.start_vertex
    env.reset(seed=0, options={"start_vertices": [5, 6, 7], "anomalies": [2, 9]})
    assert env.view.start_vertex == (5, 6, 7) and env.sim.anomalies == (2, 9)
    assert [env.sim.vertex[i] for i in range(3)] == [5, 6, 7]
    env.reset(seed=0)  # no options: the config's again
    assert env.view.start_vertex == default


def test_random_starts_are_drawn_per_reset_from_the_seed():
    env = patrol_env.make("office", n_robots=4, start_vertices="random")
    draws = {}
    for seed in range(6):
        env.reset(seed=seed)
        draws[seed] = env.view.start_vertex
        assert len(set(draws[seed])) == 4  # distinct
    env.reset(seed=2)
    assert env.view.start_vertex == draws[2]
    assert len(set(draws.values())) > 1
    env2 = patrol_env.make("office", n_robots=4)
    env2.reset(seed=1, options={"start_vertices": "random"})
    assert env2.view.start_vertex == draws[1]  # the option draws the same way


def test_bad_reset_options_raise_naming_the_option():
    env = patrol_env.make("office", n_robots=2)
    with pytest.raises(ValueError, match="start_vertices"):
        env.reset(seed=0, options={"start_vertices": [1]})
    with pytest.raises(ValueError, match="anomalies"):
        env.reset(seed=0, options={"anomalies": [99]})
    with pytest.raises(ValueError, match="start_vertices"):
        patrol_env.make("office", n_robots=2, start_vertices="everywhere")


# ---- flat infos, metrics(), invalid-action hint --------------------------------------------
def test_infos_are_flat_numbers_and_longest_gap_counts_open_gaps():
    """A robot shuttling between two vertices of a 3-vertex line never revisits vertex 2:
    worst_idleness ignores it, longest_gap does not."""
    env = patrol_env.make(line_graph([5.0, 5.0]), n_robots=1, start_vertices=(0,), duration=300.0)
    obs, infos = env.reset(seed=0)
    while env.agents:
        v = infos["robot_0"]["vertex"]
        obs, _, _, _, infos = env.step({"robot_0": 1 if v == 0 else 0})
    info = infos["robot_0"]
    assert all(isinstance(x, (bool, int, float)) for x in info.values())
    s = env.summary()
    assert s["vertices_not_revisited"] == 1 and info["vertices_not_revisited"] == 1.0
    assert s["longest_gap"] == pytest.approx(300.0) and info["longest_gap"] == pytest.approx(300)
    assert s["worst_idleness"] < 300.0


def test_invalid_action_error_names_the_lenient_mode():
    opts = dict(n_robots=1, start_vertices=(0,), invalid_action="raise")
    env = patrol_env.make(line_graph([5.0, 5.0]), **opts)
    env.reset(seed=0)
    with pytest.raises(ValueError, match='invalid_action="keep"'):
        env.step({"robot_0": 2})
    view = PatrolDecisionEnv(line_graph([5.0, 5.0]), **opts)
    view.reset(seed=0)
    with pytest.raises(ValueError, match='invalid_action="keep"'):
        view.step(2)


def test_registered_after_import_patrol_env():
    assert patrol_env.DECISION_ENV_ID in gymnasium.registry
    env = gymnasium.make("patrol_env/PatrolDecision-v0", map="ring", n_robots=2)
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["action_mask"], env.unwrapped.action_masks())


# ---- graph observations -------------------------------------------------------------------
def test_graph_observation_by_hand_on_a_line():
    """Line 0-1-2 (4 m, 6 m), robots at 0 and 2, padded to 5 vertices."""
    env = patrol_env.make(
        line_graph([4.0, 6.0]),
        n_robots=2,
        start_vertices=(0, 2),
        obs_mode="graph",
        max_vertices=5,
        speed=2.0,
        idleness_scale=10.0,
    )
    obs, _ = env.reset(seed=0)
    o = obs["robot_0"]["observation"]
    assert env.observation_space("robot_0")["observation"].contains(o)
    assert env.action_space("robot_0") == gymnasium.spaces.Discrete(5)
    e = np.zeros((5, 5), np.float32)
    e[0, 1] = e[1, 0] = 4.0 / (2.0 * 10.0)
    e[1, 2] = e[2, 1] = 6.0 / (2.0 * 10.0)
    np.testing.assert_allclose(o["edges"], e)
    np.testing.assert_array_equal(o["node_mask"], [1, 1, 1, 0, 0])
    np.testing.assert_array_equal(o["robot"], [0, 2])
    col = {f: NODE_FEATURES.index(f) for f in NODE_FEATURES}
    nodes = o["nodes"]
    np.testing.assert_array_equal(nodes[:, col["robots_present"]], [0, 0, 1, 0, 0])
    np.testing.assert_array_equal(nodes[:, col["intentions"]], [0, 0, 1, 0, 0])
    np.testing.assert_array_equal(nodes[:, col["own_vertex"]], [1, 0, 0, 0, 0])
    np.testing.assert_array_equal(nodes[:, col["idleness"]], 0.0)
    np.testing.assert_array_equal(obs["robot_0"]["action_mask"], [0, 1, 0, 0, 0])
    # robot 0 heads for 1, robot 1 for 1: at robot 0's arrival (t > 0) robot 1 is travelling
    obs, _, _, _, infos = env.step({"robot_0": 1, "robot_1": 1})
    o1 = obs["robot_0"]["observation"]["nodes"]
    t = infos["robot_0"]["time"]
    assert o1[0, col["idleness"]] == pytest.approx(t / 10.0, rel=1e-6)
    assert o1[1, col["idleness"]] == 0.0  # just visited
    assert o1[1, col["intentions"]] == 1.0  # robot 1's goal
    assert o1[:, col["robots_present"]].sum() == 0.0  # robot 1 is on the way


def test_visit_stat_columns_by_hand_on_one_edge():
    """One robot shuttling 0 -> 1 -> 0 -> 1 on one 4 m edge: the mean completed interval and
    the weight 1/(c+1) of each vertex after each arrival (the start at t = 0 is a visit)."""
    env = patrol_env.make(
        line_graph([4.0]),
        n_robots=1,
        start_vertices=(0,),
        obs_mode="graph",
        obs_visit_stats=True,
        idleness_scale=10.0,
    )
    col = {f: i for i, f in enumerate(NODE_FEATURES + VISIT_STAT_FEATURES)}
    obs, _ = env.reset(seed=0)
    nodes = obs["robot_0"]["observation"]["nodes"]
    assert nodes.shape == (2, 8)
    np.testing.assert_array_equal(nodes[:, col["mean_interval"]], [0.0, 0.0])
    np.testing.assert_array_equal(nodes[:, col["interval_weight"]], [1.0, 1.0])
    times = []
    for goal in (1, 0, 1):
        obs, _, _, _, infos = env.step({"robot_0": goal})
        times.append(infos["robot_0"]["time"])
        assert env.observation_space("robot_0")["observation"].contains(
            obs["robot_0"]["observation"]
        )
    t1, t2, t3 = times
    nodes = obs["robot_0"]["observation"]["nodes"]
    # vertex 0: one interval (0 -> t2); vertex 1: one interval (t1 -> t3)
    np.testing.assert_allclose(
        nodes[:, col["mean_interval"]], [t2 / 10.0, (t3 - t1) / 10.0], rtol=1e-6
    )
    np.testing.assert_array_equal(nodes[:, col["interval_weight"]], [0.5, 0.5])
    # the other columns are those of the plain graph observation
    plain = patrol_env.make(
        line_graph([4.0]), n_robots=1, start_vertices=(0,), obs_mode="graph", idleness_scale=10.0
    )
    plain.reset(seed=0)
    for goal in (1, 0, 1):
        p_obs, *_ = plain.step({"robot_0": goal})
    np.testing.assert_array_equal(p_obs["robot_0"]["observation"]["nodes"], nodes[:, :6])


def test_visit_stats_need_the_graph_observation():
    with pytest.raises(ValueError, match="obs_visit_stats.*obs_mode"):
        patrol_env.make("office", obs_visit_stats=True)


def test_graph_mode_with_visit_stats_passes_the_parallel_api_test():
    parallel_api_test(
        patrol_env.make(
            "office", n_robots=3, duration=200.0, obs_mode="graph", obs_visit_stats=True
        ),
        num_cycles=300,
    )


def test_graph_mode_passes_the_parallel_api_test():
    parallel_api_test(
        patrol_env.make("office", n_robots=3, duration=200.0, obs_mode="graph", max_vertices=48),
        num_cycles=300,
    )


def test_max_vertices_below_map_size_is_an_error():
    with pytest.raises(ValueError, match="max_vertices"):
        patrol_env.make("office", obs_mode="graph", max_vertices=10)


# ---- decision view: graph mode and several maps ---------------------------------------------
def test_decision_view_graph_mode_patches_intentions_within_an_instant():
    view = PatrolDecisionEnv("office", n_robots=3, obs_mode="graph", max_vertices=48)
    obs, info = view.reset(seed=0)
    assert view.observation_space.contains(obs) and view.action_space.n == 48
    first = info["robot"]
    goal = int(np.flatnonzero(info["action_mask"])[0])
    obs2, _, _, _, info2 = view.step(goal)
    assert info2["robot"] != first  # the next robot of the same instant
    col = NODE_FEATURES.index("intentions")
    before = view.par.observe(info2["robot"])["nodes"][:, col]
    assert obs2["nodes"][goal, col] == before[goal] + 1.0


def test_map_sampler_trains_across_maps_and_team_sizes():
    view = PatrolDecisionEnv(
        maps=[("ring", 2), ("grid", 3)], obs_mode="graph", max_vertices=30, duration=100.0
    )
    seen = set()
    for seed in range(8):
        view.reset(seed=seed)
        seen.add((view.m, view.n))
        assert view.observation_space.contains(view._observation())
    assert seen == {(20, 2), (25, 3)}
    flat = PatrolDecisionEnv(maps=["ring", "grid"])  # flat observations differ in size
    with pytest.raises(ValueError, match="observation/action spaces"):
        for seed in range(8):
            flat.reset(seed=seed)


def test_state_space_is_finite():
    env = patrol_env.make("office", n_robots=2, duration=500.0)
    assert np.all(np.isfinite(env.state_space.high))
    assert env.state_space.high[0] == pytest.approx(5.0)
    assert not math.isinf(float(env.state_space.low.min()))


def test_cli_parses_maps_start_vertices_and_metric():
    """--maps MAP[:N], --start-vertices default|random|ids and --metric choices."""
    import argparse

    from agents import cli

    assert cli._maps("office:8,../x/cumberland.graph:4,ring") == [
        ("office", 8),
        ("../x/cumberland.graph", 4),
        ("ring", None),
    ]
    assert cli._start_vertices("default") is None
    assert cli._start_vertices("random") == "random"
    assert cli._start_vertices("3,4") == (3, 4)
    assert cli._start_vertices(None) is cli._UNSET
    p = argparse.ArgumentParser()
    cli.add_parsers(p.add_subparsers())
    args = p.parse_args(
        ["evaluate", "runs/x", "--best", "--start-vertices", "default", "--anomalies", "30"]
    )
    assert args.metric == "time_avg_idleness" and args.anomalies == "30"
    with pytest.raises(SystemExit):
        p.parse_args(["evaluate", "runs/x", "--metric", "speed"])


def test_checkers_accept_the_graph_view():
    """gymnasium's and SB3's env checkers accept the graph-mode decision view."""
    from gymnasium.utils.env_checker import check_env

    sb3_checker = pytest.importorskip(
        "stable_baselines3.common.env_checker", reason="stable-baselines3 not installed"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for checker in (check_env, sb3_checker.check_env):
            checker(
                PatrolDecisionEnv(
                    "ring",
                    n_robots=2,
                    duration=60.0,
                    obs_mode="graph",
                    max_vertices=24,
                    invalid_action="keep",
                )
            )
