"""Exact contact search between robot pairs, and the interference pause (a mixin of PatrolSim).

For each pair the first belief exchange (distance <= ``comm_range`` after the pair's timeout) and
the first interference (distance <= ``interference_distance`` while the higher-id robot moves,
after its cooldown) are searched in closed form on ``[now, min(T_i, T_j)]`` with
:func:`~patrol_env.sim.motion.first_contact`.  A pair is searched again whenever one of its plans
changes; pending events of the pair are invalidated by a version number.
"""

from __future__ import annotations

from patrol_env.sim.events import ABORT, ARRIVE, BLOCK, EXCH, INTF, PASS, UNBLOCK
from patrol_env.sim.motion import (
    INF,
    arc_at,
    arc_plan,
    arc_time,
    first_contact,
    first_exit,
    insert_pause,
    point_at,
    position,
    speed_at,
    travel_time,
)


class ContactSearch:
    """Pair search, refresh of changed plans, interference pauses (state lives on PatrolSim)."""

    def _search_pair(self, i: int, j: int) -> None:
        """(Re)search the first exchange and interference of pair i < j from now on.

        Pending events of the pair are invalidated (version bump).  A pair whose plans' bounding
        boxes are farther apart than both ranges cannot meet before either robot re-plans, so it
        is skipped after the bump (and the bump itself is skipped when nothing is pending).
        """
        cfg = self.cfg
        if self.blocked_by[j] == i:
            self._schedule_unblock(j)
        bi, bj = self.boxes[i], self.boxes[j]
        gap = max(bi[0] - bj[1], bj[0] - bi[1], bi[2] - bj[3], bj[2] - bi[3])
        pending = self._pair_pending[i]
        if gap > self._reach:
            if pending[j]:
                self.pair_version[i][j] += 1
                pending[j] = 0
            return
        pv = self.pair_version[i][j] + 1
        self.pair_version[i][j] = pv
        pending[j] = 0
        now = self.now
        hi = min(self.arrival[i], self.arrival[j], cfg.duration)
        if hi < now:
            return
        if gap <= cfg.comm_range:
            lo = max(now, self.last_exchange[i][j] + cfg.comm_timeout)
            if lo <= hi:
                tc = first_contact(self.plan[i], self.plan[j], lo, hi, self.r2)
                if tc is not None:
                    self._push(tc, EXCH, i, j, pv)
                    pending[j] += 1
        lo_block = now
        if cfg.interference and gap <= cfg.interference_distance:
            lo = max(now, self.last_pause[j] + cfg.interference_cooldown)
            if lo <= hi:
                tc = first_contact(self.plan[j], self.plan[i], lo, hi, self.d2, moving_only=True)
                if tc is not None:
                    self._push(tc, INTF, j, i, pv)
                    pending[j] += 1
                if lo == now and self._block_within_intf:
                    # the first moving contact within the clearance is no earlier than the
                    # first within the (larger) interference distance
                    lo_block = INF if tc is None else tc
        if self._blocking and gap <= cfg.blocking_clearance and self.blocked_by[j] < 0 \
                and lo_block <= hi:
            tc = first_contact(self.plan[j], self.plan[i], lo_block, hi, self._c2,
                               moving_only=True)
            if tc is not None:
                self._push(tc, BLOCK, j, i, pv)
                pending[j] += 1

    def _refresh(self) -> None:
        """Search again every pair that involves a robot whose plan changed."""
        dirty = self._dirty
        if not dirty:
            return
        n = self.n
        search = self._search_pair
        if len(dirty) == 1:
            d = dirty.pop()
            for k in range(d):
                search(k, d)
            for k in range(d + 1, n):
                search(d, k)
            return
        pairs = sorted({(min(d, k), max(d, k)) for d in dirty for k in range(n) if k != d})
        for i, j in pairs:
            search(i, j)
        dirty.clear()

    def _pause(self, h: int, t: float) -> None:
        """Interference ("pause"): robot h stops for ``interference_pause`` seconds at time t."""
        if t >= self.arrival[h] or t < self.depart[h]:
            return
        pause = self.cfg.interference_pause
        self.plan[h] = insert_pause(self.plan[h], t, pause)
        self.leg_arcs[h] = _arc_pause(self.leg_arcs[h], t, pause)
        self.arrival[h] += pause
        self._replanned(h, t, self.leg_end[h], ARRIVE)

    def _ros_stop(self, h: int, t: float) -> None:
        """Interference ("ros", PatrolAgent::do_interference_behavior): robot h cancels its
        goal, decelerates to rest at ``accel``, waits ``interference_pause``, then re-accelerates
        toward the same goal from rest (a new trapezoid over the remaining path); after
        ``interference_resend_limit`` resends on this leg it abandons the leg instead (ABORT).

        The braking covers ``v^2 / (2 accel)`` of path in ``v / accel`` seconds (``v`` the true
        trapezoid speed at t), at a constant rate like every other piece of motion.
        """
        if t >= self.arrival[h] or t < self.depart[h]:
            return
        cfg = self.cfg
        arcs = self.leg_arcs[h]
        s = arc_at(arcs, t)
        t_s, s_s, seg_len, seg_t = self.seg[h]
        v = speed_at(t - t_s, seg_len, seg_t, cfg.speed, cfg.accel)
        end = self.leg_end[h]
        brake = min(v * v / (2.0 * cfg.accel), end - s)
        tb = v / cfg.accel
        kept = []  # the plan and arc pieces only need to cover [t, ...) from now on
        if tb > 0.0:
            kept.append((t, t + tb, s, s + brake))
        s_stop = s + brake
        t2 = t + tb + cfg.interference_pause
        if t2 > t + tb:
            kept.append((t + tb, t2, s_stop, s_stop))
        self.leg_stops[h] += 1
        if self.leg_stops[h] > cfg.interference_resend_limit:
            kind, reach = ABORT, s_stop
            self.arrival[h] = t2
        else:
            kind, reach = ARRIVE, end
            tt = travel_time(end - s_stop, cfg.speed, cfg.accel)
            if tt > 0.0:
                kept.append((t2, t2 + tt, s_stop, end))
            self.seg[h] = (t2, s_stop, end - s_stop, tt)
            self.arrival[h] = t2 + tt
        self.leg_arcs[h] = kept
        xys, cum = self.leg_xys[h], self.leg[h][1]
        plan = arc_plan(kept, xys, cum)
        plan.append((self.arrival[h], INF, *point_at(xys, cum, kept[-1][3]), 0.0, 0.0))
        self.plan[h] = plan
        self._replanned(h, t, reach, kind)

    def _replanned(self, h: int, t: float, reach: float, kind: int) -> None:
        """Book an interference of robot h at t and re-issue its pass events (path points in
        (arc now, ``reach``)) and its end event (ARRIVE or ABORT) for the new plan."""
        self.last_pause[h] = t
        self.interference[h] += 1
        self.version[h] += 1
        ver = self.version[h]
        verts, cum = self.leg[h]
        arcs = self.leg_arcs[h]
        s_now = arc_at(arcs, t)  # the arc pieces may start at t: earlier vertices are passed
        for k in range(1, len(verts) - 1):
            if s_now < cum[k] < reach or (kind == ABORT and cum[k] == reach > s_now):
                tk = arc_time(arcs, cum[k])
                if tk > t:
                    self._push(tk, PASS, h, verts[k], ver)
        self._push(self.arrival[h], kind, h, self.goal[h], ver)
        self._dirty.add(h)


