"""The honest observation (``obs_knowledge="channels"``; docs/env.md, "The honest
observation"): each robot's team knowledge (patrol_env/sim/knowledge.py) rebuilt by hand from
the simulator's message log, its invariants, and the observation built from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import patrol_env
from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.policies import resolve_policy
from tests.helpers import run_rand


def _lossy(**extra):
    opts = dict(
        n_robots=4,
        duration=300.0,
        message_channel="agent_loop",
        message_loss=0.4,
        obs_knowledge="channels",
        record_series=True,
    )
    return {**opts, **extra}


def _alive_at(failure_log, n: int, t: float) -> list[bool]:
    alive = [True] * n
    for tf, r, what in failure_log:
        if tf <= t:
            alive[r] = what != "fail"
    return alive


def _rebuild(sim, updates: list[float], now: float):
    """Every robot's (last visit, goal) tables at ``now``, by hand from the logs (the visit
    log, the announced decisions, the knowledge's loss draws), and the per-receiver records
    ``(t, sender, receiver, kind, vertex, delivered)``.  A message registered at t is drawn at
    the first update at or after t, for every other robot alive then, in id order; a
    delivered one arrives ``message_delay`` later and counts once it has arrived.  A visit at t
    is registered before the step's observation at t (it is drawn at that update), a decision
    at t in the step after it (drawn at the next update)."""
    kn = sim.knowledge
    n, m = sim.n, sim.m
    delay = sim.cfg.comm.message_delay
    draws = list(kn.loss.log) if kn.loss is not None else None
    last = np.zeros((n, m))
    goal = np.tile(np.array(sim.start_vertices), (n, 1))
    msgs = [(t, 0, r, v) for t, r, v in sim.visit_log if t > 0.0]
    msgs += [(t, 1, r, g) for t, r, g in kn.intent_log]
    msgs.sort(key=lambda e: (e[0], e[1]))
    k = 0
    records = []
    for t, kind, r, x in msgs:
        # a visit at t is registered before the observation at t, a decision after it
        j = next(j for j, u in enumerate(updates) if u >= t) + kind
        if j >= len(updates):
            break
        drawn_at = updates[j]
        if drawn_at > now:
            break
        if kind == 0:
            last[r, x] = max(last[r, x], t)
        else:
            goal[r, r] = x
        alive = _alive_at(sim.failure_log, n, drawn_at)
        for q in range(n):
            if q == r or not alive[q]:
                continue
            ok = True
            if draws is not None:
                dt, link, _, ok = draws[k]
                k += 1
                assert (dt, link) == (t, (r, q))
            records.append((t, r, q, kind, x, ok))
    for t, r, q, kind, x, ok in records:  # in send order, which is arrival order
        if ok and t + delay <= now:
            if kind == 0:
                last[q, x] = max(last[q, x], t)
            else:
                goal[q, r] = x
    return last, goal, records


def test_knowledge_rebuilds_by_hand_with_loss_delay_and_a_failure():
    """Under 40 % message loss, the 0.2 s delay and robot 1 failing at 60 s, every robot's
    tables at every step equal the hand rebuild from the message log; a lost visit message
    leaves its receiver behind the team at that vertex; the failed robot stays at its last
    goal heard in the others' tables (silence: no flag) for the rest of the episode."""
    env = patrol_env.make("office", **_lossy(failures=((60.0, 1),)))
    sim = env.unwrapped.sim
    snaps = []

    def on_step(obs) -> None:
        sim.knowledge.update()
        kn = sim.knowledge
        snaps.append((sim.now, kn.last_visit.copy(), kn.goal.copy(), kn.intention_counts()))

    run_rand(env, 3, on_step)
    updates = [s[0] for s in snaps]
    kn = sim.knowledge
    assert kn.loss is not None and 0 < kn.loss.lost < kn.loss.attempts
    for now, last, goal, _ in snaps:
        want_last, want_goal, _ = _rebuild(sim, updates, now)
        np.testing.assert_array_equal(last, want_last)
        np.testing.assert_array_equal(goal, want_goal)
    _, _, records = _rebuild(sim, updates, sim.now)
    # a lost visit message: its receiver, at the next step after it would have arrived, does
    # not know that visit (it knows an older one of that vertex) while the team does
    missed = 0
    for t, _, q, kind, v, ok in records:
        if kind == 0 and not ok:
            after = next((s for s in snaps if s[0] >= t + 0.2), None)
            if after is not None and after[1][q, v] < t:
                missed += 1
    assert missed > 0
    t_fail = 60.0
    assert (t_fail, 1, "fail") in [(t, r, w) for t, r, w in sim.failure_log]
    assert all(t <= t_fail for t, r, _ in kn.intent_log if r == 1)  # silent after failing
    late = [s for s in snaps if s[0] > t_fail + 0.2]
    assert len(late) > 5
    frozen = late[0][2][:, 1]
    for _, _, goal, counts in late:
        np.testing.assert_array_equal(goal[:, 1], frozen)
        for q in (0, 2, 3):  # still counted at its last goal heard
            assert counts[q, goal[q, 1]] >= 1.0


