"""The classic algorithms under coordination-message loss (docs/baselines.md, "Under message loss")."""

from __future__ import annotations

import numpy as np
import pytest

import baselines
import patrol_env
from baselines.bayesian import START_LAST_VISIT


def run(alg, seed=3, **kw):
    opts = dict(n_robots=6, duration=900.0, noise=0.1, fidelity="ros")
    opts.update(kw)
    pol = baselines.make(alg)
    env = patrol_env.make("office", action_mode=pol.action_mode, **opts)
    s = patrol_env.rollout(env, pol, seed=seed)
    s.pop("wall_time")
    return env, pol, s


@pytest.mark.parametrize("alg", ["RAND", "CR", "HCR", "HPCC", "CGG"])
def test_algorithms_without_messages_are_unaffected(alg):
    """They send no coordination messages (own visits, a fixed route): nothing to lose."""
    _, _, s0 = run(alg)
    env, _, s = run(alg, message_loss=0.9)
    assert s == s0 and env.sim.message_draws == 0


@pytest.mark.parametrize("alg", ["GBS", "SEBS", "CBLS"])
def test_bayesian_tables_hold_only_own_visits_when_every_message_is_lost(alg):
    """message_loss = 1: each robot's last_visit table is its own visits (the start vertex
    at 0.1 until revisited), no intention is ever known, nothing is applied."""
    env, pol, s = run(alg, message_loss=1.0)
    sim = env.sim
    mb = pol.mailbox
    assert mb.applied == 0 and mb.lost == 0 and mb.dropped == 5 * len(mb.log) > 0
    assert s["messages_lost"] == mb.dropped
    own = sim.last_visit_by
    for k in range(sim.n):
        want = own[k].copy()
        sv = sim.start_vertices[k]
        if want[sv] == 0.0:
            want[sv] = START_LAST_VISIT
        assert np.array_equal(pol.last_seen[k], want)
        others = [j for j in range(sim.n) if j != k]
        assert (pol.tab_intention[k, others] == -1).all()
    # with the messages delivered the tables hold the others' visits
    env0, pol0, _ = run(alg)
    assert any((pol0.last_seen[k] > env0.sim.last_visit_by[k] + 1.0).any() for k in range(6))


def test_gbs_sees_staler_idleness_under_partial_loss():
    """Half the messages lost: the tables lag the true last visits by more on average."""

    def lag(loss):
        env, pol, _ = run("GBS", message_loss=loss)
        return float((env.sim.last_visit - pol.last_seen).mean())

    assert lag(0.5) > lag(0.0)


def test_dtag_tables_age_without_the_others_when_every_message_is_lost():
    """message_loss = 1: no TABLE arrives, so no conflict re-plans, and a vertex the robot never
    stood at keeps the initial idleness plus the elapsed time."""
    env, pol, s = run("DTAG", message_loss=1.0)
    assert pol.redecisions == 0 and pol.retargets == 0
    assert s["messages_lost"] > 0
    sim = env.sim
    for k in range(sim.n):
        tab = pol.tables[k]
        never = sim.visit_count_by[k] == 0
        want = pol.initial_idleness + pol.growth_rate * tab.stamp
        assert np.allclose(tab.g[never], want, rtol=0, atol=1e-6)
    env0, pol0, _ = run("DTAG")
    assert pol0.redecisions > 0


def test_dtap_auctions_time_out_alone_when_every_message_is_lost():
    """message_loss = 1: no REQUEST arrives, so nobody bids; each round still ends after its
    wait (the reference's timed ``wait()``) and the auctioneer wins with its own forced bid:
    every record is the robot's own or empty."""
    env, pol, s = run("DTAP", message_loss=1.0)
    assert pol.messages["bid"] == 0 and pol.messages["request"] > 0
    for k in range(env.sim.n):
        assert set(pol.owner[k]) <= {k, -1}
    assert s["messages_lost"] == env.sim.message_draws > 0
    _, pol0, _ = run("DTAP")
    assert pol0.messages["bid"] > 0
    assert any(set(pol0.owner[k]) - {k, -1} for k in range(6))


@pytest.mark.parametrize("alg", ["GBS", "DTAG", "DTAP"])
def test_partial_loss_is_deterministic_and_counted(alg):
    a = run(alg, seed=2, message_loss=0.3)[2]
    b = run(alg, seed=2, message_loss=0.3)[2]
    assert a == b and 0 < a["messages_lost"]


@pytest.mark.parametrize("alg", ["GBS", "DTAG", "DTAP"])
def test_gilbert_elliott_messages_are_drawn_per_directed_link_in_time_order(alg):
    """Every message is drawn once per (sender, receiver), each link's draws in time order
    (the exact chain needs it), and the bursts show: a loss is followed by another loss on
    the same link more often than the mean loss rate."""
    env, _, s = run(
        alg,
        record_series=True,
        message_loss_model="gilbert_elliott",
        message_gilbert_elliott=(0.0, 1.0, 0.01, 0.02),
    )
    log = env.sim.message_draws_log
    assert len(log) == env.sim.message_draws and s["messages_lost"] == sum(not ok for *_, ok in log)
    by_link: dict = {}
    for t, (a, b), _, ok in log:
        assert a != b
        by_link.setdefault((a, b), []).append((t, ok))
    assert len(by_link) == 30  # 6 robots: every directed pair
    after_loss = []
    for draws in by_link.values():
        ts = [t for t, _ in draws]
        assert ts == sorted(ts)
        after_loss += [not ok2 for (_, ok1), (_, ok2) in zip(draws, draws[1:]) if not ok1]
    rate = s["messages_lost"] / len(log)
    assert 0.1 < rate < 0.6  # stationary 1/3
    assert np.mean(after_loss) > rate + 0.2
