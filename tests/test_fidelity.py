"""Known answers of the fidelity mechanisms (docs/model.md, Fidelity), computed by hand on a straight line.

Every leg is rest to rest at v = 1 m/s, a = 0.5 m/s^2: a leg of L >= 2 m takes L + 2 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils import seeding

import baselines
import patrol_env
from patrol_env.sim.core import SimError
from patrol_env.sim.motion import speed_at, turn_time
from tests.helpers import line_graph, random_walk, run


def arrivals(env) -> list[float]:
    return [t for t, _, _ in env.unwrapped.view.visit_log if t > 0]


def one_robot(lengths=(10.0,), **kw):
    opts = dict(n_robots=1, start_vertices=(0,), interference_mode="none", start_jitter=0.0)
    opts.update(kw)
    return patrol_env.make(line_graph(list(lengths)), **opts)


def test_start_jitter_is_drawn_from_the_episode_generator():
    """Robot i's first departure waits U(0, start_jitter)_i: the episode generator's first
    draws (no other draw precedes them here); later legs do not wait."""
    for seed in (0, 1, 7):
        env = one_robot(start_jitter=1.0, n_robots=2, start_vertices=(0, 1), duration=30.0)
        run(env, {"robot_0": [1, 0, 1], "robot_1": [0, 1, 0]}, seed=seed)
        rng, _ = seeding.np_random(seed)
        jit = rng.uniform(0.0, 1.0, 2)
        log = [(t, r) for t, r, _ in env.unwrapped.view.visit_log if t > 0]
        first = {r: t for t, r in reversed(log)}
        assert first[0] == pytest.approx(jit[0] + 12.0, abs=1e-9)
        assert first[1] == pytest.approx(jit[1] + 12.0, abs=1e-9)
        second = [t for t, r in log if r == 0][1]
        assert second == pytest.approx(jit[0] + 24.0 + math.pi, abs=1e-9)  # turn of pi at 1 rad/s
    env = one_robot()
    run(env, {"robot_0": [1]})
    assert arrivals(env) == pytest.approx([12.0])


def test_message_delay_per_message_sent():
    """Three messages declared with robot 0's decision delay its departure by 3 x 0.2 s; a
    plain decision_delay adds on top; a robot that is not deciding cannot send."""
    env = one_robot(decision_delay=0.5)

    def send(e):
        if e.unwrapped.view.deciding:
            e.unwrapped.view.send(0, 3)

    run(env, {"robot_0": [1, 0]}, before_step=send)
    a = arrivals(env)
    assert a[0] == pytest.approx(0.6 + 0.5 + 12.0)
    assert a[1] == pytest.approx(a[0] + math.pi + 0.6 + 0.5 + 12.0)
    assert env.unwrapped.summary()["messages"] == 6
    env.reset(seed=0)
    env.unwrapped.sim.decide(0, 1)
    with pytest.raises(SimError, match="not deciding"):
        env.unwrapped.view.send(0)


def test_message_counts_per_algorithm():
    """GBS, SEBS, CBLS and DTAG send one message with each goal; DTAP declares its own count
    per decision through the view (TABLE and REQUESTs, tests/test_auction.py); the others and
    the belief-aware policies (own information only) send none."""
    counts = {a: baselines.policy_class(a).messages_per_decision for a in baselines.registered()}
    assert counts == {
        "RAND": 0,
        "CR": 0,
        "HCR": 0,
        "HPCC": 0,
        "CGG": 0,
        "GBS": 1,
        "SEBS": 1,
        "CBLS": 1,
        "DTAG": 1,
        "DTAP": 0,
        **{a: 0 for a in baselines.PERCEPTIVE},
    }


def test_message_delay_in_a_cr_and_gbs_run():
    """On one 10 m edge a robot just shuttles: CR arrives at 12.0, GBS 0.2 s later."""
    for alg, first in (("CR", 12.0), ("GBS", 12.2)):
        env = one_robot(duration=13.0)
        patrol_env.rollout(env, baselines.make(alg), seed=0)
        assert arrivals(env) == pytest.approx([first])


def test_turn_with_angular_acceleration():
    """A reversal (pi) at w = 1 rad/s, alpha = 0.75 rad/s^2: pi/1 + 1/0.75 (trapezoid); at
    w = 2, alpha = 1 the turn is a triangle: 2 sqrt(pi)."""
    assert turn_time(math.pi, 1.0, 0.75) == pytest.approx(math.pi + 4.0 / 3.0)
    assert turn_time(math.pi, 2.0, 1.0) == pytest.approx(2.0 * math.sqrt(math.pi))
    assert turn_time(math.pi, 1.0, 0.0) == pytest.approx(math.pi)
    env = one_robot(turn_accel=0.75)
    run(env, {"robot_0": [1, 0]})
    assert arrivals(env) == pytest.approx([12.0, 24.0 + math.pi + 4.0 / 3.0])


def test_goal_tolerance_reversal_and_straight_on():
    """Tolerance 0.4 m: 0 -> 1 stops at x = 9.6 (11.6 s); back to 0 covers 9.6 - 0.4 m after
    a turn of pi; straight on to vertex 2 covers 0.4 + 10 - 0.4 m with no turn."""
    env = one_robot(goal_tolerance=0.4)
    run(env, {"robot_0": [1, 0]})
    a = arrivals(env)
    assert a == pytest.approx([11.6, 11.6 + math.pi + 11.2])
    sim = env.unwrapped.sim
    assert sim.position(0) == pytest.approx((0.4, 0.0))
    assert env.unwrapped.summary()["distance"] == pytest.approx(9.6 + 9.2)
    env = one_robot((10.0, 10.0), goal_tolerance=0.4)
    run(env, {"robot_0": [1, 2]})
    assert arrivals(env) == pytest.approx([11.6, 11.6 + 12.0])
    assert env.unwrapped.sim.position(0) == pytest.approx((19.6, 0.0))


def head_on(**kw):
    opts = dict(
        n_robots=2,
        start_vertices=(0, 1),
        start_jitter=0.0,
        interference_mode="ros",
        anomalies=(0,),
        duration=106.0,
    )
    opts.update(kw)
    return patrol_env.make(line_graph([100.0]), **opts)


def test_ros_interference_brakes_waits_and_resends():
    """Head-on on 100 m: both cover 100/102 m/s; 2 m apart at t* = 49.98 (arc 49); robot 1,
    cruising at 1 m/s, brakes over 1 m in 2 s, waits 0.5 s, then 50 m from rest (52 s)."""
    env = head_on()
    run(env, {"robot_0": [1, 0], "robot_1": [0, 1]})
    log = {r: t for t, r, _ in reversed(env.unwrapped.view.visit_log) if t > 0}
    assert log[0] == pytest.approx(102.0)
    assert log[1] == pytest.approx(49.98 + 2.0 + 0.5 + 52.0)
    s = env.unwrapped.summary()
    assert s["interference_per_robot"] == [0, 1]
    assert s["legs_abandoned"] == 0
    assert s["distance"] == pytest.approx(200.0 + (106.0 - 102.0 - math.pi) * 100.0 / 102.0)


def test_ros_interference_abandons_the_leg_after_the_resends():
    """With no resend allowed robot 1 abandons at its stop (t = 52.48, 50 m from vertex 1):
    it decides again from vertex 1 with no visit; going on to 0 leaves 50 m (52 s)."""
    env = head_on(interference_resend_limit=0)
    seen = []

    def watch(e):
        v = e.unwrapped.view
        if 1 in v.deciding and 0 < v.time < 100:
            seen.append((v.time, v.vertex[1], v.leg_abandoned(1), v.position(1)))

    run(env, {"robot_0": [1, 0], "robot_1": [0, 0, 1]}, before_step=watch)
    assert len(seen) == 1
    t, vtx, abandoned, pos = seen[0]
    assert t == pytest.approx(52.48) and vtx == 1 and abandoned
    assert pos == pytest.approx((50.0, 0.0))
    log = [(t, r) for t, r, _ in env.unwrapped.view.visit_log if t > 0]
    assert [r for _, r in log] == [0, 1]  # robot 0 at 102, robot 1 at 104.48
    assert log[1][0] == pytest.approx(52.48 + 52.0)
    assert env.unwrapped.summary()["legs_abandoned"] == 1


def test_trapezoid_speed():
    """Speed of a 10 m / 12 s leg: 0.25 m/s at 0.5 s, cruise 1 m/s, 0.5 m/s 1 s before the end;
    a 1 m leg is a triangle with peak sqrt(0.5)."""
    assert speed_at(0.5, 10.0, 12.0, 1.0, 0.5) == pytest.approx(0.25)
    assert speed_at(6.0, 10.0, 12.0, 1.0, 0.5) == pytest.approx(1.0)
    assert speed_at(11.0, 10.0, 12.0, 1.0, 0.5) == pytest.approx(0.5)
    T = 2 * math.sqrt(2.0)
    assert speed_at(T / 2, 1.0, T, 1.0, 0.5) == pytest.approx(math.sqrt(0.5))


def test_monitor_average_counts_unrevisited_vertices_as_zero():
    """0 -> 1 -> 0 on one edge: vertex 0 has one interval (24 + pi), vertex 1 none: the
    monitor's graph average is (24 + pi + 0) / 2, ours is 24 + pi."""
    env = one_robot()
    run(env, {"robot_0": [1, 0]})
    s = env.unwrapped.summary()
    assert s["avg_idleness"] == pytest.approx(24.0 + math.pi)
    assert s["avg_idleness_monitor"] == pytest.approx((24.0 + math.pi) / 2)