def test_a_recovered_robot_is_heard_again_and_hears_again():
    """Robot 1 fails at 40 s and comes back 60 s later: the tables still equal the hand
    rebuild (no message taken in while failed), and after its recovery its new goals reach
    the others and the others' visits reach it."""
    env = patrol_env.make(
        "office", **_lossy(failures=((40.0, 1),), failure_recovery_time=60.0, duration=400.0)
    )
    sim = env.unwrapped.sim
    snaps = []

    def on_step(obs) -> None:
        sim.knowledge.update()
        snaps.append((sim.now, sim.knowledge.last_visit.copy(), sim.knowledge.goal.copy()))

    run_rand(env, 2, on_step)
    assert [w for _, r, w in sim.failure_log if r == 1][:2] == ["fail", "recover"]
    updates = [s[0] for s in snaps]
    for now, last, goal in snaps:
        want_last, want_goal, _ = _rebuild(sim, updates, now)
        np.testing.assert_array_equal(last, want_last)
        np.testing.assert_array_equal(goal, want_goal)
    during = [s for s in snaps if 40.0 < s[0] < 100.0]
    after = [s for s in snaps if s[0] > 150.0]
    assert during and after
    assert any(t > 100.0 for t, r, _ in sim.knowledge.intent_log if r == 1)  # it decides again
    # while failed its row took in nothing; after recovery it learns of others' visits again
    assert (during[-1][1][1] == during[0][1][1]).all()
    others_after = [t for t, r, _ in sim.visit_log if r != 1 and t > 100.0]
    assert others_after and after[-1][1][1].max() > 100.0


_LOSS_MODELS = {
    "none": dict(message_loss=0.0),
    "bernoulli": dict(message_loss=0.3),
    "heavy": dict(message_loss=0.9),
    "gilbert_elliott": dict(
        message_loss=0.0,
        message_loss_model="gilbert_elliott",
        message_gilbert_elliott=(0.05, 0.9, 0.05, 0.2),
    ),
    "exponential_radio": dict(message_loss=0.0, comm_model="exponential", comm_decay_length=20.0),
}


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10**6),
    loss=st.sampled_from(sorted(_LOSS_MODELS)),
    delay=st.sampled_from([0.0, 0.2, 3.0]),
    comm_range=st.sampled_from([2.0, 5.0, 50.0]),
    fail=st.booleans(),
)
def test_honest_idleness_is_never_below_the_team_idleness(seed, loss, delay, comm_range, fail):
    """Whatever the loss model, delay, range and failures: every robot knows no visit the
    team has not made (honest idleness >= team idleness per vertex), knows its own visits
    exactly, and sees only robots within comm_range."""
    opts = {**_lossy(duration=120.0, record_series=False), **_LOSS_MODELS[loss]}
    env = patrol_env.make(
        "office",
        **{
            **opts,
            "message_delay": delay,
            "comm_range": comm_range,
            "failures": ((30.0, 2),) if fail else (),
        },
    )
    sim = env.unwrapped.sim

    def on_step(obs) -> None:
        kn = sim.knowledge
        kn.update()
        team = np.asarray(sim.last_visit)
        assert (kn.last_visit <= team[None, :]).all()
        for i in range(sim.n):
            own = np.asarray(sim.last_visit_by[i])
            assert (kn.last_visit[i] >= own).all()
            near, _ = kn.sight()
            for j in range(sim.n):
                if near[i, j]:
                    (xi, yi), (xj, yj) = sim.position(i), sim.position(j)
                    assert np.hypot(xi - xj, yi - yj) <= comm_range + 1e-9

    run_rand(env, seed, on_step)


