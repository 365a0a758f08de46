"""The single-agent decision view: serving order, reward attribution, masks, Gymnasium API."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents
import patrol_env
from agents import ExperimentalReward, PatrolDecisionEnv
from tests.helpers import line_graph, star_graph

OPTS = {"n_robots": 3, "duration": 300.0}


def star():
    return star_graph([5.0, 5.0, 8.0, 12.0])


def run_view(env: PatrolDecisionEnv, seed: int = 0, action_seed: int = 1):
    """One episode with random masked actions; a record per served decision."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    rec = []
    while True:
        mask = env.action_masks()
        a = int(rng.choice(np.flatnonzero(mask)))
        robot, t = info["robot"], info["time"]
        obs2, r, term, trunc, info = env.step(a)
        rec.append(
            {
                "robot": robot,
                "time": t,
                "action": a,
                "reward": r,
                "obs": obs,
                "mask": mask,
                "term": term,
                "trunc": trunc,
            }
        )
        obs = obs2
        if term or trunc:
            return rec, info


def shuttle(env: PatrolDecisionEnv) -> tuple[list[float], list[float]]:
    """One episode (seed 0) of a robot with a single valid goal per decision (a shuttle on
    one edge): the rewards served and the decision times."""
    _, info = env.reset(seed=0)
    rewards, times = [], []
    while True:
        times.append(info["time"])
        (goal,) = np.flatnonzero(env.action_masks())
        _, r, _, trunc, info = env.step(goal)
        rewards.append(r)
        if trunc:
            return rewards, times


def replay(graph, opts, seed, rec, gamma=1.0, attribution="robot", rate=0.0):
    """Replay the served actions on a parallel env; the expected reward of each decision,
    computed from the parallel env's per-step rewards, plus the parallel observations/masks."""
    par = patrol_env.make(graph, **opts)
    n = par.config.n_robots
    obs, infos = par.reset(seed=seed)
    acc, tau = [0.0] * n, [0.0] * n
    expected, seen, k = [], [], 0
    team_total = 0.0
    while par.agents:
        deciding = sorted(int(a.rsplit("_", 1)[1]) for a, inf in infos.items() if inf["decision"])
        t_dec = infos["robot_0"]["time"]
        actions = {}
        for i in deciding:
            d = rec[k]
            assert d["robot"] == i and d["time"] == t_dec
            seen.append(
                (obs[f"robot_{i}"]["observation"].copy(), obs[f"robot_{i}"]["action_mask"].copy())
            )
            expected.append(acc[i] if attribution == "robot" else 0.0)
            acc[i], tau[i] = 0.0, t_dec
            actions[f"robot_{i}"] = d["action"]
            k += 1
        obs, rew, _, _, infos = par.step(actions)
        t = infos["robot_0"]["time"]
        r = [rew[f"robot_{i}"] for i in range(n)]
        team_total += sum(r)
        r = [x - rate * (t - t_dec) for x in r]
        if attribution == "robot":
            for i in range(n):
                acc[i] += r[i] * gamma ** (t - tau[i])
        else:
            expected[-1] += sum(r) * gamma ** (t - t_dec)
    expected[-1] += sum(acc)
    return expected, seen, team_total, par.summary()


def test_check_env_passes():
    """gymnasium's env checker accepts the view (lenient invalid actions, as it samples)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(PatrolDecisionEnv(star(), invalid_action="keep", **OPTS))


def test_registered_id_builds_the_view():
    """gymnasium.make with the registered id gives the view, with action_masks reachable."""
    env = gymnasium.make(agents.ENV_ID, map="ring", n_robots=2, duration=60.0)
    obs, _ = env.reset(seed=0)
    assert isinstance(env.unwrapped, PatrolDecisionEnv)
    assert obs.shape == env.observation_space.shape == (5 * 20 + 1,)
    assert env.get_wrapper_attr("action_masks")().sum() == 2


def test_each_decision_is_served_exactly_once():
    """Decisions served per robot equal the parallel env's decision counts."""
    env = PatrolDecisionEnv(star(), **OPTS)
    rec, info = run_view(env)
    s = env.par.summary()
    assert env.decision_counts.tolist() == s["decisions_per_robot"]
    assert len(rec) == s["decisions"] == info["episode_metrics"]["decisions"]


def test_decisions_are_served_in_event_order_then_id_order():
    """Served decisions have non-decreasing times, and increasing ids at equal times."""
    rec, _ = run_view(PatrolDecisionEnv(star(), **OPTS))
    keys = [(d["time"], d["robot"]) for d in rec]
    assert all(a < b for a, b in zip(keys, keys[1:]))
    assert [d["robot"] for d in rec[:3]] == [0, 1, 2]  # all decide at t = 0


