"""Robot motion: travel time, turns, motion plans, and exact contact detection between plans.

A robot's *plan* is a list of linear pieces ``(t0, t1, x0, y0, vx, vy)``: on ``[t0, t1]`` the robot
is at ``(x0 + vx (t - t0), y0 + vy (t - t0))``.  A dwell at a vertex is a piece with zero
velocity.  A travel of path length ``L`` takes ``travel_time(L)`` (trapezoidal speed profile from
rest to rest, docs/model.md, Motion) and the position is interpolated linearly *in time* along the path: the
robot covers arc length at the constant rate ``L / T``.  Along an edge of length ``c`` (which may
exceed the Euclidean distance of its end points: a curved corridor) the robot moves on the
straight segment between the two vertex positions, at the point a fraction ``s / c`` of the way.
This keeps every piece linear, so two plans are in range exactly where a quadratic is <= 0:
:func:`first_contact` finds the earliest such time in closed form, with no sampling step, so no
contact is missed and none is invented whatever the speeds.
"""

from __future__ import annotations

import math

Piece = tuple[float, float, float, float, float, float]  # t0, t1, x0, y0, vx, vy

INF = math.inf


def travel_time(length: float, speed: float, accel: float) -> float:
    """Rest-to-rest time over ``length`` metres: ``L/v + v/a`` if ``L >= v^2/a``, else ``2 sqrt(L/a)``."""
    if length <= 0.0:
        return 0.0
    if length >= speed * speed / accel:
        return length / speed + speed / accel
    return 2.0 * math.sqrt(length / accel)


def turn_time(angle: float, rate: float, accel: float) -> float:
    """Seconds to turn by ``angle`` rad at most ``rate`` rad/s from rest to rest.

    ``accel`` > 0 is the angular acceleration limit: the triangle/trapezoid profile of
    :func:`travel_time` on the angle (``angle/rate + rate/accel`` when ``angle >= rate^2/accel``,
    else ``2 sqrt(angle/accel)``); ``accel`` = 0 means no limit (``angle / rate``).
    """
    if accel <= 0.0:
        return angle / rate
    return travel_time(angle, rate, accel)


def speed_at(tau: float, length: float, duration: float, speed: float, accel: float) -> float:
    """True speed, ``tau`` s into a rest-to-rest trapezoid of ``length`` m and ``duration`` s.

    The profile accelerates at ``accel`` to its peak (``speed``, or ``sqrt(accel L)`` for a
    triangle), cruises, and decelerates at ``accel`` to rest at ``duration``.
    """
    if length <= 0.0 or tau <= 0.0 or tau >= duration:
        return 0.0
    peak = min(speed, math.sqrt(accel * length))
    return min(accel * tau, peak, accel * (duration - tau))


def arc_plan(
    arcs: list[tuple[float, float, float, float]], xys: list[tuple[float, float]], cum: list[float]
) -> list[Piece]:
    """Linear pieces of a leg given as *arc pieces* ``(t0, t1, s0, s1)``.

    On ``[t0, t1]`` the robot covers path length ``s0 -> s1`` at a constant rate (``s0 == s1``
    is a stop); ``xys``/``cum`` are the path's points and their cumulative lengths.  Each arc
    piece is split where it passes a path point, so every piece is linear in time.
    """
    out: list[Piece] = []
    for t0, t1, s0, s1 in arcs:
        if t1 <= t0:
            continue
        if s1 <= s0:
            x, y = point_at(xys, cum, s0)
            out.append((t0, t1, x, y, 0.0, 0.0))
            continue
        rate = (t1 - t0) / (s1 - s0)
        marks = [s0] + [c for c in cum if s0 < c < s1] + [s1]
        xa, ya = point_at(xys, cum, s0)
        ta = t0
        for e in marks[1:]:
            tb = t1 if e >= s1 else t0 + (e - s0) * rate
            xb, yb = point_at(xys, cum, e)
            if tb > ta:
                out.append((ta, tb, xa, ya, (xb - xa) / (tb - ta), (yb - ya) / (tb - ta)))
            ta, xa, ya = tb, xb, yb
    return out


