"""Robot failures (sim/failures.py; docs/model.md, "Robot failures"): known answers computed by
hand on tiny graphs, determinism, independence of the other draws, and invariants."""

from __future__ import annotations

import math
import re

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.maps import from_networkx, resolve_map
from patrol_env.sim.core import PatrolSim
from tests.helpers import line_graph

EXACT = dict(start_jitter=0.0, decision_delay=0.0, interference_mode="none", anomalies=(0,))


def _sim(graph, seed=0, **kw):
    cfg = PatrolConfig(**{**EXACT, **kw})
    rec = cfg.env.recording
    sim = PatrolSim(
        graph,
        cfg.world,
        cfg.start_vertices,
        cfg.anomalies,
        record_series=rec.series,
        record_trajectories=rec.trajectories,
    )
    sim.reset(np.random.default_rng(seed))
    return sim


def _drive(sim, goals, trace=None):
    """Each deciding robot takes the next goal of its list (then stays deciding: the run ends
    when no robot has a goal left); ``trace(sim)`` is called after every advance."""
    queues = {i: list(g) for i, g in goals.items()}
    while not sim.done:
        for i in list(sim.pending):
            if not queues.get(i):
                return
            sim.decide(i, queues[i].pop(0))
        sim.advance()
        if trace is not None:
            trace(sim)


def _line(**kw):
    """Vertices 0, 1, 2 at x = 0, 10, 20; robot 0 at 0, robot 1 at 2 (10 m legs take
    10 / 1 + 1 / 0.5 = 12 s; the position moves linearly in time along the path)."""
    return _sim(line_graph([10.0, 10.0]), n_robots=2, start_vertices=(0, 2), **kw)


def test_failed_robot_halts_senses_and_exchanges_nothing():
    """Robot 1 (2 -> 1) fails at t = 3, 2.5 m along: it stays at x = 17.5, never visits; robot
    0 (0 -> 1 -> 2 -> 1) passes it within comm_range but exchanges nothing."""
    sim = _line(failures=[(3.0, 1)], duration=40.0)
    pos = []
    _drive(sim, {0: [1, 2, 1, 2], 1: [1]}, trace=lambda s: pos.append((s.now, s.position(1))))
    assert sim.alive == [True, False]
    assert sim.failed_at == [math.inf, 3.0]
    assert sim.failure_log == [(3.0, 1, "fail")]
    assert all(p == pytest.approx((17.5, 0.0)) for t, p in pos if t >= 3.0)
    visits = [(t, i, v) for t, i, v in sim.visit_log if t > 0]
    assert [(i, v) for _, i, v in visits] == [(0, 1), (0, 2), (0, 1)]
    assert [t for t, _, _ in visits] == pytest.approx([12.0, 24.0, 36.0 + math.pi])
    assert sim.visit_count.tolist() == [1, 2, 2]
    assert sim.n_exchanges == 0
    s = sim.summary()
    assert (s["robots_remaining"], s["robot_failures"]) == (1, 1)
    # v0 last visited at 0; v1 at 12 and 36 + pi; v2 at 0 and 24 (idleness over [0, 40])
    want = 800.0 + 72.0 + (24.0 + math.pi) ** 2 / 2 + (4.0 - math.pi) ** 2 / 2 + 288.0 + 128.0
    assert sim.idleness_integral() == pytest.approx(want, abs=1e-9)
    # the control: without the failure robot 1 reaches 1 at t = 12 and the pair exchanges
    ctl = _line(duration=40.0)
    _drive(ctl, {0: [1, 2, 1], 1: [1]})
    assert ctl.n_exchanges > 0 and (12.0, 1, 1) in ctl.visit_log


def _narrow_line(widths=(None, 1.0)):
    """The 0 - 1 - 2 line of ``_line`` with passage widths (None: wide); 1.0 m is below the
    single-lane width 3 * 0.33 + 0.225 = 1.215 m."""
    G = nx.Graph()
    for k in range(3):
        G.add_node(k, pos=(10.0 * k, 0.0))
    for k, w in enumerate(widths):
        G.add_edge(k, k + 1, length=10.0, **({} if w is None else {"width": w}))
    return from_networkx(G, name="narrow_line")