def test_robot_attribution_sums_team_reward_since_previous_decision():
    """Each decision's reward is the team reward since that robot's previous decision."""
    env = PatrolDecisionEnv(star(), **OPTS)
    rec, _ = run_view(env)
    expected, _, _, _ = replay(star(), OPTS, 0, rec)
    assert [d["reward"] for d in rec] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert [d["reward"] for d in rec[:3]] == [0.0, 0.0, 0.0]  # first decisions: nothing yet


def test_discounted_attribution_uses_simulated_time():
    """With time_gamma g the reward is sum_k r_k * g**(t_k - t_previous_decision)."""
    env = PatrolDecisionEnv(star(), time_gamma=0.97, **OPTS)
    rec, _ = run_view(env)
    expected, _, _, _ = replay(star(), OPTS, 0, rec, gamma=0.97)
    assert [d["reward"] for d in rec] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_event_attribution_gives_each_step_reward_to_the_decision_that_triggers_it():
    """attribution="event": the last decider of an instant gets the following step's reward."""
    env = PatrolDecisionEnv(star(), attribution="event", **OPTS)
    rec, _ = run_view(env)
    expected, _, _, _ = replay(star(), OPTS, 0, rec, attribution="event")
    assert [d["reward"] for d in rec] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert rec[0]["reward"] == rec[1]["reward"] == 0.0  # robots 0, 1 served before robot 2


@pytest.mark.parametrize("attribution", ["robot", "event"])
def test_episode_rewards_sum_to_every_robots_team_return(attribution):
    """Leftovers are paid at the end: view rewards sum to the parallel rewards of all robots."""
    env = PatrolDecisionEnv(star(), attribution=attribution, **OPTS)
    rec, _ = run_view(env)
    _, _, team_total, s = replay(star(), OPTS, 0, rec)
    total = sum(d["reward"] for d in rec)
    assert total == pytest.approx(team_total, rel=1e-12)
    # the env's documented identity: the team return is -duration * time_avg_idleness / scale^2
    assert total == pytest.approx(-3 * 300.0 * s["time_avg_idleness"] / 100.0**2, rel=1e-9)


def test_average_reward_subtracts_the_previous_episodes_reward_rate():
    """average_reward=True: the second episode's rewards are r - rho * dt, rho from the first."""
    env = PatrolDecisionEnv(star(), average_reward=True, **OPTS)
    first, _ = run_view(env)
    _, _, team_total, _ = replay(star(), OPTS, 0, first)
    assert [d["reward"] for d in first] == pytest.approx(
        replay(star(), OPTS, 0, first)[0], rel=1e-12, abs=1e-12
    )  # rho = 0 in episode 1
    rho = team_total / (3 * 300.0)
    assert env.reward_rate == pytest.approx(rho, rel=1e-12)
    second, _ = run_view(env)
    expected, _, _, _ = replay(star(), OPTS, 0, second, rate=rho)
    assert [d["reward"] for d in second] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert sum(d["reward"] for d in second) == pytest.approx(0.0, abs=1e-9)  # same episode


def test_single_robot_reward_is_the_previous_step_reward():
    """With one robot each decision gets exactly the parallel step that led to it."""
    g, opts = line_graph([5.0, 5.0, 5.0]), {"n_robots": 1, "duration": 100.0}
    rec, _ = run_view(PatrolDecisionEnv(g, **opts))
    par = patrol_env.make(g, **opts)
    par.reset(seed=0)
    rewards = [par.step({"robot_0": d["action"]})[1]["robot_0"] for d in rec]
    assert [d["reward"] for d in rec[1:-1]] == pytest.approx(rewards[:-2], rel=1e-12)
    assert rec[-1]["reward"] == pytest.approx(rewards[-2] + rewards[-1], rel=1e-12)


def test_masks_and_observations_pass_through():
    """The served robot's mask is the parallel env's; so is its observation (first decider)."""
    env = PatrolDecisionEnv(star(), **OPTS)
    rec, _ = run_view(env)
    _, seen, _, _ = replay(star(), OPTS, 0, rec)
    graph = env.par.graph
    for d, (o, mask) in zip(rec, seen):
        assert d["mask"].dtype == bool
        assert np.array_equal(d["mask"], mask.astype(bool))
        v = int(np.argmax(o[: graph.n_vertices]))
        assert np.flatnonzero(d["mask"]).tolist() == list(graph.neighbors[v])
    first = [k for k, d in enumerate(rec) if k == 0 or d["time"] != rec[k - 1]["time"]]
    for k in first:
        assert np.array_equal(rec[k]["obs"], seen[k][0])


