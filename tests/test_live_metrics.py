"""The live team metrics in the infos are right: checked at every step of episodes against an
independent computation from the episode's visit, belief and contact logs
(``tests/reference_metrics.py``), by hand on a line, and by hypothesis over maps, seeds, team
sizes, fidelity presets and robot failures; the batched and TorchRL envs' ``[B]`` metrics
against the same reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import patrol_env
from tests import reference_metrics as R
from tests.helpers import line_graph

IDLENESS_KEYS = (
    "avg_idleness",
    "avg_idleness_monitor",
    "worst_idleness",
    "pooled_idleness_mean",
    "pooled_idleness_std",
    "vertices_not_revisited",
    "n_intervals",
    "instant_idleness",
    "time_avg_idleness",
    "complete_cycles",
    "visits",
    "longest_gap",
)


def _close(got: float, want: float) -> bool:
    return math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9)


def drive(env, seed: int, steps: int | None = None):
    """A masked random episode; per step (the reset included): the time, a copy of robot_0's
    info, the belief snapshot and the log lengths (visits, exchanges, failure log)."""
    sim = env.unwrapped.sim
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rec = []

    def snap(infos):
        rec.append(
            (
                sim.now,
                dict(infos["robot_0"]),
                sim.beliefs.copy(),
                (len(sim.visit_log), len(sim.exchange_log), len(sim.failure_log)),
            )
        )

    snap(infos)
    while env.agents and (steps is None or len(rec) <= steps):
        acts = {}
        for a in env.agents:
            valid = np.flatnonzero(obs[a]["action_mask"])
            acts[a] = int(rng.choice(valid))
        obs, _, _, _, infos = env.step(acts)
        snap(infos)
    assert sim.visit_base == 0 and sim.exchange_base == 0  # complete logs
    return rec


def check_episode(env, rec, noiseless: bool) -> int:
    """Compare every recorded step's infos with the reference; returns the number of values
    compared.  The belief figures come from the belief snapshot; with a noiseless sensor the
    replayed beliefs must equal the snapshot, and give the consensus and detection figures."""
    sim = env.unwrapped.sim
    n, m = sim.n, env.unwrapped.n_vertices
    q = R.quorum(n, env.unwrapped.config.quorum_fraction)
    truth = np.isin(np.arange(m), list(sim.anomalies)).astype(int)
    visits, exchanges, flog = list(sim.visit_log), list(sim.exchange_log), list(sim.failure_log)
    replayed = (
        R.replay(visits, exchanges, flog, truth, n, m, q, [r[3] for r in rec])
        if noiseless
        else None
    )
    compared = 0
    for k, (t, info, beliefs, (nv, ne, nf)) in enumerate(rec):
        want = R.idleness(visits[:nv], m, t)
        want.update(R.beliefs_metrics(beliefs, truth, q))
        want.update(R.connectivity(exchanges[:ne], n))
        fails = [e for e in flog[:nf] if e[2] == "fail"]
        want["robot_failures"] = float(len(fails))
        want["robots_remaining"] = float(n - len(fails) + sum(e[2] == "recover" for e in flog[:nf]))
        want["anomaly_onsets"] = float(truth.sum())
        if replayed is not None:
            b, first = replayed[k]
            np.testing.assert_array_equal(b, beliefs, err_msg=f"replay at step {k}, t={t}")
            c = first["consensus_time"]
            want["consensus_time"] = R.UNDEFINED if c is None else c
            want["detected_by_reading"] = float(len(first["reading"]))
            want["detected_by_consensus"] = float(len(first["tp_consensus"]))
            want["false_alarms"] = 0.0
        assert info["time"] == t
        bad = {key: (info[key], w) for key, w in want.items() if not _close(info[key], w)}
        assert not bad, (k, t, bad)
        compared += len(want)
    return compared


# ---- by hand ---------------------------------------------------------------------------------

#: a line 0 - 1 - 2 of 10 m edges: a leg takes 12 s (speed 1, accel 0.5), a reversal pi s
LINE = dict(
    n_robots=1,
    start_vertices=(0,),
    anomalies=(2,),
    start_jitter=0.0,
    decision_delay=0.0,
    message_delay=0.0,
    interference_mode="none",
    duration=200.0,
)


def test_idleness_and_beliefs_by_hand_on_a_line():
    """Robot 0 goes 1, 2, 1, 0, 1: visits 1 at 12, 2 at 24, 1 at 36 + pi, 0 at 48 + pi,
    1 at 60 + 2 pi (reversals at 2 and at 0)."""
    pi = math.pi
    env = patrol_env.make(line_graph([10.0, 10.0]), **LINE)
    obs, infos = env.reset(seed=0)
    i0 = infos["robot_0"]
    assert (i0["avg_idleness"], i0["worst_idleness"], i0["consensus_time"]) == (-1.0, -1.0, -1.0)
    assert i0["vertices_not_revisited"] == 3 and i0["time_avg_idleness"] == 0.0
    got = []
    for goal in (1, 2, 1, 0, 1):
        obs, _, _, _, infos = env.step({"robot_0": goal})
        got.append(dict(infos["robot_0"]))
    t = [g["time"] for g in got]
    assert t == pytest.approx([12.0, 24.0, 36 + pi, 48 + pi, 60 + 2 * pi])
    # t = 12: v0 seen at 0, v1 first visited: no interval yet; mean idleness (12, 0, 12) / 3
    assert got[0]["avg_idleness"] == -1.0 and got[0]["n_intervals"] == 0
    assert got[0]["instant_idleness"] == pytest.approx(8.0)
    assert got[0]["time_avg_idleness"] == pytest.approx(3 * 72 / (3 * 12))
    assert got[0]["f_score"] == pytest.approx(4 / 4.5)  # tn = 2 (v0, v1), u = 1
    assert got[0]["system_error"] == pytest.approx(0.5 / 3)
    assert got[0]["detected_by_reading"] == 0 and got[0]["consensus_time"] == -1.0
    # t = 24: v2 (the anomaly) read: the robot (q = 1) holds the truth everywhere
    assert got[1]["avg_idleness"] == -1.0 and got[1]["vertices_not_revisited"] == 3
    assert got[1]["f_score"] == 1.0 and got[1]["consensus_time"] == 24.0
    assert got[1]["detected_by_reading"] == 1 and got[1]["detected_by_consensus"] == 1
    # t = 36 + pi: v1's first interval, 24 + pi
    assert got[2]["avg_idleness"] == pytest.approx(24 + pi)
    assert got[2]["worst_idleness"] == pytest.approx(24 + pi)
    assert got[2]["pooled_idleness_std"] == 0.0 and got[2]["vertices_not_revisited"] == 2
    assert got[2]["avg_idleness_monitor"] == pytest.approx((24 + pi) / 3)
    # t = 48 + pi: v0's interval 48 + pi
    assert got[3]["avg_idleness"] == pytest.approx(36 + pi)
    assert got[3]["worst_idleness"] == pytest.approx(48 + pi)
    assert got[3]["pooled_idleness_mean"] == pytest.approx(36 + pi)
    assert got[3]["pooled_idleness_std"] == pytest.approx(12.0)
    # t = 60 + 2 pi: v1's second interval, again 24 + pi: its mean stays, the pooled mean
    # is over the three intervals
    assert got[4]["avg_idleness"] == pytest.approx(36 + pi)
    assert got[4]["pooled_idleness_mean"] == pytest.approx((3 * pi + 96) / 3)
    assert got[4]["n_intervals"] == 3 and got[4]["vertices_not_revisited"] == 1
    # v2 open since 24 (36 + 2 pi) is shorter than v0's interval 48 + pi
    assert got[4]["longest_gap"] == pytest.approx(48 + pi)
    # time average over [0, 48 + pi] by hand: v0 (48+pi)^2/2, v1 12^2/2 + (24+pi)^2/2 +
    # 12^2/2, v2 24^2/2 + (24+pi)^2/2
    T = 48 + pi
    integral = T**2 / 2 + 72 + (24 + pi) ** 2 / 2 + 72 + 288 + (24 + pi) ** 2 / 2
    assert got[3]["time_avg_idleness"] == pytest.approx(integral / (3 * T))


def test_the_reference_agrees_with_the_hand_computation():
    """The reference computation on the same line episode (so that it is itself checked)."""
    env = patrol_env.make(line_graph([10.0, 10.0]), record_trajectories=True, **LINE)
    rec = drive(env, seed=0, steps=8)
    assert check_episode(env, rec, noiseless=True) > 0


def test_a_failed_robot_by_hand():
    """Two robots on the line, robot 1 fails at t = 3 on its way from 2 to 1: it never
    visits again; vertex 2 keeps its t = 0 visit, so it is never revisited while robot 0
    turns back at 1 (visits 1 at 12, 0 at 24 + pi)."""
    pi = math.pi
    opts = dict(LINE, n_robots=2, start_vertices=(0, 2), failures=[(3.0, 1)])
    env = patrol_env.make(line_graph([10.0, 10.0]), **opts)
    env.reset(seed=0)
    obs, _, terms, _, infos = env.step({"robot_0": 1, "robot_1": 1})
    while not terms["robot_1"]:
        obs, _, terms, _, infos = env.step({"robot_0": 1})
    obs, _, terms, _, infos = env.step({"robot_0": 0})
    assert infos["robot_0"]["time"] == pytest.approx(24 + pi)
    i0 = infos["robot_0"]
    assert (i0["robots_remaining"], i0["robot_failures"]) == (1.0, 1.0)
    assert i0["avg_idleness"] == pytest.approx(24 + pi)  # v0 only: 24 + pi
    assert i0["vertices_not_revisited"] == 2  # v1 (first visit at 12) and v2
    assert i0["longest_gap"] == pytest.approx(24 + pi)  # v2 open since 0, v0's interval
    assert infos["robot_1"] == i0 | {k: infos["robot_1"][k] for k in ("decision", "vertex", "goal")}


# ---- episodes against the reference ---------------------------------------------------------


@pytest.mark.parametrize(
    "map_name, opts",
    [
        ("office", dict(n_robots=4, noise=0.0, duration=900.0)),
        ("office", dict(n_robots=4, noise=0.0, duration=600.0, failures=[(60.0, 1), (200.0, 3)])),
        (
            "office",
            dict(
                n_robots=3,
                noise=0.0,
                duration=600.0,
                failures=[(50.0, 0)],
                failure_recovery_time=100.0,
            ),
        ),
        ("office", dict(n_robots=4, noise=0.2, duration=600.0, fidelity="ros")),
        ("office", dict(n_robots=3, noise=0.0, duration=600.0, exchange_loss=0.5)),
    ],
)
def test_every_step_against_the_reference(map_name, opts):
    env = patrol_env.make(map_name, record_trajectories=True, **opts)
    rec = drive(env, seed=3)
    assert len(rec) > 50
    noiseless = opts["noise"] == 0.0
    assert check_episode(env, rec, noiseless) > 1000
    last = rec[-1][1]
    assert last["n_intervals"] > 0  # the episode exercised them
    assert last["exchanges"] > 0 or "failures" in opts


@pytest.mark.slow
@settings(
    max_examples=16,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(
    map_name=st.sampled_from(["office", "grid", "cumberland"]),
    n=st.integers(1, 6),
    seed=st.integers(0, 2**16),
    fidelity=st.sampled_from(["graph", "ros", "ros_2014"]),
    noise=st.sampled_from([0.0, 0.0, 0.15]),
    fail=st.booleans(),
    visit_on_pass=st.booleans(),
)
def test_hypothesis_maps_seeds_and_failures(
    map_name, n, seed, fidelity, noise, fail, visit_on_pass
):
    opts = dict(
        n_robots=n,
        noise=noise,
        duration=400.0,
        fidelity=fidelity,
        visit_on_pass=visit_on_pass,
        record_trajectories=True,
    )
    if fail:
        opts.update(failure_rate=6.0)
    if fail == "recover":
        opts.update(failure_recovery_time=60.0)
    env = patrol_env.make(map_name, **opts)
    rec = drive(env, seed=seed)
    check_episode(env, rec, noiseless=noise == 0.0)


# ---- the batched and TorchRL envs' [B] metrics ------------------------------------------------


def _batch_reference(env, k_steps):
    """Reference values of one parallel env at the current moment (idleness, connectivity)."""
    sim = env.sim
    want = R.idleness(list(sim.visit_log), env.n_vertices, sim.now)
    want.update(R.connectivity(list(sim.exchange_log), sim.n))
    truth = np.isin(np.arange(env.n_vertices), list(sim.anomalies)).astype(int)
    want.update(R.beliefs_metrics(sim.beliefs, truth, R.quorum(sim.n)))
    return want


def test_batched_env_metrics_against_the_reference():
    benv = patrol_env.make_batch(
        "office",
        3,
        n_robots=4,
        noise=0.1,
        duration=300.0,
        record_trajectories=True,
        failures=[(40.0, 2)],
    )
    obs, info = benv.reset(seed=1)
    rng = np.random.default_rng(1)
    checked = 0
    for step in range(400):  # up to the first episode's end (autoreset would start anew)
        if step % 7 == 0 or step < 3:
            for k, env in enumerate(benv.envs):
                for key, w in _batch_reference(env, step).items():
                    assert _close(float(info[key][k]), w), (step, k, key, info[key][k], w)
                    checked += 1
        mask = obs["action_mask"]
        acts = np.array([[rng.choice(np.flatnonzero(r)) for r in row] for row in mask])
        obs, rew, term, trunc, info = benv.step(acts)
        if trunc.any():
            break
    assert checked > 500


@pytest.mark.slow
def test_torchrl_env_metrics_against_the_reference():
    pytest.importorskip("torchrl", reason="the TorchRL env needs the marl extra")
    from patrol_env.integrations.torchrl import PatrolTorchRLEnv

    metrics = ("avg_idleness", "worst_idleness", "time_avg_idleness", "f_score")
    env = PatrolTorchRLEnv(
        "office",
        num_envs=2,
        n_robots=3,
        noise=0.0,
        duration=200.0,
        record_trajectories=True,
        episode_metrics=metrics,
    )
    env.set_seed(0)
    td = env.reset()
    seen = 0
    for _ in range(500):
        td = env.rand_step(td)
        done = td["next", "done"][:, 0]
        for k in np.flatnonzero(done.numpy()):
            want = _batch_reference(env.batch.envs[k], None)
            for key in metrics:
                got = float(td["next", "episode", key][k, 0])
                assert math.isclose(got, want[key], rel_tol=1e-6, abs_tol=1e-5), (key, got)
            seen += 1
        td = env.step_mdp(td)
        if done.any():
            if seen >= 2:
                break
            td["_reset"] = done[:, None]
            td = env.reset(td)
    assert seen >= 2