def _block_case(mode, widths=(None, 1.0), **kw):
    sim = _sim(
        _narrow_line(widths),
        n_robots=2,
        start_vertices=(0, 2),
        failures=[(3.0, 1)],
        failure_mode=mode,
        blocking="yield",
        blocking_clearance=0.66,
        narrow_passages=True,
        planner_recovery=False,
        duration=60.0,
        **kw,
    )
    _drive(sim, {0: [2], 1: [1]})
    return sim


def test_stopped_robot_in_a_single_lane_passage_blocks_any_id_vanished_does_not():
    """Robot 0 heads 0 -> 2 (20 m in 22 s); robot 1 halts at x = 17.5, inside the single-lane
    edge 1-2.  "stop": robot 0 (the lower id) stops 0.66 m short of it, at x = 16.84,
    t = 16.84 * 22 / 20, and stays there; "vanish": it arrives at 2 at t = 22."""
    stop = _block_case("stop")
    assert stop.blocked_by == [1, -1]
    assert stop.block_since[0] == pytest.approx(16.84 * 22.0 / 20.0, abs=1e-9)
    assert stop.position(0) == pytest.approx((16.84, 0.0), abs=1e-9)
    assert stop.visit_count.tolist() == [1, 0, 1]
    gone = _block_case("vanish")
    assert gone.blocked_by == [-1, -1]
    assert (22.0, 0, 2) in gone.visit_log
    assert gone.visit_count.tolist() == [1, 0, 2]


def test_stopped_robot_on_a_wide_edge_is_passed():
    """The same run with edge 1-2 wide: move_base would plan round the halted robot, so robot
    0 passes it and reaches 2 at t = 22, as if it had vanished."""
    wide = _block_case("stop", widths=(None, None))
    assert wide.blocked_by == [-1, -1] and not wide.alive[1]
    assert (22.0, 0, 2) in wide.visit_log


def test_a_halted_robot_in_a_passage_blocks_only_robots_on_that_edge():
    """Robot 1 halts inside the single-lane edge 1-2, 2.5 m from vertex 2.  Robot 0 driving
    0 -> 1 (edge 0-1, wide) and back is never blocked, although its path ends 7.5 m away
    only; heading for 2 it is blocked where it enters the passage (x = 10: already within the
    clearance there, and getting closer)."""
    sim = _sim(
        _narrow_line((None, 1.0)),
        n_robots=2,
        start_vertices=(0, 2),
        failures=[(3.0, 1)],
        blocking="yield",
        blocking_clearance=8.0,  # a clearance reaching robot 0 on the wide edge too
        narrow_passages=True,
        planner_recovery=False,
        interference_distance=8.0,
        duration=80.0,
    )
    _drive(sim, {0: [1, 0, 2], 1: [1]})
    assert (12.0, 0, 1) in sim.visit_log  # reached 1 though within 8 m of the halted robot
    assert sim.blocked_by == [1, -1]
    assert sim.position(0) == pytest.approx((10.0, 0.0), abs=1e-9)


def _ring(narrow=(0, 1)):
    """A square 0 (0,0), 1 (10,0), 2 (10,10), 3 (0,10) of 10 m edges, edge ``narrow`` 1 m wide."""
    G = nx.Graph()
    for k, xy in enumerate([(0, 0), (10, 0), (10, 10), (0, 10)]):
        G.add_node(k, pos=(float(xy[0]), float(xy[1])))
    for a, b in [(0, 1), (1, 2), (2, 3), (3, 0)]:
        G.add_edge(a, b, length=10.0, **({"width": 1.0} if (a, b) == narrow else {}))
    return from_networkx(G, name="ring4")