def _oracle_counts(sim) -> tuple[np.ndarray, np.ndarray]:
    """Per robot (n, m): the other robots' goals and the other robots standing, team-wide."""
    n, m, now = sim.n, sim.m, sim.now
    goals = np.zeros((n, m))
    present = np.zeros((n, m))
    for i in range(n):
        for j in range(n):
            if j != i:
                goals[i, sim.goal[j]] += 1
                if not (sim.depart[j] <= now < sim.arrival[j]):
                    present[i, sim.vertex[j]] += 1
    return goals, present


@pytest.mark.parametrize("channel", ["global", "agent_loop"])
def test_honest_knowledge_is_the_team_state_without_delay_loss_range_or_failures(channel):
    """With no delay, no loss, a range that covers the map and no failures, each robot's
    tables are the simulator's: the honest observation is then the oracle one."""
    env = patrol_env.make(
        "office",
        n_robots=4,
        duration=300.0,
        message_channel=channel,
        message_delay=0.0,
        comm_range=1000.0,
        obs_knowledge="channels",
    )
    sim = env.unwrapped.sim
    checked = []

    def on_step(obs) -> None:
        kn = sim.knowledge
        kn.update()
        goals, present = _oracle_counts(sim)
        np.testing.assert_array_equal(kn.last_visit, np.tile(sim.last_visit, (sim.n, 1)))
        np.testing.assert_array_equal(kn.goal, np.tile(sim.goal, (sim.n, 1)))
        np.testing.assert_array_equal(kn.intention_counts(), goals)
        np.testing.assert_array_equal(kn.presence_counts(), present)
        checked.append(sim.now)

    run_rand(env, 5, on_step)
    assert len(checked) > 20


def test_the_message_delay_is_the_arrival_time():
    """Under "agent_loop" a visit reaches the others message_delay after it; under "global"
    (the exact broadcast) at once, whatever message_delay says."""
    for channel, lag in (("agent_loop", 0.2), ("global", 0.0)):
        env = patrol_env.make(
            "office", n_robots=3, duration=200.0, message_channel=channel, obs_knowledge="channels"
        )
        sim = env.unwrapped.sim
        seen = []

        def on_step(obs, sim=sim, seen=seen) -> None:
            sim.knowledge.update()
            seen.append((sim.now, sim.knowledge.last_visit.copy()))

        run_rand(env, 2, on_step)
        assert sim.knowledge.delay == lag
        own = {
            (r, v): [t for t, r2, v2 in sim.visit_log if (r2, v2) == (r, v)]
            for r in range(3)
            for v in range(sim.m)
        }
        early = 0
        for t, r, v in sim.visit_log:
            for now, last in seen:
                if now < t or t == 0.0:  # the start vertices are known at reset
                    continue
                for q in range(3):
                    if q == r:
                        continue
                    if now >= t + lag:
                        assert last[q, v] >= t
                    elif not any(t <= u <= now for u in own[q, v]):
                        assert last[q, v] < t  # on its way: not known yet
                        early += 1
        assert (early > 0) == (lag > 0)