def test_binary_connectivity_ignores_exchange_counts():
    """Two robots dwelling 3 m apart exchange 4 times: weighted lambda2 = 8, binary 2."""
    env = patrol_env.make(
        line_graph([3.0, 100.0]),
        n_robots=2,
        start_vertices=(0, 1),
        decision_delay=200.0,
        duration=95.0,
        interference_mode="none",
        start_jitter=0.0,
    )
    run(env, {"robot_0": [1], "robot_1": [2]})
    s = env.unwrapped.summary()
    assert s["algebraic_connectivity"] == pytest.approx(8.0)
    assert s["algebraic_connectivity_binary"] == pytest.approx(2.0)


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
def test_presets_replicate_and_vary_over_seeds(fidelity):
    """Same seed, same episode; different seeds, different idleness (start jitter), for an
    algorithm that is deterministic given its start (CGG)."""

    def once(seed):
        pol = baselines.make("CGG")
        env = patrol_env.make(
            "office", fidelity=fidelity, duration=600.0, action_mode=pol.action_mode
        )
        s = patrol_env.rollout(env, pol, seed=seed)
        return s["avg_idleness"], s["exchanges"], s["interference"]

    assert once(4) == once(4)
    assert len({once(s)[0] for s in range(4)}) == 4
    assert np.isfinite(once(0)[0])