def point_at(xys: list[tuple[float, float]], cum: list[float], s: float) -> tuple[float, float]:
    """The point at path length ``s`` of the path ``xys``/``cum`` (clamped to its ends)."""
    last = len(cum) - 1
    k = 0
    while k < last - 1 and cum[k + 1] < s:
        k += 1
    c0, c1 = cum[k], cum[k + 1]
    (x0, y0), (x1, y1) = xys[k], xys[k + 1]
    f = 0.0 if c1 <= c0 else min(1.0, max(0.0, (s - c0) / (c1 - c0)))
    return x0 + f * (x1 - x0), y0 + f * (y1 - y0)


def arc_time(arcs: list[tuple[float, float, float, float]], s: float) -> float:
    """The first time the arc pieces reach path length ``s`` (the last time if never)."""
    for t0, t1, s0, s1 in arcs:
        if s1 > s0 and s0 <= s <= s1:
            return t0 + (t1 - t0) * (s - s0) / (s1 - s0)
    return arcs[-1][1]


def arc_at(arcs: list[tuple[float, float, float, float]], t: float) -> float:
    """Path length covered at time ``t`` by the arc pieces (0 before, all after)."""
    if not arcs or t <= arcs[0][0]:
        return arcs[0][2] if arcs else 0.0
    for t0, t1, s0, s1 in arcs:
        if t <= t1:
            return s0 + (s1 - s0) * ((t - t0) / (t1 - t0) if t1 > t0 else 1.0)
    return arcs[-1][3]


def turn_angle(
    prev_xy: tuple[float, float] | None, cur_xy: tuple[float, float], next_xy: tuple[float, float]
) -> float:
    """Absolute heading change in [0, pi] at ``cur`` between the arrival and departure edges.

    ``prev_xy`` None (first departure from the start vertex) means no turn.  A reversal onto the
    edge the robot came by is a turn of pi.
    """
    if prev_xy is None:
        return 0.0
    ax, ay = cur_xy[0] - prev_xy[0], cur_xy[1] - prev_xy[1]
    bx, by = next_xy[0] - cur_xy[0], next_xy[1] - cur_xy[1]
    if (ax == 0.0 and ay == 0.0) or (bx == 0.0 and by == 0.0):
        return 0.0
    d = math.atan2(by, bx) - math.atan2(ay, ax)
    d = (d + math.pi) % (2.0 * math.pi) - math.pi
    return abs(d) if d != -math.pi else math.pi


def path_pieces(
    t_dep: float, duration: float, xys: list[tuple[float, float]], cum: list[float]
) -> tuple[list[Piece], list[float]]:
    """Linear pieces of a travel departing at ``t_dep`` along vertex positions ``xys``.

    ``cum[k]`` is the path length from the first vertex to vertex ``k`` (cum[0] = 0, cum[-1] = L).
    Returns the pieces and the time each vertex of the path is reached.
    """
    total = cum[-1]
    times = [t_dep + duration * (c / total) for c in cum] if total > 0 else [t_dep] * len(cum)
    times[-1] = t_dep + duration
    pieces: list[Piece] = []
    for k in range(1, len(xys)):
        t0, t1 = times[k - 1], times[k]
        (x0, y0), (x1, y1) = xys[k - 1], xys[k]
        dt = t1 - t0
        if dt > 0.0:
            pieces.append((t0, t1, x0, y0, (x1 - x0) / dt, (y1 - y0) / dt))
    return pieces, times


def position(plan: list[Piece], t: float) -> tuple[float, float]:
    """Position on ``plan`` at time ``t`` (clamped to the plan's first and last piece)."""
    for p in plan:
        if t <= p[1]:
            dt = max(0.0, t - p[0])
            return p[2] + p[4] * dt, p[3] + p[5] * dt
    p = plan[-1]
    dt = p[1] - p[0]
    return p[2] + p[4] * dt, p[3] + p[5] * dt