@pytest.mark.parametrize("fails", [True, False])
def test_routes_go_round_a_passage_closed_by_a_halted_robot(fails):
    """Robot 1 (1 -> 0) halts inside the single-lane edge 0-1 at t = 3.  Robot 0, at 3 by
    t = 12, then heads to 1: the two 20 m routes tie and the tie rule takes 3 -> 0 -> 1
    (through the passage); with the passage closed the route is 3 -> 2 -> 1, unblocked."""
    sim = _sim(
        _ring(),
        n_robots=2,
        start_vertices=(0, 1),
        failures=[(3.0, 1)] if fails else [],
        blocking="yield",
        blocking_clearance=0.66,
        narrow_passages=True,
        planner_recovery=False,
        record_trajectories=True,
        duration=80.0,
    )
    _drive(sim, {0: [3, 1], 1: [0, 1]} if fails else {0: [3, 1], 1: [2, 3, 2, 3]})
    route0 = [v for t, i, v in sim.route_log if i == 0 and t > 12.0]
    assert route0 == ([2, 1] if fails else [0, 1])
    assert sim.blocked_by == [-1, -1]
    assert sim.visit_count_by[0, 1] == 1
    if fails:
        assert sim.failures.state.closed == {(0, 1): 1}


def test_blocked_by_a_stopped_robot_recovers_then_backs_away():
    """With recovery, robot 0 blocked by the halted robot 1 runs move_base's recovery cycle
    (abort after 5 * 5 + 2 * 0.05 s, back up 1.01 s, resend) until the resends are used up,
    abandons the leg and, heading back to 0, is not held by the robot behind it."""
    sim = _sim(
        _narrow_line(),
        n_robots=2,
        start_vertices=(0, 2),
        narrow_passages=True,
        failures=[(3.0, 1)],
        blocking="yield",
        blocking_clearance=0.66,
        planner_recovery=True,
        duration=300.0,
    )
    _drive(sim, {0: [2, 0], 1: [1]})
    t_block = 16.84 * 22.0 / 20.0
    cycle = 25.1 + 1.01
    assert sim.recoveries[0] == 4 and sim.aborted[0] == 1
    t_abandon = t_block + 4 * cycle
    back = [t for t, i, v in sim.visit_log if i == 0 and v == 0 and t > 0]
    # from the rest point 16.84 m along the leg: reversal (pi s), 16.84 m back
    tt = 16.84 / 1.0 + 1.0 / 0.5
    assert back == pytest.approx([t_abandon + math.pi + tt], abs=1e-6)


def test_recovery_brings_the_robot_back_where_it_stopped():
    """failure_recovery_time = 10: robot 1 comes back at t = 13 at its rest point 2.5 m from 2 with
    unknown beliefs, decides, and reaches 1 (7.5 m: 7.5 + 2 s) at t = 22.5."""
    sim = _line(failures=[(3.0, 1)], failure_recovery_time=10.0, duration=40.0)
    _drive(sim, {0: [1, 0, 1], 1: [1, 1]})
    assert sim.failure_log == [(3.0, 1, "fail"), (13.0, 1, "recover")]
    assert (22.5, 1, 1) in sim.visit_log
    assert sim.alive == [True, True] and sim.robots_remaining() == 2


def test_revived_robot_forgets_its_beliefs():
    sim = _line(failures=[(3.0, 1)], failure_recovery_time=10.0, duration=14.0)
    seen = {}

    def trace(s):
        seen.setdefault(s.alive[1], s.beliefs[1].copy())
        if s.now >= 13.0:
            seen["after"] = s.beliefs[1].copy()

    _drive(sim, {0: [1, 0], 1: [1, 0]}, trace)
    assert seen[False][2] != 0  # it measured its start vertex at t = 0
    assert not seen["after"].any()


def _office(seed, **kw):
    g = resolve_map("office")
    cfg = PatrolConfig(map="office", n_robots=6, duration=900.0, noise=0.1, **kw)
    sim = PatrolSim(g, cfg.world, tuple(range(6)), (3,))
    sim.reset(np.random.default_rng(seed))
    pol = np.random.default_rng(seed + 100)
    log = []
    while not sim.done:
        for i in list(sim.pending):
            nb = g.neighbors[sim.vertex[i]] if sim.rest[i] is None else []
            choices = list(nb) or [v for v in range(g.n_vertices) if v != sim.vertex[i]]
            sim.decide(i, int(pol.choice(choices)))
        sim.advance()
        log.append((sim.now, [sim.position(i) for i in range(6)], list(sim.alive)))
    return sim, log


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
def test_random_failures_are_deterministic_per_seed(fidelity):
    kw = dict(fidelity=fidelity, failure_rate=3.0, failure_recovery_time=60.0)
    a, _ = _office(1, **kw)
    b, _ = _office(1, **kw)
    c, _ = _office(2, **kw)
    assert a.failure_log == b.failure_log and a.summary() == b.summary()
    assert a.failure_log != c.failure_log
    assert a.robot_failures > 0