def test_study_grid_over_fidelity_and_reference_runs_ros():
    """``--grid fidelity=graph,ros`` gives jobs with the resolved preset fields; the reference
    preset runs "ros"."""
    from patrol_env.study.spec import REFERENCE, StudySpec, preset

    d = preset("demo")
    d["grid"]["fidelity"] = ("graph", "ros")
    modes = {
        (j.config["fidelity"], j.config["interference_mode"], j.config["goal_tolerance"])
        for j in StudySpec.from_dict(d).jobs()
    }
    assert modes == {("graph", "pause", 0.0), ("ros", "ros", 0.4)}
    assert REFERENCE["fidelity"] == "ros"


def yield_line(duration):
    """Robot 0 waits at vertex 1 (x = 10) until t = 20 (100 messages), then goes to x = 30;
    robot 1 goes 0 -> 2 (x = 0 -> 20, through robot 0)."""
    env = patrol_env.make(
        line_graph([10.0, 10.0, 10.0]),
        n_robots=2,
        start_vertices=(1, 0),
        start_jitter=0.0,
        interference_mode="none",
        blocking="yield",
        action_mode="any",
        duration=duration,
        anomalies=(0,),
    )

    def hold(e):
        v = e.unwrapped.view
        if v.time == 0.0:
            v.send(0, 100)

    run(env, {"robot_0": [3], "robot_1": [2]}, before_step=hold)
    return env