def test_intentions_include_goals_chosen_earlier_at_the_same_instant():
    """Robot 1 at t = 0 sees robot 0's new goal in its intention counts."""
    env = PatrolDecisionEnv(star(), n_robots=2, start_vertices=(0, 1), duration=100.0)
    m = env.m
    env.reset(seed=0)
    par_obs = env.par.observe(1).copy()
    obs, *_ = env.step(3)  # robot 0: centre -> leaf 3
    assert obs[4 * m + 3] == par_obs[4 * m + 3] + 1
    assert obs[4 * m + 0] == par_obs[4 * m + 0] - 1
    assert np.array_equal(
        np.delete(obs, [4 * m, 4 * m + 3]), np.delete(par_obs, [4 * m, 4 * m + 3])
    )


def test_robot_id_option_appends_a_one_hot():
    """robot_id=True appends the served robot's one-hot to the observation."""
    env = PatrolDecisionEnv(star(), robot_id=True, **OPTS)
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == (5 * 5 + 1 + 3,)
    assert obs[-3:].tolist() == [1.0, 0.0, 0.0]
    obs, *_ = env.step(int(np.flatnonzero(env.action_masks())[0]))
    assert obs[-3:].tolist() == [0.0, 1.0, 0.0]


def test_invalid_action_names_robot_and_valid_set():
    """A masked-out action raises ValueError naming the robot and the valid actions."""
    env = PatrolDecisionEnv(
        star(), n_robots=1, start_vertices=(1,), duration=50.0, invalid_action="raise"
    )
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"robot_0 .*action 2 .*valid actions: \[0\]"):
        env.step(2)


def test_episode_ends_by_truncation_only():
    """The last step truncates (never terminates) and stepping further raises."""
    env = PatrolDecisionEnv(star(), **OPTS)
    rec, info = run_view(env)
    assert rec[-1]["trunc"] and not any(d["term"] for d in rec)
    assert not any(d["trunc"] for d in rec[:-1])
    assert info["time"] == 300.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_same_seed_same_episode():
    """Two runs with the same seeds give identical observations and rewards."""
    a, _ = run_view(PatrolDecisionEnv(star(), noise=0.2, **OPTS), seed=3)
    b, _ = run_view(PatrolDecisionEnv(star(), noise=0.2, **OPTS), seed=3)
    assert [d["reward"] for d in a] == [d["reward"] for d in b]
    assert all(np.array_equal(x["obs"], y["obs"]) for x, y in zip(a, b))


def test_bad_view_options_raise():
    """Unknown attribution, out-of-range time_gamma and misspelt env options raise."""
    with pytest.raises(ValueError, match="attribution"):
        PatrolDecisionEnv(star(), attribution="team")
    with pytest.raises(ValueError, match="time_gamma"):
        PatrolDecisionEnv(star(), time_gamma=0.0)
    with pytest.raises(TypeError, match="n_robot"):
        PatrolDecisionEnv(star(), n_robot=2)


def test_squared_idleness_term_integrates_the_squared_idleness_of_the_visit_log():
    """ExperimentalReward(sq_weight=w): the episode's rewards sum to -w * n * integral of
    sum_v idleness^2 / (m * scale^3), the integral computed from the visit log (each gap of length g adds
    g^3 / 3)."""
    from agents.decision_env import squared_idleness_integral

    w = 2.0
    env = PatrolDecisionEnv(
        star(),
        reward="none",
        experimental=ExperimentalReward(sq_weight=w),
        record_series=True,
        **OPTS,
    )
    rec, _ = run_view(env)
    visits = np.asarray(env.par.record()["visits"], dtype=float).reshape(-1, 3)
    integral = 0.0
    for v in range(env.m):
        times = np.concatenate([[0.0], np.sort(visits[visits[:, 2] == v, 0]), [300.0]])
        integral += float((np.diff(times) ** 3).sum()) / 3.0
    total = sum(d["reward"] for d in rec)
    assert total == pytest.approx(-w * 3 * integral / (env.m * 100.0**3), rel=1e-9)
    # one step by hand: last visits 0 and 0 at t0 = 10; vertex 1 visited at 15; t1 = 20
    got = squared_idleness_integral(np.zeros(2), np.array([0.0, 15.0]), 10.0, 20.0)
    assert got == pytest.approx((20**3 - 10**3) / 3 + (15**3 - 10**3) / 3 + 5**3 / 3)
    with pytest.raises(ValueError, match="sq_weight"):
        PatrolDecisionEnv(star(), experimental={"sq_weight": -1.0})
    with pytest.raises(TypeError, match=r"experimental=ExperimentalReward\(sq_weight"):
        PatrolDecisionEnv(star(), reward_sq_weight=1.0)


