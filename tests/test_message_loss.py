"""Message and exchange loss (docs/model.md, "Message loss and radio models"; sim/channel.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import baselines
import patrol_env
from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.sim.channel import LossProcess
from patrol_env.sim.streams import EXCHANGES, MESSAGES

GE = (0.0, 1.0, 0.1, 0.2)  # good never loses, bad always: a draw's outcome is its state


def run(alg="CR", seed=3, **kw):
    opts = dict(n_robots=6, duration=900.0, noise=0.1)
    opts.update(kw)
    pol = baselines.make(alg)
    env = patrol_env.make("office", action_mode=pol.action_mode, **opts)
    s = patrol_env.rollout(env, pol, seed=seed)
    s.pop("wall_time")  # the one entry that is not simulated
    return env, pol, s


def child_streams(seed):
    """The two loss streams of an episode reset with ``seed``: the episode generator is PCG64
    over SeedSequence(seed); each loss stream is its child with a fixed spawn key
    (sim/streams.py: exchanges, messages)."""
    return [
        np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(key,))))
        for key in (EXCHANGES, MESSAGES)
    ]


# ---- configuration ------------------------------------------------------------------------


def test_defaults_are_off_and_draw_nothing():
    cfg = PatrolConfig()
    assert (cfg.message_loss, cfg.exchange_loss, cfg.comm_model) == (0.0, 0.0, "disc")
    assert (cfg.message_loss_model, cfg.exchange_loss_model) == ("bernoulli", "bernoulli")
    env, _, s = run("GBS", fidelity="ros")
    assert env.sim.channel.state.xchan is None and env.sim.channel.state.mchan is None
    assert s["messages_lost"] == 0 and s["exchanges_lost"] == 0


@pytest.mark.parametrize(
    "kw",
    [
        dict(message_loss=1.5),
        dict(exchange_loss=-0.1),
        dict(exchange_loss=float("nan")),
        dict(message_loss_model="burst"),
        dict(comm_model="logistic"),
        dict(comm_decay_length=0.0),
        dict(exchange_loss_model="gilbert_elliott"),  # no tuple
        dict(exchange_gilbert_elliott=GE),  # tuple without the model
        dict(exchange_loss_model="gilbert_elliott", exchange_gilbert_elliott=(0.0, 1.0, 0.1)),
        dict(exchange_loss_model="gilbert_elliott", exchange_gilbert_elliott=(0.0, 1.1, 0.1, 1)),
        dict(exchange_loss_model="gilbert_elliott", exchange_gilbert_elliott=(0.0, 1.0, 0.0, 1)),
        dict(exchange_loss=0.2, exchange_loss_model="gilbert_elliott", exchange_gilbert_elliott=GE),
        dict(fidelity="graph", message_loss=0.1),  # the exact global channel
    ],
)
def test_invalid_loss_options_are_refused(kw):
    with pytest.raises(ConfigError):
        PatrolConfig(**kw)


def test_global_channel_error_says_use_agent_loop():
    with pytest.raises(ConfigError, match="agent_loop"):
        PatrolConfig(fidelity="graph", message_loss=0.5)
    PatrolConfig(fidelity="graph", message_loss=0.5, message_channel="agent_loop")


def test_gilbert_elliott_config_round_trips_through_json():
    cfg = PatrolConfig(
        fidelity="ros",
        message_loss_model="gilbert_elliott",
        message_gilbert_elliott=[0.05, 0.9, 0.01, 0.1],
        comm_model="exponential",
        comm_decay_length=12.5,
    )
    assert cfg.message_gilbert_elliott == (0.05, 0.9, 0.01, 0.1)
    assert PatrolConfig.from_json(cfg.to_json()) == cfg


# ---- the loss processes, by hand ----------------------------------------------------------


def test_bernoulli_draws_one_uniform_per_transmission():
    p = LossProcess(np.random.default_rng(7), 0.3, None, None)
    got = [p.draw((0, 1), float(t), 0.0) for t in range(20)]
    u = np.random.default_rng(7).random(20)
    assert got == [bool(x < 0.7) for x in u]
    assert p.lost == sum(not g for g in got) and p.attempts == 20


def test_exponential_radio_multiplies_the_delivery_probability():
    d, length = 7.0, 10.0
    p = LossProcess(np.random.default_rng(1), 0.2, None, length)
    got = [p.draw((0, 1), 0.0, d) for _ in range(50)]
    q = 0.8 * math.exp(-0.7)
    assert got == [bool(x < q) for x in np.random.default_rng(1).random(50)]


def test_gilbert_elliott_by_hand():
    """a = 0.1/s, b = 0.2/s: pi_bad = 1/3; P(bad at t | s at t0) = 1/3 + (s - 1/3) e^{-0.3 dt}."""
    p = LossProcess(np.random.default_rng(5), 0.0, GE, None)
    times = [0.0, 1.0, 1.0, 4.0, 30.0, 31.0]
    got = [p.draw((2, 0), t, 0.0) for t in times]
    u = np.random.default_rng(5).random(2 * len(times))
    want, bad, t0 = [], None, None
    for k, t in enumerate(times):
        pb = 1 / 3 if bad is None else 1 / 3 + (float(bad) - 1 / 3) * math.exp(-0.3 * (t - t0))
        bad, t0 = bool(u[2 * k] < pb), t
        want.append(not bad)  # loss 0 in good, 1 in bad (u2 < 1 resp. u2 < 0)
    assert got == want
    assert p.state[(2, 0)][1] == 31.0
    # per link: another link starts from the stationary law, whatever link (2, 0) did
    q = LossProcess(np.random.default_rng(5), 0.0, GE, None)
    q.state[(0, 2)] = (1, 0.0)
    assert q.p_bad((2, 0), 10.0) == pytest.approx(1 / 3)
    assert q.p_bad((0, 2), 0.0) == 1.0
    with pytest.raises(ValueError, match="time order"):
        q.p_bad((0, 2), -1.0)


def test_gilbert_elliott_is_bursty():
    """Slow switching: consecutive draws 1 s apart mostly share the state, so the losses
    come in runs far longer than a Bernoulli loss of the same mean rate would give."""
    p = LossProcess(np.random.default_rng(0), 0.0, (0.0, 1.0, 0.01, 0.04), None)
    got = np.array([p.draw((0, 1), float(t), 0.0) for t in range(20000)])
    lost = ~got
    assert lost.mean() == pytest.approx(0.2, abs=0.05)  # pi_bad = 0.01 / 0.05
    p_stay = (lost[1:] & lost[:-1]).sum() / lost[:-1].sum()
    assert p_stay > 0.9  # P(lost | previous lost) = 1/5 + 4/5 e^{-0.05} ~ 0.96


# ---- belief exchanges ---------------------------------------------------------------------


def test_exchange_loss_one_fuses_nothing():
    """No noise, anomalies from t = 0: each robot's belief is exactly its own readings:
    +1 at a visited anomaly, -1 at another visited vertex, 1/2 (0) where it never went."""
    env, _, s = run("CR", noise=0.0, exchange_loss=1.0)
    sim = env.sim
    assert s["exchanges"] == 0 and s["exchanges_lost"] > 0
    assert (sim.W == 0).all() and sim.exchange_log == []
    code = np.where(sim.truth == 1, 1, -1)
    want = np.where(sim.visit_count_by > 0, code, 0)
    assert (sim.beliefs == want).all()
    # with the exchanges delivered the beliefs hold vertices the robot never read
    env0, _, s0 = run("CR", noise=0.0)
    assert s0["exchanges"] == s["exchanges_lost"]
    assert (env0.sim.beliefs != np.where(env0.sim.visit_count_by > 0, code, 0)).any()


@pytest.mark.parametrize("fidelity", ["graph", "fork"])
def test_lost_attempt_consumes_the_timeout(fidelity):
    """Every attempt is at the lossless run's exchange instant (beliefs do not move CR), so a
    pair in range tries again only ``comm_timeout`` after a lost attempt, never at once."""
    kw = dict(fidelity=fidelity, record_series=True)
    env0, _, _ = run("CR", **kw)
    env, _, s = run("CR", exchange_loss=1.0, **kw)
    log = env.sim.exchange_draws
    assert [(t, i, j) for t, (i, j), _, _ in log] == [
        (t, min(i, j), max(i, j)) for t, i, j in env0.sim.exchange_log
    ]
    assert not any(ok for *_, ok in log)
    if fidelity == "graph":  # one clock per pair
        last: dict = {}
        for t, link, *_ in log:
            if link in last:
                assert t - last[link] >= env.sim.cfg.comm.timeout - 1e-9
            last[link] = t


def test_exchange_gilbert_elliott_replays_from_its_own_stream():
    """The exchange draws of an episode are the Gilbert-Elliott process on the pairs, fed by
    the exchange child stream of the episode generator, at the lossless run's attempt times."""
    seed = 11
    env0, _, _ = run("CR", seed=seed, record_series=True)
    env, _, s = run(
        "CR",
        seed=seed,
        record_series=True,
        exchange_loss_model="gilbert_elliott",
        exchange_gilbert_elliott=(0.1, 0.9, 0.01, 0.02),
    )
    replay = LossProcess(child_streams(seed)[0], 0.0, (0.1, 0.9, 0.01, 0.02), None)
    got = [replay.draw((i, j), t, 0.0) for t, i, j in env0.sim.exchange_log]
    kept = [e for e, ok in zip(env0.sim.exchange_log, got, strict=True) if ok]
    assert env.sim.exchange_log == kept
    assert s["exchanges_lost"] == replay.lost > 0