def test_blocking_waits_behind_a_lower_id_robot_then_reaccelerates():
    """Robot 1 (20 m in 22 s) stops 0.66 m before robot 0, at x = 9.34, t = 9.34 * 22/20;
    robot 0 leaves at t = 20 so robot 1 is clear at once and resumes at 20.2 with 10.66 m from
    rest (12.66 s): it arrives at 32.86 and passes vertex 1 at 20.2 + 0.66 * 12.66/10.66."""
    env = yield_line(15.0)
    sim = env.unwrapped.sim
    assert sim.position(1) == pytest.approx((9.34, 0.0))
    assert sim.blocked_by == [-1, 0] and sim.blocks == [0, 1]
    env = yield_line(40.0)
    visits = [(t, r, v) for t, r, v in env.unwrapped.view.visit_log if t > 0]
    assert visits == [(pytest.approx(32.86), 1, 2)]
    sim = env.unwrapped.sim
    assert sim.blocks == [0, 1] and sim.blocked_by == [-1, -1]
    # the run stops at robot 1's arrival (its queue is empty): robot 0 is 12.86 s into its leg
    assert env.unwrapped.summary()["distance"] == pytest.approx(20.0 + 12.86 * 20.0 / 22.0)


def test_blocking_exit_time_in_closed_form():
    """A robot passing x = 0 at 1 m/s leaves the 0.66 m disc around (0, 0) at t = 0.66."""
    from patrol_env.sim.motion import first_exit

    plan = [(-5.0, 5.0, -5.0, 0.0, 1.0, 0.0)]
    assert first_exit(plan, 0.0, 0.0, -5.0, 5.0, 0.66**2) == -5.0  # outside at the start
    assert first_exit(plan, 0.0, 0.0, -0.5, 5.0, 0.66**2) == pytest.approx(0.66)
    assert first_exit([(0.0, 9.0, 0.0, 0.0, 0.0, 0.0)], 0.1, 0.0, 0.0, 9.0, 0.66**2) is None


def test_blocking_chain_unwinds():
    """Robot 2 starts with robot 1 at x = 0: blocked at once, it resumes 0.2 s after robot 1 is
    0.66 m ahead (t = 0.726 + 0.2), then stops 0.66 m behind the stopped robot 1 (x = 8.68);
    when robot 1 goes on at 20.2 it is clear at once, so robot 2 resumes at 20.4 (11.32 m from
    rest, 13.32 s)."""

    def chain(duration):
        env = patrol_env.make(
            line_graph([10.0, 10.0, 10.0]),
            n_robots=3,
            start_vertices=(1, 0, 0),
            start_jitter=0.0,
            interference_mode="none",
            blocking="yield",
            action_mode="any",
            duration=duration,
            anomalies=(0,),
        )

        def hold(e):
            if e.unwrapped.view.time == 0.0:
                e.unwrapped.view.send(0, 100)

        run(env, {"robot_0": [3], "robot_1": [2], "robot_2": [2]}, before_step=hold)
        return env.unwrapped.sim

    sim = chain(15.0)
    assert sim.position(1) == pytest.approx((9.34, 0.0))
    assert sim.position(2) == pytest.approx((8.68, 0.0))
    assert sim.blocked_by == [-1, 0, 1] and sim.blocks == [0, 1, 2]
    sim = chain(32.5)
    assert sim.blocked_by == [-1, -1, -1]
    assert sim.position(2) == pytest.approx((8.68 + 12.1 * 11.32 / 13.32, 0.0))


def passing_line(comm_timeout):
    """Robot 0 goes x = 0 -> 30 (30 m in 32 s), robot 1 x = 20 -> 0 (20 m in 22 s), both
    leaving at t = 0 at constant arc rates 30/32 and 20/22 m/s; resume delay 2 s."""
    env = patrol_env.make(
        line_graph([10.0, 10.0, 10.0]),
        n_robots=2,
        start_vertices=(0, 2),
        start_jitter=0.0,
        interference_mode="none",
        blocking="yield",
        blocking_resume_delay=2.0,
        comm_timeout=comm_timeout,
        action_mode="any",
        duration=60.0,
        anomalies=(0,),
    )
    run(env, {"robot_0": [3], "robot_1": [0]})
    return env.unwrapped.sim