def test_visit_bonus_term_pays_b_over_m_scale_squared_per_registered_visit():
    """ExperimentalReward(visit_bonus=b): + b / (m * scale^2) per visit, a team term (every
    robot gets it).  By hand: one robot shuttles on a single 10 m edge (m = 2, scale 100, b = 100, so c =
    0.005 per visit), reward "none", 35 s: it decides at 0, then at each arrival (a visit;
    about 12.6 s per leg with the graph fidelity's acceleration), so the served rewards are
    0 (first decision), then c per decision (the visit that ended the previous leg)."""
    env = PatrolDecisionEnv(
        line_graph([10.0]),
        reward="none",
        experimental=ExperimentalReward(visit_bonus=100.0),
        n_robots=1,
        duration=35.0,
        start_vertices=[0],
    )
    rewards, times = shuttle(env)  # the other end of the edge each time
    c = 100.0 / (2 * 100.0**2)
    assert len(times) == 3 and times[0] == 0.0 and 10.0 < times[1] < times[2] < 35.0
    assert env.par.sim.n_visits == 1 + 2  # the start vertex at t = 0, then two arrivals
    assert rewards == pytest.approx([0.0, c, c], abs=1e-12)
    # a random episode with three robots on the star: the rewards sum to n * c * (visits
    # registered after t = 0), counted from the visit log
    b = 250.0
    env = PatrolDecisionEnv(
        star(),
        reward="none",
        experimental=ExperimentalReward(visit_bonus=b),
        record_series=True,
        **OPTS,
    )
    rec, _ = run_view(env)
    visits = np.asarray(env.par.record()["visits"], dtype=float).reshape(-1, 3)
    later = int((visits[:, 0] > 0).sum())
    assert later > 10
    total = sum(d["reward"] for d in rec)
    assert total == pytest.approx(3 * later * b / (env.m * 100.0**2), rel=1e-12)
    with pytest.raises(ValueError, match="visit_bonus"):
        PatrolDecisionEnv(star(), experimental=ExperimentalReward(visit_bonus=-1.0))


def test_interval_term_pays_the_change_of_each_vertex_mean_revisit_interval():
    """reward_interval_weight=w: per visit of v closing an interval iv, -w * T / (m s^2) times
    the change of v's mean interval (iv for its first interval, (iv - g_v) / (c_v + 1) after).
    By hand: one robot shuttles on a single 10 m edge (m = 2, scale 100, T = 95 s, w = 2),
    starting at vertex 0 (a visit at t = 0); it decides at 0 and at each arrival t1 < ... < t6
    (a visit each; 12.6 s for the first leg, 15.1 s for the others, so the 7th arrival is
    after 95 s).  Visits: 1 at t1 (its
    first, no interval), 0 at t2 (first interval: + t2), 1 at t3 (+ t3 - t1), 0 at t4 (mean
    t2 -> t4 / 2), 1 at t5 (mean t3 - t1 -> (t5 - t1) / 2), 0 at t6 (mean t4 / 2 -> t6 / 3).
    The reward served at the decision at t_k is the term of the visit at t_k."""
    w, T = 2.0, 95.0
    env = PatrolDecisionEnv(
        line_graph([10.0]),
        reward="none",
        reward_interval_weight=w,
        n_robots=1,
        duration=T,
        start_vertices=[0],
    )
    rewards, times = shuttle(env)
    assert len(times) == 7 and times[0] == 0.0 and times[6] < T < times[6] + 15.0
    _, t1, t2, t3, t4, t5, t6 = times
    changes = [0.0, 0.0, t2, t3 - t1, t4 / 2 - t2, (t5 - t1) / 2 - (t3 - t1), t6 / 3 - t4 / 2]
    c = w * T / (2 * 100.0**2)
    assert rewards == pytest.approx([-c * d for d in changes], abs=1e-12)
    assert sum(rewards) == pytest.approx(-c * (t6 / 3 + (t5 - t1) / 2), abs=1e-12)
    # a random episode with three robots on the star, every vertex revisited: the rewards sum
    # to -n * w * T / s^2 times the simulator's average idleness (a team term, n robots)
    env = PatrolDecisionEnv(star(), reward="none", reward_interval_weight=0.5, **OPTS)
    rec, _ = run_view(env)
    s = env.par.summary()
    assert s["vertices_not_revisited"] == 0
    total = sum(d["reward"] for d in rec)
    assert total == pytest.approx(
        -3 * 0.5 * env.config.duration * s["avg_idleness"] / 100.0**2, rel=1e-9
    )
    with pytest.raises(ValueError, match="reward_interval_weight"):
        PatrolDecisionEnv(star(), reward_interval_weight=float("nan"))


