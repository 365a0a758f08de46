"""Motion model and exact contact detection (docs/model.md, Motion and Belief exchange)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrol_env.sim.motion import (
    first_contact,
    insert_pause,
    path_pieces,
    position,
    travel_time,
    turn_angle,
)


def test_travel_time_long_leg():
    """L >= v^2/a: L/v + v/a (10 m at 1 m/s, 0.5 m/s^2 -> 12 s)."""
    assert travel_time(10.0, 1.0, 0.5) == 12.0


def test_travel_time_short_leg():
    """L < v^2/a: 2 sqrt(L/a) (1 m at 1 m/s, 0.5 m/s^2 -> 2 sqrt 2 s)."""
    assert abs(travel_time(1.0, 1.0, 0.5) - 2 * math.sqrt(2.0)) < 1e-12


def test_travel_time_continuous_at_threshold():
    """Both branches agree at L = v^2/a."""
    v, a = 1.3, 0.7
    L = v * v / a
    assert abs(travel_time(L, v, a) - 2 * math.sqrt(L / a)) < 1e-12


def test_turn_angles():
    """Straight on is 0, a right angle pi/2, a reversal pi, the first departure 0."""
    assert turn_angle((0, 0), (1, 0), (2, 0)) == 0.0
    assert abs(turn_angle((0, 0), (1, 0), (1, 1)) - math.pi / 2) < 1e-12
    assert abs(turn_angle((0, 0), (1, 0), (0, 0)) - math.pi) < 1e-12
    assert turn_angle(None, (1, 0), (0, 0)) == 0.0


def test_path_pieces_linear_in_time():
    """Along a two-edge path the position is linear in time in arc length (cost) units."""
    xys = [(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)]
    cum = [0.0, 3.0, 7.0]
    pieces, times = path_pieces(1.0, 14.0, xys, cum)
    assert times == [1.0, 1.0 + 6.0, 15.0]
    assert position(pieces, 4.0) == (1.5, 0.0)
    x, y = position(pieces, 11.0)
    assert abs(x - 3.0) < 1e-12 and abs(y - 2.0) < 1e-12


def _stationary(x, y, t0=0.0, t1=100.0):
    return [(t0, t1, x, y, 0.0, 0.0)]


def test_first_contact_closed_form():
    """A robot at 1 m/s toward a stationary one 20 m away is in 5 m range at t = 15."""
    a = [(0.0, 100.0, 0.0, 0.0, 1.0, 0.0)]
    b = _stationary(20.0, 0.0)
    assert abs(first_contact(a, b, 0.0, 100.0, 25.0) - 15.0) < 1e-12
    assert first_contact(a, b, 0.0, 14.9, 25.0) is None
    assert first_contact(a, b, 16.0, 100.0, 25.0) == 16.0  # already in range at lo


def test_first_contact_tangent_counts():
    """A pass at exactly the range is a contact (distance <= range)."""
    a = [(0.0, 10.0, -5.0, 5.0, 1.0, 0.0)]
    b = _stationary(0.0, 0.0)
    assert abs(first_contact(a, b, 0.0, 10.0, 25.0) - 5.0) < 1e-9


def test_first_contact_moving_only():
    """With moving_only, robot A's dwell pieces never count."""
    a = [(0.0, 5.0, 0.0, 0.0, 0.0, 0.0), (5.0, 10.0, 0.0, 0.0, 1.0, 0.0)]
    b = _stationary(1.0, 0.0)
    assert first_contact(a, b, 0.0, 10.0, 4.0) == 0.0
    assert first_contact(a, b, 0.0, 10.0, 4.0, moving_only=True) == 5.0


def test_insert_pause_shifts_the_rest():
    """A pause at t splits the moving piece and delays everything after by the pause."""
    plan = [(0.0, 10.0, 0.0, 0.0, 1.0, 0.0), (10.0, math.inf, 10.0, 0.0, 0.0, 0.0)]
    out = insert_pause(plan, 4.0, 0.5)
    assert position(out, 4.25) == (4.0, 0.0)
    assert position(out, 10.5) == (10.0, 0.0)
    assert abs(position(out, 6.5)[0] - 6.0) < 1e-12