def test_blocking_resume_is_not_postponed_by_a_later_search():
    """Robot 1 stops when the gap closes to 0.66 m: tb = 19.34 / (20/22 + 30/32), at
    x_h = 20 - tb 20/22; robot 0 passes through and is 0.66 m past the stop at
    te = tb + 1.32 / (30/32), so robot 1 resumes at te + 2 and covers x_h m from rest
    (x_h + 2 s).  The first exchange is at 5 m (t1 = 15 / (20/22 + 30/32)); with a 4.5 s
    timeout the second falls in (te, te + 2) and searches the pair again: the resume stays."""
    closing = 20.0 / 22.0 + 30.0 / 32.0
    tb = 19.34 / closing
    x_h = 20.0 - tb * 20.0 / 22.0
    te = tb + 1.32 / (30.0 / 32.0)
    t1 = 15.0 / closing
    want = te + 2.0 + x_h + 2.0
    sim = passing_line(4.5)
    assert [t for t, _, _ in sim.exchange_log] == pytest.approx([t1, t1 + 4.5])
    assert te < t1 + 4.5 < te + 2.0
    assert sim.blocks == [0, 1]
    arrivals = [(t, v) for t, r, v in sim.visit_log if r == 1 and t > 0]
    assert arrivals == [(pytest.approx(want, abs=1e-9), 0)]
    far = passing_line(1000.0)  # one exchange only
    assert len(far.exchange_log) == 1
    assert [(t, v) for t, r, v in far.visit_log if r == 1 and t > 0] == arrivals


@pytest.mark.parametrize("fidelity", ["ros", "fork"])
def test_blocking_routes_do_not_depend_on_the_exchange_schedule(fidelity):
    """Without interference nothing of the motion reads the beliefs or the exchanges: RAND's
    routes and visit times under robots as obstacles are the same for a 30 s and a 5 s
    comm_timeout (up to rounding: contact roots are computed from the search time)."""
    logs = []
    for timeout in (30.0, 5.0):
        pol = baselines.make("RAND")
        env = patrol_env.make(
            "office",
            fidelity=fidelity,
            interference_mode="none",
            comm_timeout=timeout,
            action_mode=pol.action_mode,
            duration=1800.0,
        )
        patrol_env.rollout(env, pol, seed=3)
        sim = env.unwrapped.sim
        logs.append((sim.visit_base, list(sim.visit_log), sim.n_exchanges, sum(sim.blocks)))
    (b30, v30, x30, k30), (b5, v5, x5, k5) = logs
    assert x5 > x30 and k30 == k5 > 0
    assert b30 == b5 and [e[1:] for e in v30] == [e[1:] for e in v5]
    assert [e[0] for e in v30] == pytest.approx([e[0] for e in v5], abs=1e-9)


@pytest.mark.parametrize("alg", list(baselines.registered()))
def test_every_baseline_decides_again_after_abandoned_legs(alg):
    """With no resend allowed every interference abandons a leg: each algorithm keeps giving
    valid goals from the rest point (and DTAP re-auctions from its last vertex)."""
    pol = baselines.make(alg)
    env = patrol_env.make(
        "office",
        fidelity="ros",
        interference_resend_limit=0,
        action_mode=pol.action_mode,
        duration=900.0,
    )
    s = patrol_env.rollout(env, pol, seed=2)
    check_abandoned_legs(env, s)
    assert s["visits"] > 8


def check_abandoned_legs(env, s: dict) -> None:
    """What bounds ``legs_abandoned``.  A leg is abandoned only after a stop: an interference
    stop (``interference_mode="ros"``; the other modes pause or only count) or a move_base
    recovery, which share the leg's ``interference_resend_limit`` resends, or a stall, which
    abandons both robots' legs; a leg is abandoned once, whatever stops it had.  So abandons
    never exceed those stops.  With no resend allowed every ros interference (counted while
    moving, so on a leg not yet doomed) dooms its leg, abandoned at the end of its stop unless
    the episode ends first (one leg per robot) or the robot fails: interference - abandons
    <= n + failures.  (Recovery and stall abandons make abandons exceed interference: the
    bound 0 <= interference - abandons held only without them.)"""
    cfg = env.unwrapped.config
    ros = cfg.interference_mode == "ros"
    stops = (s["interference"] if ros else 0) + s["recoveries"] + 2 * s["stalls"]
    assert 0 <= s["legs_abandoned"] <= stops, s
    if ros and cfg.interference_resend_limit == 0:
        slack = env.unwrapped.sim.n + s["robot_failures"]
        assert s["interference"] - s["legs_abandoned"] <= slack, s