def test_exponential_radio_on_exchanges_uses_the_distance_at_the_attempt():
    """Each attempt is delivered iff its uniform is below exp(-d / L), d the pair's distance
    at the attempt: at most comm_range, and exactly comm_range at a first contact."""
    env, _, s = run(
        "CR", seed=2, comm_model="exponential", comm_decay_length=3.0, record_series=True
    )
    sim = env.sim
    assert sim.channel.state.mchan is None  # graph: the global channel carries the messages exactly
    log = sim.exchange_draws
    u = child_streams(2)[0].random(len(log))
    assert [ok for *_, ok in log] == [bool(x < math.exp(-d / 3.0)) for x, (*_, d, _) in zip(u, log)]
    ds = np.array([d for _, _, d, _ in log])
    assert (ds <= sim.cfg.comm.range + 1e-6).all()
    assert np.isclose(ds, sim.cfg.comm.range).mean() > 0.5  # mostly first contacts
    assert 0 < s["exchanges_lost"] < len(log) and s["exchanges"] + s["exchanges_lost"] == len(log)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=st.floats(0.0, 1.0), seed=st.integers(0, 2**16), one_sided=st.booleans())
def test_exchange_loss_only_removes_exchanges(p, seed, one_sided):
    """delivered + lost = the lossless attempts, the delivered ones are a subset of them (in
    order), and nothing but the beliefs changes (CR's trajectory is the same)."""
    kw = dict(seed=seed, duration=400.0, record_series=True)
    if one_sided:
        kw.update(fidelity="fork")
    env0, _, s0 = run("CR", **kw)
    env, _, s = run("CR", exchange_loss=p, **kw)
    assert s["exchanges"] + s["exchanges_lost"] == s0["exchanges"]
    log0, log = env0.sim.exchange_log, env.sim.exchange_log
    it = iter(log0)
    assert all(e in it for e in log)  # a subsequence
    for key in ("avg_idleness", "decisions", "interference", "distance", "visits"):
        assert s[key] == s0[key]
    if p == 0.0:
        assert s == s0


