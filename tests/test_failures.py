"""Robot failures (sim/failures.py; docs/model.md, "Robot failures"): known answers computed by
hand on tiny graphs, determinism, independence of the other draws, and invariants."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.maps import resolve_map
from patrol_env.sim.core import PatrolSim
from tests.helpers import line_graph

EXACT = dict(start_jitter=0.0, decision_delay=0.0, interference_mode="none", anomalies=(0,))


def _sim(graph, seed=0, **kw):
    cfg = PatrolConfig(**{**EXACT, **kw})
    sim = PatrolSim(graph, cfg, cfg.start_vertices, cfg.anomalies)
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
    assert [(t, i, v) for t, i, v in sim.visit_log if t > 0] == pytest.approx(
        [(12.0, 0, 1), (24.0, 0, 2), (36.0 + math.pi, 0, 1)]
    )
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


def _block_case(mode, **kw):
    sim = _line(
        failures=[(3.0, 1)],
        failure_mode=mode,
        blocking="yield",
        blocking_clearance=0.66,
        recovery=False,
        duration=60.0,
        **kw,
    )
    _drive(sim, {0: [2], 1: [1]})
    return sim


def test_stopped_robot_blocks_any_id_vanished_does_not():
    """Robot 0 heads 0 -> 2 (20 m in 22 s); robot 1 halts at x = 17.5.  "stop": robot 0 (the
    lower id) stops 0.66 m short of it, at x = 16.84, t = 16.84 * 22 / 20, and stays there;
    "vanish": it arrives at 2 at t = 22."""
    stop = _block_case("stop")
    assert stop.blocked_by == [1, -1]
    assert stop.block_since[0] == pytest.approx(16.84 * 22.0 / 20.0, abs=1e-9)
    assert stop.position(0) == pytest.approx((16.84, 0.0), abs=1e-9)
    assert stop.visit_count.tolist() == [1, 0, 1]
    gone = _block_case("vanish")
    assert gone.blocked_by == [-1, -1]
    assert (22.0, 0, 2) in gone.visit_log
    assert gone.visit_count.tolist() == [1, 0, 2]


def test_blocked_by_a_stopped_robot_recovers_then_backs_away():
    """With recovery, robot 0 blocked by the halted robot 1 runs move_base's recovery cycle
    (abort after 5 * 5 + 2 * 0.05 s, back up 1.01 s, resend) until the resends are used up,
    abandons the leg and, heading back to 0, is not held by the robot behind it."""
    sim = _line(
        failures=[(3.0, 1)],
        blocking="yield",
        blocking_clearance=0.66,
        recovery=True,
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
    """recovery_time = 10: robot 1 comes back at t = 13 at its rest point 2.5 m from 2 with
    unknown beliefs, decides, and reaches 1 (7.5 m: 7.5 + 2 s) at t = 22.5."""
    sim = _line(failures=[(3.0, 1)], recovery_time=10.0, duration=40.0)
    _drive(sim, {0: [1, 0, 1], 1: [1, 1]})
    assert sim.failure_log == [(3.0, 1, "fail"), (13.0, 1, "recover")]
    assert (22.5, 1, 1) in sim.visit_log
    assert sim.alive == [True, True] and sim.robots_remaining() == 2


def test_revived_robot_forgets_its_beliefs():
    sim = _line(failures=[(3.0, 1)], recovery_time=10.0, duration=14.0)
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
    sim = PatrolSim(g, cfg, tuple(range(6)), (3,))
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
    kw = dict(fidelity=fidelity, failure_rate=3.0, recovery_time=60.0)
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
        0, failures=schedule, failure_mode=mode, recovery_time=rec, fidelity=fidelity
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
    cfg = PatrolConfig(failures=[[5, 1], [2.5, 0]], failure_rate=0.5, recovery_time=30)
    assert cfg.failures == ((2.5, 0), (5.0, 1))
    assert PatrolConfig.from_json(cfg.to_json()) == cfg
    old = cfg.to_dict()
    for k in ("failures", "failure_rate", "failure_mode", "recovery_time"):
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
        ({"recovery_time": 0.0}, "recovery_time"),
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