@pytest.mark.parametrize("fidelity", ["ros", "ros_2014", "fork"])
def test_abandoned_legs_over_presets_and_options(fidelity):
    """The bounds of :func:`check_abandoned_legs` over the presets and the options that change
    abandons: the resend limit, the exchange timeout (it changes the routes: the old bound
    failed with comm_timeout=25, PHPCC, seed 2, whose one recovery gave 254 interferences and
    255 abandons), stalls and failures."""
    options = [
        dict(interference_resend_limit=0, comm_timeout=25.0),
        dict(interference_resend_limit=0, stall_probability=0.5),
        dict(interference_resend_limit=3, stall_probability=0.5),
        dict(interference_resend_limit=0, failure_rate=4.0, failure_recovery_time=60.0),
    ]
    seen = {"recoveries": 0, "stalls": 0, "legs_abandoned": 0}
    for alg in ("PHPCC", "CR"):
        pol = baselines.make(alg)
        for opts in options:
            env = patrol_env.make(
                "office", fidelity=fidelity, action_mode=pol.action_mode, duration=900.0, **opts
            )
            s = patrol_env.rollout(env, pol, seed=2)
            check_abandoned_legs(env, s)
            for k in seen:
                seen[k] += s[k]
    assert all(seen.values()), seen  # every kind of abandon happened
    if fidelity == "ros":
        pol = baselines.make("PHPCC")
        env = patrol_env.make(
            "office",
            fidelity="ros",
            interference_resend_limit=0,
            action_mode=pol.action_mode,
            duration=900.0,
            comm_timeout=25.0,
        )
        s = patrol_env.rollout(env, pol, seed=2)
        assert s["recoveries"] >= 1 and s["legs_abandoned"] > s["interference"]


def watch_plan_continuity(monkeypatch) -> list[int]:
    """Patch the contact refresh so every plan change asserts that the new plan starts where
    the old one had the robot at that instant; returns the one-element counter of checks."""
    from patrol_env.sim.contacts import ContactSearch
    from patrol_env.sim.motion import position

    saved: dict[int, list] = {}
    checked = [0]
    orig = ContactSearch.refresh

    def refresh(self):
        rob, now = self.rob, self.ev.now
        for d in rob.dirty:
            if d in saved and now > 0:
                old = position(saved[d], now)
                assert position(rob.plan[d], now) == pytest.approx(old, abs=1e-6), (d, now)
                checked[0] += 1
        orig(self)
        saved.clear()
        saved.update({i: list(p) for i, p in enumerate(rob.plan)})

    monkeypatch.setattr(ContactSearch, "refresh", refresh)
    return checked


@pytest.mark.parametrize("alg", ["RAND", "GBS", "HPCC", "DTAP"])
def test_no_plan_change_teleports_a_robot(alg, monkeypatch):
    """Every re-plan (decision, ros stop, block, release, abandon) starts where the robot is:
    the new plan and the old one give the same position at the instant of the change."""
    checked = watch_plan_continuity(monkeypatch)
    pol = baselines.make(alg)
    env = patrol_env.make(
        "office",
        fidelity="ros",
        interference_resend_limit=1,
        action_mode=pol.action_mode,
        duration=600.0,
    )
    s = patrol_env.rollout(env, pol, seed=1)
    assert checked[0] > s["decisions"] // 2