# ---- coordination messages ----------------------------------------------------------------


def test_message_loss_off_under_agent_loop_is_identical():
    _, _, s0 = run("SEBS", fidelity="ros")
    env, _, s = run("SEBS", fidelity="ros", message_loss=0.0, exchange_loss=0.0)
    assert s == s0 and env.sim.channel.state.mchan is None


def test_message_draws_are_per_message_and_receiver():
    """Every message SEBS sends is drawn once per other robot: draws = 5 x log length."""
    env, pol, s = run("SEBS", fidelity="ros", message_loss=0.4)
    mb = pol.mailbox
    assert env.sim.message_draws == 5 * len(mb.log)
    assert s["messages_lost"] == mb.dropped
    assert 0.3 < mb.dropped / env.sim.message_draws < 0.5
    assert s["exchanges_lost"] == 0  # messages and exchanges are separate processes


def test_message_loss_is_deterministic_per_seed():
    a = run("GBS", seed=4, fidelity="ros", message_loss=0.3)[2]
    b = run("GBS", seed=4, fidelity="ros", message_loss=0.3)[2]
    c = run("GBS", seed=5, fidelity="ros", message_loss=0.3)[2]
    assert a == b
    assert a != c


def test_message_loss_changes_no_other_draw():
    """CR sends no messages: turning message loss on spawns a stream that is never drawn,
    so the episode (including the sensor's and the exchanges' draws) is unchanged."""
    s0 = run("CR", fidelity="ros", exchange_loss=0.3)[2]
    s = run("CR", fidelity="ros", exchange_loss=0.3, message_loss=0.7)[2]
    assert s == s0


def test_global_delivery_is_refused_under_message_loss():
    pol = baselines.make("GBS", delivery="global")
    env = patrol_env.make("office", n_robots=3, fidelity="ros", message_loss=0.2)
    with pytest.raises(ValueError, match="delivery='tables'"):
        patrol_env.rollout(env, pol, seed=0)


def test_view_delivered_checks_its_arguments():
    env = patrol_env.make("office", n_robots=3, fidelity="ros", message_loss=0.5)
    env.reset(seed=0)
    view = env.view
    assert view.message_loss_on
    with pytest.raises(ValueError):
        view.delivered(1, 1)
    with pytest.raises(ValueError):
        view.delivered(0, 3)
    u = child_streams(0)[1].random(3)
    assert [view.delivered(0, k) for k in (1, 2, 1)] == [bool(x < 0.5) for x in u]
    assert env.sim.message_draws == 3


def test_parallel_api_with_loss():
    from pettingzoo.test import parallel_api_test

    env = patrol_env.make(
        "office",
        n_robots=3,
        duration=300.0,
        fidelity="ros",
        exchange_loss=0.5,
        message_loss_model="gilbert_elliott",
        message_gilbert_elliott=(0.1, 0.8, 0.05, 0.1),
    )
    parallel_api_test(env, num_cycles=500)
    _, infos = env.reset(seed=1)
    assert infos["robot_0"]["exchanges_lost"] == 0.0
    assert infos["robot_0"]["messages_lost"] == 0.0