class Blocking:
    """Robots as obstacles (``blocking="yield"``; a mixin of PatrolSim, state on PatrolSim).

    A moving robot h whose centre comes within ``blocking_clearance`` of a lower-id robot l
    (exact first contact, as for exchanges) stops where it is (``BLOCK``).  Its plan becomes a
    stop with no end; whenever l's plan is (re)searched against h, the first time l is farther
    than the clearance from h's stop is found in closed form (``first_exit``) and h resumes
    ``blocking_resume_delay`` later (``UNBLOCK``), re-planning the rest of its leg as a new
    trapezoid from rest.  Only lower ids block higher ids, so waits never form a cycle; a chain
    (k waits for h, which waits for l) unwinds through the same searches as h's plan changes.
    """

    def _block(self, h: int, l_: int, t: float) -> None:
        if t < self.depart[h] or t >= self.arrival[h]:
            return
        s = arc_at(self.leg_arcs[h], t)
        self.leg_arcs[h] = [(t, INF, s, s)]  # pieces from now on suffice
        self.plan[h] = [(t, INF, *position(self.plan[h], t), 0.0, 0.0)]
        self.arrival[h] = INF
        self.blocked_by[h] = l_
        self.blocks[h] += 1
        self.version[h] += 1
        self._dirty.add(h)

    def _schedule_unblock(self, h: int) -> None:
        """(Re)compute when blocked robot h may go on, from its blocker's current plan."""
        cfg = self.cfg
        l_ = self.blocked_by[h]
        x, y = self.plan[h][-1][2], self.plan[h][-1][3]
        hi = min(self.arrival[l_], cfg.duration)
        self.block_version[h] += 1
        # the stop is at the clearance (up to rounding): the blocker must get strictly farther
        r2 = self._c2 * (1.0 + 1e-9)
        te = first_exit(self.plan[l_], x, y, self.now, hi, r2) if hi >= self.now else None
        if te is not None:
            self._push(te + cfg.blocking_resume_delay, UNBLOCK, h, l_, self.block_version[h])

    def _unblock(self, h: int, t: float) -> None:
        cfg = self.cfg
        self.blocked_by[h] = -1
        arcs = self.leg_arcs[h]
        s = arcs[-1][2]
        if self.leg_stops[h] > cfg.interference_resend_limit:
            # blocked while stopping for an interference that abandons the leg: abandon now
            self.leg_arcs[h] = [(t, t, s, s)]
            self.arrival[h] = t
            self.version[h] += 1
            self._push(t, ABORT, h, self.goal[h], self.version[h])
            self._dirty.add(h)
            return
        end = self.leg_end[h]
        tt = travel_time(end - s, cfg.speed, cfg.accel)
        kept = [(t, t + tt, s, end)] if tt > 0.0 else [(t, t, s, s)]
        self.leg_arcs[h] = kept
        self.seg[h] = (t, s, end - s, tt)
        self.arrival[h] = t + tt
        xys, cum = self.leg_xys[h], self.leg[h][1]
        plan = arc_plan(kept, xys, cum)
        plan.append((self.arrival[h], INF, *point_at(xys, cum, end), 0.0, 0.0))
        self.plan[h] = plan
        self.version[h] += 1
        ver = self.version[h]
        verts = self.leg[h][0]
        for k in range(1, len(verts) - 1):
            if s < cum[k] < end:
                self._push(arc_time(kept, cum[k]), PASS, h, verts[k], ver)
        self._push(self.arrival[h], ARRIVE, h, self.goal[h], ver)
        self._dirty.add(h)


def _arc_pause(arcs: list[tuple[float, float, float, float]], t: float,
               pause: float) -> list[tuple[float, float, float, float]]:
    """Arc pieces with a stop of ``pause`` s inserted at t (everything after shifts)."""
    out = []
    inserted = False
    for p in arcs:
        t0, t1, s0, s1 = p
        if t1 <= t:
            out.append(p)
            continue
        if t0 >= t:
            if not inserted:
                out.append((t, t + pause, s0, s0))
                inserted = True
            out.append((t0 + pause, t1 + pause, s0, s1))
            continue
        st = s0 + (s1 - s0) * (t - t0) / (t1 - t0)
        out += [(t0, t, s0, st), (t, t + pause, st, st), (t + pause, t1 + pause, st, s1)]
        inserted = True
    return out