def test_continuous_interval_term_integrates_the_mean_interval_if_visited_now():
    """ExperimentalReward(interval_form="continuous"): minus w / (m s^2) times the integral of
    sum_v h_v(t), h_v = (S_v + t - last_v) / (c_v + 1).  By hand, the shuttle of the test above
    (same times t1..t6; vertex 0 visited at 0, t2, t4, t6; vertex 1 first at t1, then t3, t5):
    h_0 = t, t/2, t/3, t/4 after 0, t2, t4, t6 (its interval sum is its last visit time);
    h_1 = t (its idleness, no visit yet), then t - t1, (t - t1) / 2, (t - t1) / 3 after t1, t3,
    t5.  The decision at t_k is served the integral over [t_(k-1), t_k]; the last one also gets
    [t6, T]."""
    w, T = 2.0, 95.0
    env = PatrolDecisionEnv(
        line_graph([10.0]),
        reward="none",
        reward_interval_weight=w,
        experimental=ExperimentalReward(interval_form="continuous"),
        n_robots=1,
        duration=T,
        start_vertices=[0],
    )
    rewards, times = shuttle(env)
    assert len(times) == 7
    _, t1, t2, t3, t4, t5, t6 = times

    def sq(a, b, at=0.0):  # integral of (t - at) over [a, b]
        return ((b - at) ** 2 - (a - at) ** 2) / 2

    steps = [
        sq(0, t1) * 2,
        sq(t1, t2) + sq(t1, t2, t1),
        sq(t2, t3) / 2 + sq(t2, t3, t1),
        sq(t3, t4) / 2 + sq(t3, t4, t1) / 2,
        sq(t4, t5) / 3 + sq(t4, t5, t1) / 2,
        sq(t5, t6) / 3 + sq(t5, t6, t1) / 3,
        sq(t6, T) / 4 + sq(t6, T, t1) / 3,
    ]
    c = w / (2 * 100.0**2)
    expected = [0.0, *steps[:5], steps[5] + steps[6]]
    assert rewards == pytest.approx([-c * d for d in expected], abs=1e-12)
    # a steady patrol: the sum is close to -n * w * T / s^2 times the average idleness
    env = PatrolDecisionEnv(
        star(),
        reward="none",
        reward_interval_weight=0.5,
        experimental=ExperimentalReward(interval_form="continuous"),
        **OPTS,
    )
    rec, _ = run_view(env)
    s = env.par.summary()
    total = sum(d["reward"] for d in rec)
    exact = -3 * 0.5 * env.config.duration * s["avg_idleness"] / 100.0**2
    assert total == pytest.approx(exact, rel=0.15) and total != pytest.approx(exact, rel=1e-6)
    with pytest.raises(ValueError, match="interval_form"):
        PatrolDecisionEnv(
            star(), reward_interval_weight=1.0, experimental={"interval_form": "uniform"}
        )
    with pytest.raises(ValueError, match="did you mean 'interval_form'"):
        ExperimentalReward.from_dict({"interval_forms": "linear"})


def test_linear_interval_term_pays_the_reference_interval_squared_per_revisit():
    """ExperimentalReward(interval_form="linear"): each visit that closes an interval of v pays
    ``+ w / (m s^2) * g_v^2``.  The first episode has no reference, so g_v = t / c_v (c_v
    counting the interval just closed); at its end the reference becomes T / c_v per vertex
    (the shuttle of the tests above: vertex 0 closes 3 intervals, vertex 1 two), and the next
    episodes pay those.  With the same episode again, the average with weight 1/2 keeps it."""
    w, T = 2.0, 95.0
    env = PatrolDecisionEnv(
        line_graph([10.0]),
        reward="none",
        reward_interval_weight=w,
        experimental=ExperimentalReward(interval_form="linear"),
        n_robots=1,
        duration=T,
        start_vertices=[0],
    )
    c = w / (2 * 100.0**2)
    assert env.interval_reference() is None
    for episode in range(3):
        rewards, times = shuttle(env)
        assert len(times) == 7
        _, t1, t2, t3, t4, t5, t6 = times
        if episode == 0:
            g = [t2, t3, t4 / 2, t5 / 2, t6 / 3]
        else:
            g = [T / 3, T / 2, T / 3, T / 2, T / 3]
        assert rewards == pytest.approx([0.0, 0.0, *(c * x * x for x in g)], abs=1e-12)
        assert env.interval_reference() == pytest.approx([T / 3, T / 2], abs=1e-12)