def test_plain_wait_delays_the_pending_departure():
    """view.wait(i, s) adds s seconds to robot i's pending departure, on top of its messages'
    delay, once (the next leg does not wait); bad waits and non-deciding robots are refused."""
    env = one_robot()

    def wait(e):
        v = e.unwrapped.view
        if v.deciding and v.time == 0.0:
            v.wait(0, 1.5)
            v.wait(0, 0.25)
            v.send(0, 1)

    run(env, {"robot_0": [1, 0]}, before_step=wait)
    a = arrivals(env)
    assert a[0] == pytest.approx(1.75 + 0.2 + 12.0)
    assert a[1] == pytest.approx(a[0] + math.pi + 12.0)
    env.reset(seed=0)
    for bad in (-1.0, math.inf, math.nan, "1"):
        with pytest.raises(SimError, match="wait"):
            env.unwrapped.view.wait(0, bad)
    env.unwrapped.sim.decide(0, 1)
    with pytest.raises(SimError, match="not deciding"):
        env.unwrapped.view.wait(0, 1.0)


def test_cancel_while_braking_for_a_ros_interference_finishes_the_braking():
    """The head-on run plus robot 2 arriving at vertex 1 from 49 m at t = 51 (49 + 2 s): robot 1
    brakes on [49.98, 51.98] from arc 49 to 50; cancelled at 51 it ends that braking at 50 m
    from vertex 1 (x = 50) at 51.98 and decides there at once (no 0.5 s pause, no resend)."""
    env = patrol_env.make(
        line_graph([100.0, 49.0]),
        n_robots=3,
        start_vertices=(0, 1, 2),
        start_jitter=0.0,
        interference_mode="ros",
        anomalies=(0,),
        duration=106.0,
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    for i, g in enumerate((1, 0, 1)):
        sim.decide(i, g)
    sim.advance()
    assert sim.now == pytest.approx(51.0) and sim.pending == [2]
    assert sim.interference == [0, 1, 0]
    sim.cancel(1)
    sim.decide(2, 2)
    sim.advance()
    assert sim.now == pytest.approx(51.98) and sim.pending == [1]
    assert sim.position(1) == pytest.approx((50.0, 0.0)) and sim.rest[1] == pytest.approx(
        (1, 0, 50.0)
    )
    assert sim.interference == [0, 1, 0] and sim.cancels == [0, 1, 0] and sim.aborted == [0, 0, 0]


def test_cancel_of_a_blocked_robot_abandons_at_once():
    """As in yield_line robot 1 stops behind robot 0 at x = 9.34 (t = 10.274); robot 2 arrives
    at vertex 3 from 15 m at t = 17, when robot 1 is cancelled: it decides at once where it
    stands (no visit), no longer blocked."""
    env = patrol_env.make(
        line_graph([10.0, 10.0, 10.0, 15.0]),
        n_robots=3,
        start_vertices=(1, 0, 4),
        start_jitter=0.0,
        interference_mode="none",
        blocking="yield",
        action_mode="any",
        duration=60.0,
        anomalies=(0,),
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.wait(0, 20.0)
    for i, g in enumerate((3, 2, 3)):
        sim.decide(i, g)
    sim.advance()
    assert sim.now == pytest.approx(17.0) and sim.pending == [2]
    assert sim.blocked_by == [-1, 0, -1] and sim.position(1) == pytest.approx((9.34, 0.0))
    sim.cancel(1)
    sim.decide(2, 4)
    sim.advance()
    assert sim.now == pytest.approx(17.0) and sim.pending == [1]
    assert sim.blocked_by == [-1, -1, -1] and sim.rest[1] == pytest.approx((0, 1, 9.34))
    assert sim.cancels == [0, 1, 0] and [v for _, r, v in sim.visit_log if r == 1] == [0]


@pytest.mark.parametrize(
    "options",
    [dict(fidelity="ros", blocking="yield"), dict(fidelity="graph", interference_mode="pause")],
)
def test_no_cancel_teleports_a_robot(options, monkeypatch):
    """Random walks with a random travelling robot's leg cancelled at every decision instant:
    every plan change (cancel, abandon, the new leg from the rest point) starts where the
    robot is."""
    checked = watch_plan_continuity(monkeypatch)
    env = patrol_env.make("office", n_robots=8, duration=900.0, **options)
    sim = random_walk(env, 5, cancel=True)
    assert sum(sim.cancels) > 50 and checked[0] > 100