def test_config_refuses_the_honest_mode_with_team_wide_columns():
    with pytest.raises(ConfigError, match="obs_visit_stats"):
        PatrolConfig(obs_mode="graph", obs_visit_stats=True, obs_knowledge="channels")
    with pytest.raises(ConfigError, match="obs_knowledge"):
        PatrolConfig(obs_knowledge="honest")


# ---- the observation built from the knowledge ----------------------------------------------
def _hand_counts(goal_row: np.ndarray, i: int, m: int) -> np.ndarray:
    """Robot i's intention counts from its goal table row: every other robot's goal heard."""
    out = np.zeros(m)
    for j, g in enumerate(goal_row):
        if j != i:
            out[g] += 1.0
    return out


def _hand_present(sim, i: int) -> np.ndarray:
    """The other robots robot i sees (within comm_range now) standing at each vertex."""
    out = np.zeros(sim.m)
    xi, yi = sim.position(i)
    for j in range(sim.n):
        xj, yj = sim.position(j)
        if j == i or np.hypot(xi - xj, yi - yj) > sim.cfg.comm.range:
            continue
        if sim.alive[j]:
            standing = not (sim.depart[j] <= sim.now < sim.arrival[j])
        else:
            standing = sim.rest[j] is None
        if standing:
            out[sim.vertex[j]] += 1.0
    return out


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_observation_rebuilt_by_hand_from_the_message_log(obs_mode):
    """Robot i's honest observation, at every step, from the hand rebuild of its tables (loss,
    delay, robot 1 failing at 60 s): idleness from its last-visit table, intentions from the
    goals it heard (the failed robot still counted), robots present from sight only; its own
    vertex, goal and beliefs as in the oracle observation."""
    env = patrol_env.make("office", **_lossy(obs_mode=obs_mode, failures=((60.0, 1),)))
    u = env.unwrapped
    sim, m, scale = u.sim, u.n_vertices, u.config.idleness_scale
    seen = []
    run_rand(
        env, 4, lambda obs: seen.append((sim.now, obs, [_hand_present(sim, i) for i in range(4)]))
    )
    updates = [s[0] for s in seen]
    counted_failed = 0
    for now, obs, present in seen:
        last, goal, _ = _rebuild(sim, updates, now)
        for i in range(4):
            o = obs[f"robot_{i}"]["observation"]
            idle = (now - last[i]) / scale
            intents = _hand_counts(goal[i], i, m)
            if obs_mode == "flat":
                np.testing.assert_allclose(o[2 * m : 3 * m], idle, rtol=1e-6, atol=1e-5)
                np.testing.assert_array_equal(o[4 * m : 5 * m], intents)
            else:
                nodes = o["nodes"]
                np.testing.assert_allclose(nodes[:m, 0], idle, rtol=1e-6, atol=1e-5)
                np.testing.assert_array_equal(nodes[:m, 2], present[i])
                np.testing.assert_array_equal(nodes[:m, 3], intents)
            if now > 61.0 and i != 1:
                counted_failed += 1
    assert counted_failed > 10


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_honest_observation_is_the_oracle_one_without_delay_loss_range_or_failures(obs_mode):
    """Two envs, one per observation, stepped alike: identical observations and states when
    messages arrive at once, never lost, and every robot sees every other."""
    opts = dict(n_robots=4, duration=200.0, obs_mode=obs_mode, comm_range=1000.0)
    oracle = patrol_env.make("office", **opts)
    honest = patrol_env.make("office", obs_knowledge="channels", **opts)
    pol_a, pol_b = resolve_policy("RAND"), resolve_policy("RAND")
    (oa, ia), (ob, ib) = oracle.reset(seed=2), honest.reset(seed=2)
    pol_a.reset(oracle, seed=2)
    pol_b.reset(honest, seed=2)
    steps = 0
    while oracle.agents:
        for a in oracle.possible_agents:
            x, y = oa[a]["observation"], ob[a]["observation"]
            if obs_mode == "graph":
                for key in x:
                    np.testing.assert_array_equal(x[key], y[key], err_msg=key)
            else:
                np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(oracle.state(), honest.state())
        oa, _, _, _, ia = oracle.step(pol_a.act(oa, ia))
        ob, _, _, _, ib = honest.step(pol_b.act(ob, ib))
        steps += 1
    assert steps > 20 and not honest.agents