def test_the_failure_stream_changes_no_other_draw():
    """Lifetimes far beyond the episode (rate 1e-6 per hour): the failure stream is spawned
    and drawn, and every other figure equals the run without failures (stalls drawn too)."""
    kw = dict(fidelity="ros", stall_probability=0.5)
    off, _ = _office(4, **kw)
    on, _ = _office(4, failure_rate=1e-6, **kw)
    assert on.robot_failures == 0 and on.summary() == off.summary()


@settings(max_examples=12, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.0, 900.0), st.integers(0, 5)), min_size=1, max_size=4),
    st.sampled_from(["stop", "vanish"]),
    st.sampled_from([None, 45.0]),
    st.sampled_from(["graph", "ros"]),
)
def test_a_failed_robot_never_visits_exchanges_or_moves(schedule, mode, rec, fidelity):
    sim, log = _office(
        0, failures=schedule, failure_mode=mode, failure_recovery_time=rec, fidelity=fidelity
    )
    # the failure intervals of each robot from the log
    down: dict[int, list[list[float]]] = {i: [] for i in range(6)}
    for t, i, what in sim.failure_log:
        if what == "fail":
            down[i].append([t, math.inf])
        else:
            down[i][-1][1] = t

    def failed(i, t):
        return any(a < t < b for a, b in down[i])

    assert not any(failed(i, t) for t, i, _ in sim.visit_log)
    assert not any(failed(i, t) or failed(j, t) for t, i, j in sim.exchange_log)
    for i in range(6):
        for a, b in down[i]:
            ps = [p[i] for t, p, _ in log if a <= t < b]
            assert all(p == pytest.approx(ps[0], abs=1e-9) for p in ps)
    for t, _, alive in log:
        n_down = sum(failed(i, t) or any(a == t for a, _ in down[i]) for i in range(6))
        assert sum(alive) == 6 - n_down
    assert sim.robot_failures == sum(1 for e in sim.failure_log if e[2] == "fail")
    assert sim.metrics()["robots_remaining"] == sum(sim.alive)


def test_config_validates_and_round_trips():
    cfg = PatrolConfig(failures=[[5, 1], [2.5, 0]], failure_rate=0.5, failure_recovery_time=30)
    assert cfg.failures == ((2.5, 0), (5.0, 1))
    assert PatrolConfig.from_json(cfg.to_json()) == cfg
    old = cfg.to_dict()
    for k in ("failures", "failure_rate", "failure_mode", "failure_recovery_time"):
        old.pop(k)
    assert PatrolConfig.from_dict(old) == PatrolConfig()
    bad = [
        ({"failures": [(1.0, 8)]}, "failures[0][1]"),
        ({"failures": [(-1.0, 0)]}, "failures[0][0]"),
        ({"failures": [(math.inf, 0)]}, "failures[0][0]"),
        ({"failures": [(1.0,)]}, "failures[0]"),
        ({"failures": "01"}, "failures"),
        ({"failure_rate": -1.0}, "failure_rate"),
        ({"failure_mode": "melt"}, "failure_mode"),
        ({"failure_recovery_time": 0.0}, "failure_recovery_time"),
    ]
    for kw, name in bad:
        with pytest.raises(ConfigError, match="PatrolConfig." + re.escape(name) + " = "):
            PatrolConfig(**kw)


def test_failure_lifetimes_do_not_depend_on_the_loss_processes_or_stalls():
    """Each mechanism has its own named stream (sim/streams.py): with exchange and message
    loss and stalls on, every robot fails at the same instants as without them."""
    base = dict(fidelity="ros", failure_rate=6.0)
    plain, _ = _office(5, **base)
    lossy, _ = _office(5, exchange_loss=0.5, message_loss=0.5, stall_probability=0.5, **base)
    fails = [(t, i) for t, i, what in plain.failure_log if what == "fail"]
    assert fails and fails == [(t, i) for t, i, what in lossy.failure_log if what == "fail"]
    assert lossy.exchanges_lost > 0
