"""Known answers of the event-driven core, computed by hand on tiny graphs (docs/model.md, docs/metrics.md)."""

from __future__ import annotations

import math

import pytest

import patrol_env
from patrol_env.sim.core import SimError
from tests.helpers import line_graph, run


def test_timing_turns_and_idleness_convention():
    """0->1->0->1 on a 10 m edge: arrivals 12.2, 24.4+pi, 36.6+2pi; the start is the first visit."""
    env = patrol_env.make(
        line_graph([10.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=(0,),
        interference_mode="none",
    )
    run(env, {"robot_0": [1, 0, 1]})
    times = [t for t, _, _ in env.unwrapped.view.visit_log]
    want = [0.0, 12.2, 24.4 + math.pi, 36.6 + 2 * math.pi]
    assert times == pytest.approx(want, abs=1e-9)
    m = env.unwrapped.summary()
    # vertex 0: one interval 24.4+pi (from the start visit at t=0); vertex 1: 24.4+2pi
    assert m["vertex_mean_interval"] == pytest.approx([24.4 + math.pi, 24.4 + 2 * math.pi])
    assert m["avg_idleness"] == pytest.approx(24.4 + 1.5 * math.pi)
    assert m["worst_idleness"] == pytest.approx(24.4 + 2 * math.pi)
    assert m["vertices_not_revisited"] == 0


def test_decision_delay_and_short_leg_profile():
    """A 1 m leg takes 2 sqrt(1/0.5) s and departs after decision_delay."""
    env = patrol_env.make(
        line_graph([1.0]),
        start_jitter=0.0,
        decision_delay=2.2,
        n_robots=1,
        start_vertices=(0,),
        interference_mode="none",
    )
    run(env, {"robot_0": [1]})
    t = env.unwrapped.view.visit_log[-1][0]
    assert t == pytest.approx(2.2 + 2 * math.sqrt(2.0))


def head_on(**kw):
    g = line_graph([100.0])
    opts = dict(
        n_robots=2,
        start_vertices=(0, 1),
        speed=10.0,
        accel=1000.0,
        decision_delay=0.0,
        start_jitter=0.0,
        duration=20.0,
        anomalies=(0,),
    )
    opts.update(kw)
    return patrol_env.make(g, **opts)


@pytest.mark.parametrize("mode", ["none", "pause"])
def test_head_on_crossing_at_10_mps_exchanges_exactly_once(mode):
    """Two robots crossing head-on at 10 m/s on a 100 m edge exchange once, at the exact time."""
    env = head_on(interference_mode=mode)
    run(env, {"robot_0": [1, 0, 1], "robot_1": [0, 1, 0]})
    log = env.unwrapped.sim.exchange_log
    assert len(log) == 1
    v = 100.0 / (10.0 + 10.0 / 1000.0)  # average speed L / T
    assert log[0][0] == pytest.approx(95.0 / (2 * v), abs=1e-9)
    assert log[0][1:] == (0, 1)


def test_interference_pauses_the_higher_id_robot_once():
    """Robot 1 pauses 0.5 s when 2 m from robot 0: its arrival moves by exactly 0.5 s."""
    env = head_on()
    run(env, {"robot_0": [1, 0], "robot_1": [0, 1]})
    arrivals = {}
    for t, r, _ in env.unwrapped.view.visit_log:
        if t > 0:
            arrivals.setdefault(r, t)
    T = 100.0 / 10.0 + 10.0 / 1000.0
    assert arrivals[0] == pytest.approx(T)
    assert arrivals[1] == pytest.approx(T + 0.5)
    assert env.unwrapped.sim.interference[0] == 0
    assert env.unwrapped.sim.interference[1] >= 1


def test_pair_timeout_repeats_exchanges_while_in_range():
    """Two robots dwelling 3 m apart exchange at t = 0, 30, 60 and 90 (timeout 30 s)."""
    env = patrol_env.make(
        line_graph([3.0, 100.0]),
        start_jitter=0.0,
        decision_delay=200.2,
        n_robots=2,
        start_vertices=(0, 1),
        duration=95.0,
        interference_mode="none",
    )
    run(env, {"robot_0": [1], "robot_1": [2]})
    assert [t for t, _, _ in env.unwrapped.sim.exchange_log] == pytest.approx([0, 30, 60, 90])
    assert env.unwrapped.summary()["algebraic_connectivity"] == pytest.approx(8.0)


def test_consensus_time_at_the_exchange():
    """Each robot measures its start vertex; they agree on S* at the exchange at t = 3.2."""
    env = patrol_env.make(
        line_graph([10.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=2,
        start_vertices=(0, 1),
        anomalies=(1,),
        interference_mode="none",
        duration=10.0,
    )
    run(env, {"robot_0": [1], "robot_1": [0]})
    s = env.unwrapped.summary()
    assert env.unwrapped.sim.exchange_log[0][0] == pytest.approx(3.2)
    assert s["consensus_time"] == pytest.approx(3.2)
    assert s["f_score"] == 1.0 and s["system_error"] == 0.0
    assert s["tp_consensus"] == 1 and s["fp_consensus"] == 0
    assert s["tp_consensus_time"] == pytest.approx(3.2)


def test_start_vertex_measured_at_t0():
    """The start vertex is measured at t = 0: belief 1 at the anomaly with no noise."""
    env = patrol_env.make(
        line_graph([10.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=(1,),
        anomalies=(1,),
    )
    env.reset(seed=0)
    assert env.unwrapped.sim.beliefs[0].tolist() == [0, 1]
    assert env.unwrapped.summary()["system_error"] == pytest.approx(0.25)


@pytest.mark.parametrize("on_pass", [False, True])
def test_visit_on_pass(on_pass):
    """Passing vertex 1 on the way 0 -> 2 registers a visit only with visit_on_pass."""
    env = patrol_env.make(
        line_graph([5.0, 5.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=(0,),
        action_mode="any",
        visit_on_pass=on_pass,
    )
    run(env, {"robot_0": [2]})
    view = env.unwrapped.view
    assert view.visit_count[1] == (1 if on_pass else 0)
    assert view.vertex[0] == 2 and view.prev_vertex[0] == 1
    # one travel of 10 m: 0.2 + 10/1 + 1/0.5 = 12.2 s, no stop at vertex 1
    assert view.visit_log[-1][0] == pytest.approx(12.2)


def test_anomaly_appear_time():
    """Before the anomaly appears S* = 0: a reading of the vertex then gives belief 0."""
    env = patrol_env.make(
        line_graph([10.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=(1,),
        anomalies=(1,),
        anomaly_appear_time=5.0,
        duration=40.0,
    )
    run(env, {"robot_0": [0, 1]})
    sim = env.unwrapped.sim
    assert sim.truth.tolist() == [0, 1]
    # t=0 reading 0 (belief 0), t=24.4+pi reading 1 -> fused to 1/2
    assert sim.beliefs[0].tolist() == [-1, 0]


def test_decide_rejects_robot_not_at_decision_point():
    """The core refuses a decision for a travelling robot and a goal equal to the vertex."""
    env = patrol_env.make(
        line_graph([10.0]), start_jitter=0.0, decision_delay=0.2, n_robots=1, start_vertices=(0,)
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    with pytest.raises(SimError, match="not another vertex"):
        sim.decide(0, 0)
    sim.decide(0, 1)
    with pytest.raises(SimError, match="not at a decision point"):
        sim.decide(0, 0)


def test_distance_travelled():
    """Distance is the path length of completed legs plus the covered part of the current one."""
    env = patrol_env.make(
        line_graph([10.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=(0,),
        duration=18.4,
        interference_mode="none",
    )
    run(env, {"robot_0": [1, 0]})
    # leg 2 departs at 12.4 + pi ~ 15.54 s; at 18.4 s it has covered (18.4 - 15.54)/12 of 10 m
    covered = (18.4 - (12.4 + math.pi)) / 12.0 * 10.0
    assert env.unwrapped.summary()["distance"] == pytest.approx(10.0 + covered)


def test_simultaneous_exchanges_in_id_order():
    """Three robots in mutual range at t = 0 exchange (0,1), (0,2), (1,2) in that order."""
    import networkx as nx

    from patrol_env.maps import from_networkx

    G = nx.Graph()
    for v, xy in enumerate([(0, 0), (2, 0), (1, 1.5), (50, 0)]):
        G.add_node(v, pos=xy)
    G.add_edges_from([(0, 3), (1, 3), (2, 3)])
    env = patrol_env.make(
        from_networkx(G),
        start_jitter=0.0,
        decision_delay=5.2,
        n_robots=3,
        start_vertices=(0, 1, 2),
        anomalies=(2,),
        duration=4.0,
        interference_mode="none",
    )
    run(env, {"robot_0": [3], "robot_1": [3], "robot_2": [3]})
    sim = env.unwrapped.sim
    assert [(i, j) for _, i, j in sim.exchange_log] == [(0, 1), (0, 2), (1, 2)]
    # after the chain every robot knows all three start vertices
    assert sim.beliefs.tolist() == [[-1, -1, 1, 0]] * 3


def test_intermittent_anomaly_switches_truth():
    """An anomaly on for 10 s, off for 5 s: S* switches at 10, 15, 25, 30 and is on at 40."""
    env = patrol_env.make(
        line_graph([10.0]),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=(0,),
        anomalies=(1,),
        anomaly_on_time=10.0,
        anomaly_off_time=5.0,
        duration=40.0,
        record_series=True,
    )
    run(env, {"robot_0": [1, 0, 1, 0]})
    sim = env.unwrapped.sim
    switch_times = [t for t, _, _ in sim.tracker.series if t in (10.0, 15.0, 25.0, 30.0)]
    assert sorted(set(switch_times)) == [10.0, 15.0, 25.0, 30.0]
    assert sim.truth.tolist() == [0, 1]
    # the robot saw vertex 1 at 12.2 s, while the anomaly was off: it believes 0 there
    assert sim.beliefs[0, 1] == -1


def _cancel_setup(**kw):
    """Line 0 -10- 1 -100- 2; robot 0 at 0 -> 1 (arrives 12), robot 1 at 2 -> 0 (110 m, 112 s)."""
    env = patrol_env.make(
        line_graph([10.0, 100.0]),
        start_jitter=0.0,
        decision_delay=0.0,
        n_robots=2,
        start_vertices=(0, 2),
        interference_mode="none",
        **kw,
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.decide(0, 1)
    sim.decide(1, 0)
    sim.advance()
    return sim


def test_cancel_brakes_to_rest_and_decides_from_the_rest_point():
    """At t = 12 robot 1 cruises at 1 m/s, 110 * 12/112 m along its leg: braking at 0.5 m/s^2
    covers v^2 / (2 accel) = 1 m in 2 s, so it rests at d = 1320/112 + 1 m from vertex 2 at
    t = 14 and decides again there (no visit).  Going on to vertex 1 leaves 100 - d m: a
    trapezoid of 100 - d + 2 s, no turn (straight on)."""
    sim = _cancel_setup()
    assert sim.now == pytest.approx(12.0) and sim.pending == [0]
    sim.cancel(1)
    sim.decide(0, 0)
    sim.advance()
    d = 1320.0 / 112.0 + 1.0
    assert sim.now == pytest.approx(14.0) and sim.pending == [1]
    assert sim.position(1) == pytest.approx((110.0 - d, 0.0))
    assert sim.rest[1] == pytest.approx((2, 1, d)) and sim.abandoned[1]
    assert sim.visit_count_by[1].tolist() == [0, 0, 1]  # only its start
    assert sim.distance[1] == pytest.approx(d)
    assert sim.cancels == [0, 1] and sim.aborted == [0, 0] and sim.interference == [0, 0]
    sim.decide(1, 1)
    while 1 not in sim.pending:
        for i in sim.pending:
            sim.decide(i, 1 if sim.vertex[i] == 0 else 0)
        sim.advance()
    assert sim.now == pytest.approx(14.0 + (100.0 - d) + 2.0)
    assert sim.visit_log[-1][1:] == (1, 1) and sim.distance[1] == pytest.approx(100.0)


def test_cancel_in_the_departure_wait_decides_again_at_once():
    """Robot 1 waits 20 s before departing; cancelled at t = 12 it decides again at once from
    vertex 2, having moved nowhere."""
    env = patrol_env.make(
        line_graph([10.0, 100.0]),
        start_jitter=0.0,
        decision_delay=0.0,
        n_robots=2,
        start_vertices=(0, 2),
        interference_mode="none",
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.decide(0, 1)
    sim.wait(1, 20.0)
    sim.decide(1, 0)
    sim.advance()
    assert sim.now == pytest.approx(12.0)
    sim.cancel(1)
    sim.decide(0, 0)
    sim.advance()
    assert sim.now == pytest.approx(12.0) and sim.pending == [1]
    assert sim.rest[1] is None and sim.vertex[1] == 2 and sim.position(1) == (110.0, 0.0)
    assert sim.distance[1] == 0.0 and sim.cancels == [0, 1]
    sim.decide(1, 1)  # 100 m from rest: arrives 102 s later
    while 1 not in sim.pending:
        for i in sim.pending:
            sim.decide(i, 1 if sim.vertex[i] == 0 else 0)
        sim.advance()
    assert sim.now == pytest.approx(114.0) and sim.visit_log[-1][1:] == (1, 1)


def test_cancel_of_a_robot_that_is_not_travelling_is_an_error():
    sim = _cancel_setup()
    with pytest.raises(SimError, match="robot_0 cannot cancel at t=12.000: it is not travelling"):
        sim.cancel(0)