def test_state_is_the_full_state_under_the_honest_observation():
    """state() (the centralised critic's input) does not change with the observation, under
    loss and a failure too."""
    opts = _lossy(failures=((60.0, 1),))
    a = patrol_env.make("office", **{**opts, "obs_knowledge": "team"})
    b = patrol_env.make("office", **opts)
    states_a, states_b = [], []
    run_rand(a, 1, lambda obs: states_a.append(a.state()))
    run_rand(b, 1, lambda obs: states_b.append(b.state()))
    assert len(states_a) == len(states_b) > 20
    for x, y in zip(states_a, states_b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_pettingzoo_api_under_the_honest_observation(obs_mode):
    from pettingzoo.test import parallel_api_test

    env = patrol_env.make("office", **_lossy(obs_mode=obs_mode, duration=200.0))
    parallel_api_test(env, num_cycles=200)


@pytest.mark.slow
@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_batched_env_reads_the_same_honest_observation(obs_mode):
    """The batched env's rows equal the parallel env's under the honest observation, with
    loss, delay and failures (observations, masks, state, metrics, across an autoreset)."""
    from tests.test_batch import _same_trajectories

    _same_trajectories(
        dict(
            n_robots=3,
            duration=120.0,
            fidelity="ros",
            obs_mode=obs_mode,
            obs_knowledge="channels",
            message_loss=0.3,
            failures=[(10.0, 1)],
        ),
        faults=True,
    )


# ---- the learning libraries' envs see it too -------------------------------------------------
def _check_flat_row(sim, i: int, row, checks: list) -> None:
    """Robot i's flat row is its honest one: idleness and intentions from its own tables."""
    kn, m = sim.knowledge, sim.m
    kn.update()
    row = np.asarray(row, dtype=np.float64)
    scale = PatrolConfig().idleness_scale  # the wrapped envs keep the default
    np.testing.assert_allclose(
        row[2 * m : 3 * m], (sim.now - kn.last_visit[i]) / scale, rtol=1e-6, atol=1e-5
    )
    np.testing.assert_array_equal(row[4 * m : 5 * m], kn.intention_counts()[i])
    checks.append(bool((kn.last_visit[i] < np.asarray(sim.last_visit)).any()))


_WRAPPED = _lossy(duration=200.0, failures=((40.0, 1),), record_series=False)


def test_rllib_env_observes_the_honest_observation():
    pytest.importorskip("ray.rllib")
    from patrol_env.integrations.rllib import PatrolRLlibEnv

    env = PatrolRLlibEnv({"map": "office", **_WRAPPED})
    sim = env.env.sim
    assert env.env.config.obs_knowledge == "channels"
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    checks: list[bool] = []
    while True:
        acts = {}
        for a, o in obs.items():
            i = int(a.split("_")[1])
            _check_flat_row(sim, i, o["observations"], checks)
            acts[a] = int(rng.choice(np.flatnonzero(o["action_mask"])))
        obs, _, _, truncs, _ = env.step(acts)
        if truncs["__all__"]:
            break
    assert len(checks) > 20 and any(checks)  # rows behind the team: the honest tables


def test_agilerl_env_observes_the_honest_observation():
    env = patrol_env.make("office", api="agilerl", **_WRAPPED)
    sim = env.unwrapped.sim
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=1)
    checks: list[bool] = []
    while env.agents:
        acts = {}
        for a in env.agents:
            i = int(a.split("_")[1])
            _check_flat_row(sim, i, obs[a], checks)
            acts[a] = int(rng.choice(np.flatnonzero(infos[a]["action_mask"])))
        obs, _, _, _, infos = env.step(acts)
    assert len(checks) > 20 and any(checks)