def _random_plan(rng, t_end, n_pieces):
    cuts = np.sort(rng.uniform(0, t_end, n_pieces - 1))
    ts = np.concatenate([[0.0], cuts, [t_end]])
    x, y = rng.uniform(-20, 20, 2)
    plan = []
    for t0, t1 in zip(ts[:-1], ts[1:]):
        speed = rng.choice([0.0, rng.uniform(0.1, 12.0)])
        ang = rng.uniform(0, 2 * math.pi)
        vx, vy = speed * math.cos(ang), speed * math.sin(ang)
        plan.append((float(t0), float(t1), float(x), float(y), float(vx), float(vy)))
        x, y = x + vx * (t1 - t0), y + vy * (t1 - t0)
    return plan


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.integers(1, 6), st.floats(0.5, 8.0))
@pytest.mark.slow
def test_exact_contact_matches_brute_force(seed, na, nb, r):
    """Against a 1 ms sampled reference: no sampled contact is missed, none is invented."""
    rng = np.random.default_rng(seed)
    t_end = 20.0
    a, b = _random_plan(rng, t_end, na), _random_plan(rng, t_end, nb)
    tc = first_contact(a, b, 0.0, t_end, r * r)
    ts = np.linspace(0.0, t_end, 20001)
    pa = np.array([position(a, t) for t in ts])
    pb = np.array([position(b, t) for t in ts])
    d = np.hypot(*(pa - pb).T)
    inside = np.flatnonzero(d <= r - 1e-9)
    if inside.size:
        assert tc is not None and tc <= ts[inside[0]] + 1e-9
    if tc is not None:
        xa, ya = position(a, tc)
        xb, yb = position(b, tc)
        assert math.hypot(xa - xb, ya - yb) <= r + 1e-6
        before = ts < tc - 1e-6
        assert np.all(d[before] > r - 1e-6)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.3, 10.0), st.floats(1.0, 6.0))
@pytest.mark.slow
def test_env_contacts_match_brute_force_on_random_graphs(seed, speed, comm_range):
    """On random geometric graphs, the env's first exchange of each pair matches sampling."""
    import patrol_env
    from patrol_env.maps import builtin_map

    g = builtin_map("random_geometric", n=12, seed=seed % 50, size=25.0)
    rng = np.random.default_rng(seed)
    n = 3
    starts = tuple(int(v) for v in rng.choice(g.n_vertices, n, replace=False))
    env = patrol_env.make(
        g,
        n_robots=n,
        start_vertices=starts,
        speed=speed,
        accel=2.0,
        comm_range=comm_range,
        comm_timeout=1e6,
        interference_mode="none",
        action_mode="any",
        duration=200.0,
    )
    env.reset(seed=seed)
    sim = env.unwrapped.sim
    goals = {
        i: int(rng.choice([v for v in range(g.n_vertices) if v != starts[i]])) for i in range(n)
    }
    env.unwrapped.apply_goals(goals)
    plans = [list(p) for p in sim.plan]
    ends = list(sim.arrival)
    sim.advance()  # runs to the first arrival: the exchanges before it are in the log
    t_stop = sim.now
    logged = {(i, j): t for t, i, j in sim.exchange_log}
    ts = np.linspace(0.0, t_stop, 4001)
    for i in range(n):
        for j in range(i + 1, n):
            hi = min(ends[i], ends[j], t_stop)
            d = np.array([math.dist(position(plans[i], t), position(plans[j], t)) for t in ts])
            inside = np.flatnonzero((d <= comm_range - 1e-9) & (ts <= hi))
            if inside.size:
                assert (i, j) in logged and logged[(i, j)] <= ts[inside[0]] + 1e-9
            if (i, j) in logged:
                tc = logged[(i, j)]
                assert (
                    math.dist(position(plans[i], tc), position(plans[j], tc)) <= comm_range + 1e-6
                )