def bbox(plan: list[Piece]) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) of every position the plan passes through."""
    xs: list[float] = []
    ys: list[float] = []
    for t0, t1, x0, y0, vx, vy in plan:
        dt = (t1 - t0) if t1 < INF else 0.0
        xs += (x0, x0 + vx * dt)
        ys += (y0, y0 + vy * dt)
    return min(xs), max(xs), min(ys), max(ys)


def first_contact(
    pa: list[Piece], pb: list[Piece], lo: float, hi: float, r2: float, moving_only: bool = False
) -> float | None:
    """Earliest t in [lo, hi] with |pa(t) - pb(t)|^2 <= r2, or None.

    With ``moving_only`` only the instants where robot A is travelling (non-zero velocity piece)
    count.  Exact: on each overlap of two linear pieces the squared distance is a quadratic in t
    and its first root is computed in closed form (no sampling).
    """
    na, nb = len(pa), len(pb)
    ia = ib = 0
    while ia < na and pa[ia][1] < lo:
        ia += 1
    while ib < nb and pb[ib][1] < lo:
        ib += 1
    if ia >= na or ib >= nb:
        return None
    a0, a1, ax, ay, avx, avy = pa[ia]
    b0, b1, bx, by, bvx, bvy = pb[ib]
    sqrt = math.sqrt
    while True:
        s = a0 if a0 > b0 else b0
        if s < lo:
            s = lo
        e = a1 if a1 < b1 else b1
        if e > hi:
            e = hi
        if s <= e and (not moving_only or avx != 0.0 or avy != 0.0):
            dx = (ax + avx * (s - a0)) - (bx + bvx * (s - b0))
            dy = (ay + avy * (s - a0)) - (by + bvy * (s - b0))
            c = dx * dx + dy * dy - r2
            if c <= 0.0:
                return s
            dvx = avx - bvx
            dvy = avy - bvy
            qa = dvx * dvx + dvy * dvy
            qb = dx * dvx + dy * dvy
            if qa > 0.0 and qb < 0.0:
                disc = qb * qb - qa * c
                if disc >= 0.0:
                    tau = c / (-qb + sqrt(disc))  # first root, no cancellation
                    if s + tau <= e:
                        return s + tau
        if e >= hi:
            return None
        if a1 <= b1:
            ia += 1
            if ia >= na:
                return None
            a0, a1, ax, ay, avx, avy = pa[ia]
        else:
            ib += 1
            if ib >= nb:
                return None
            b0, b1, bx, by, bvx, bvy = pb[ib]


def first_exit(
    plan: list[Piece], x: float, y: float, lo: float, hi: float, r2: float
) -> float | None:
    """Earliest t in [lo, hi] from which the plan is farther than ``sqrt(r2)`` from (x, y)
    (the instant the distance reaches the radius on the way out), or None.  Closed form: the
    larger root of the squared-distance quadratic on each piece."""
    for t0, t1, x0, y0, vx, vy in plan:
        if t1 < lo:
            continue
        s = t0 if t0 > lo else lo
        e = t1 if t1 < hi else hi
        if s > e:
            break
        dx = x0 + vx * (s - t0) - x
        dy = y0 + vy * (s - t0) - y
        c = dx * dx + dy * dy - r2
        if c > 0.0:
            return s
        qa = vx * vx + vy * vy
        if qa > 0.0:
            qb = dx * vx + dy * vy
            tau = (-qb + math.sqrt(max(0.0, qb * qb - qa * c))) / qa
            if s + tau < e:
                return s + tau
        if e >= hi:
            break
    return None


def first_apart(pa: list[Piece], pb: list[Piece], lo: float, hi: float, r2: float) -> float | None:
    """Earliest t in [lo, hi] from which two plans are farther apart than ``sqrt(r2)`` (the
    instant their distance reaches the radius on the way out, or ``lo`` when they are already
    farther), or None.  Closed form like :func:`first_exit`, on the relative motion of each
    overlap of two linear pieces (the larger root of the squared-distance quadratic)."""
    na, nb = len(pa), len(pb)
    ia = ib = 0
    while ia < na and pa[ia][1] < lo:
        ia += 1
    while ib < nb and pb[ib][1] < lo:
        ib += 1
    if ia >= na or ib >= nb:
        return None
    a0, a1, ax, ay, avx, avy = pa[ia]
    b0, b1, bx, by, bvx, bvy = pb[ib]
    while True:
        s = a0 if a0 > b0 else b0
        if s < lo:
            s = lo
        e = a1 if a1 < b1 else b1
        if e > hi:
            e = hi
        if s <= e:
            dx = (ax + avx * (s - a0)) - (bx + bvx * (s - b0))
            dy = (ay + avy * (s - a0)) - (by + bvy * (s - b0))
            c = dx * dx + dy * dy - r2
            if c > 0.0:
                return s
            dvx = avx - bvx
            dvy = avy - bvy
            qa = dvx * dvx + dvy * dvy
            if qa > 0.0:
                qb = dx * dvx + dy * dvy
                tau = (-qb + math.sqrt(max(0.0, qb * qb - qa * c))) / qa
                if s + tau < e:
                    return s + tau
        if e >= hi:
            return None
        if a1 <= b1:
            ia += 1
            if ia >= na:
                return None
            a0, a1, ax, ay, avx, avy = pa[ia]
        else:
            ib += 1
            if ib >= nb:
                return None
            b0, b1, bx, by, bvx, bvy = pb[ib]


def first_approach(plan: list, x: float, y: float, lo: float, hi: float, r2: float):
    """Earliest t in [lo, hi] at which ``plan``, moving, is within ``sqrt(r2)`` of the point
    (x, y) and not moving away from it, or None.  Outside the radius it is the first contact;
    inside it (up to rounding), a piece that gets closer blocks at its start and one that moves
    away is followed until it is out, from where the first contact is searched."""
    r2_out = r2 * (1.0 + 1e-9)
    stop = [(lo, INF, x, y, 0.0, 0.0)]
    for p in plan:
        t0, t1, x0, y0, vx, vy = p
        if t1 < lo:
            continue
        s = t0 if t0 > lo else lo
        if s > hi:
            return None
        dx = x0 + vx * (s - t0) - x
        dy = y0 + vy * (s - t0) - y
        if dx * dx + dy * dy > r2_out:  # outside: the ordinary first contact from here
            return first_contact(plan, stop, s, hi, r2, moving_only=True)
        if vx != 0.0 or vy != 0.0:
            if dx * vx + dy * vy < 0.0:  # getting closer
                return s
            te = first_exit([p], x, y, s, t1 if t1 < hi else hi, r2_out)
            if te is not None:
                return first_contact(plan, stop, te, hi, r2, moving_only=True)
    return None


def insert_pause(plan: list[Piece], t: float, pause: float) -> list[Piece]:
    """The plan with a stop of ``pause`` seconds inserted at ``t`` (everything after shifts)."""
    out: list[Piece] = []
    inserted = False
    for p in plan:
        t0, t1, x0, y0, vx, vy = p
        if t1 <= t:
            out.append(p)
        elif t0 >= t:
            if not inserted:
                out.append((t, t + pause, x0 + vx * (t - t0), y0 + vy * (t - t0), 0.0, 0.0))
                inserted = True
            out.append((t0 + pause, t1 + pause, x0, y0, vx, vy))
        else:  # t inside this piece: split it
            xt, yt = x0 + vx * (t - t0), y0 + vy * (t - t0)
            out.append((t0, t, x0, y0, vx, vy))
            out.append((t, t + pause, xt, yt, 0.0, 0.0))
            out.append((t + pause, t1 + pause, xt, yt, vx, vy))
            inserted = True
    return out