@pytest.mark.slow
def test_torchrl_env_observes_the_honest_observation():
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import step_mdp

    from patrol_env.integrations.torchrl import PatrolTorchRLEnv

    env = PatrolTorchRLEnv("office", num_envs=2, **_WRAPPED)
    env.set_seed(3)
    td = env.reset()
    checks: list[bool] = []
    for _ in range(30):
        rows = td["robot", "observation"].numpy()
        for k in range(2):
            sim = env.batch._slots[k].sim
            for i in range(sim.n):
                _check_flat_row(sim, i, rows[k, i], checks)
        td = step_mdp(env.rand_step(td))
    assert any(checks)


# ---- the default wherever learned and scripted policies are compared ------------------------
def test_training_and_evaluation_clis_default_to_the_honest_observation():
    from agents.cli import evaluate_overrides, train_config
    from agents.evaluate import evaluation_config
    from agents.mappo import config_from_args, parser
    from patrol_env.cli import build_parser
    from patrol_env.cliargs import ArgumentError

    p = build_parser()
    assert train_config(p.parse_args(["train", "--out", "x"])).env_options["obs_knowledge"] == (
        "channels"
    )
    team = p.parse_args(["train", "--out", "x", "--obs-knowledge", "team"])
    assert train_config(team).env_options["obs_knowledge"] == "team"
    via_set = p.parse_args(["train", "--out", "x", "--set", "obs_knowledge=team"])
    assert train_config(via_set).env_options["obs_knowledge"] == "team"
    both = p.parse_args(
        ["train", "--out", "x", "--obs-knowledge", "team", "--set", "obs_knowledge=team"]
    )
    with pytest.raises(ArgumentError, match="given twice"):
        train_config(both)
    assert config_from_args(parser().parse_args([])).env_options["obs_knowledge"] == "channels"
    # evaluation: honest unless asked, or unless the model reads the visit statistics
    models = str(Path(__file__).resolve().parents[1] / "examples" / "models") + "/"
    ev = p.parse_args(["evaluate", models + "graph_ros"])
    setup = evaluation_config(models + "graph_ros", None, **evaluate_overrides(ev))
    assert setup.config.obs_knowledge == "channels"
    assert setup.sources["obs_knowledge"] == "default"
    ev = p.parse_args(["evaluate", models + "graph_ros", "--obs-knowledge", "team"])
    setup = evaluation_config(models + "graph_ros", None, **evaluate_overrides(ev))
    assert (setup.config.obs_knowledge, setup.sources["obs_knowledge"]) == ("team", "command line")
    vs = evaluation_config(models + "graph_cumberland_vs", None)
    assert vs.config.obs_knowledge == "team" and "visit statistics" in vs.sources["obs_knowledge"]


@pytest.mark.parametrize("alg", ["SEBS", "CBLS"])
def test_the_honest_observation_changes_no_scripted_episode(alg):
    """Its draws come from a stream of its own: a classic that sends messages on a lossy
    channel runs the same episode whichever observation the env builds (every step's
    observations read, so that the honest one draws)."""
    import baselines

    opts = dict(n_robots=4, duration=300.0, fidelity="ros", message_loss=0.4, record_series=True)
    out = []
    for mode in ("team", "channels"):
        env = patrol_env.make("office", obs_knowledge=mode, **opts)
        policy = baselines.make(alg)
        obs, infos = env.reset(seed=5)
        policy.reset(env, seed=5)
        while env.agents:
            for o in obs.values():
                o["observation"]
            obs, _, _, _, infos = env.step(policy.act(obs, infos))
        out.append((env.unwrapped.summary(), list(env.unwrapped.sim.visit_log)))
    assert out[0][1] == out[1][1]
    assert out[0][0]["time_avg_idleness"] == out[1][0]["time_avg_idleness"]
    sim = env.unwrapped.sim
    assert sim.messages_lost > 0 and sim.knowledge.loss.attempts > 0  # both channels drew
