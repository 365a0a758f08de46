"""Exact contact search between robot pairs, and the interference pause (a mixin of PatrolSim).

For each pair the first belief exchange (distance <= ``comm_range`` after the pair's timeout) and
the first interference (distance <= ``interference_distance`` while the higher-id robot moves,
after its cooldown) are searched in closed form on ``[now, min(T_i, T_j)]`` with
:func:`~patrol_env.sim.motion.first_contact`.  A pair is searched again whenever one of its plans
changes; pending events of the pair are invalidated by a version number.
"""

from __future__ import annotations

from heapq import heappush

import numpy as np

from patrol_env.sim.events import (
    ABORT,
    ARRIVE,
    BLOCK,
    EXCH,
    INTF,
    PASS,
    RECOVER,
    STALL,
    UNBLOCK,
)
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
    travel_time,
)

#: team size from which :meth:`ContactSearch._refresh` visits only the pairs that can change
INDEX_FROM = 16


def trim_log(log: list, keep: int) -> int:
    """Drop all but the last ``keep`` entries of ``log`` (in place); the number dropped."""
    drop = len(log) - keep
    del log[:drop]
    return drop


class ContactSearch:
    """Pair search, refresh of changed plans, interference pauses (state lives on PatrolSim)."""

    def _search_pair(self, i: int, j: int, gap: float | None = None) -> None:
        """(Re)search the first exchange and interference of pair i < j from now on.

        Pending events of the pair are invalidated (version bump).  A pair whose plans' bounding
        boxes are farther apart than both ranges cannot meet before either robot re-plans, so it
        is skipped after the bump (and the bump itself is skipped when nothing is pending).
        ``gap`` is that box gap when the caller has it (any value above the reach if it only
        knows the boxes are out of reach).
        """
        cfg = self.cfg
        if self.blocked_by[j] == i:
            self._schedule_unblock(j)
        if gap is None:
            bi, bj = self.boxes[i], self.boxes[j]
            gap = max(bi[0] - bj[1], bj[0] - bi[1], bi[2] - bj[3], bj[2] - bi[3])
        pending = self._pair_pending[i]
        versions = self.pair_version[i]
        if gap > self._reach:
            if pending[j]:
                versions[j] += 1
                pending[j] = 0
            return
        pv = versions[j] + 1
        versions[j] = pv
        pending[j] = 0
        now = self.now
        arrival = self.arrival
        hi = arrival[i]  # min(T_i, T_j, duration)
        if arrival[j] < hi:
            hi = arrival[j]
        if cfg.duration < hi:
            hi = cfg.duration
        if hi < now:
            return
        links = self._links
        if gap <= cfg.comm_range:
            le = self.last_exchange  # one-sided: le[a][b] is robot a's clock for robot b
            last = min(le[i][j], le[j][i]) if self._one_sided else le[i][j]
            lo = last + cfg.comm_timeout
            if lo < now:
                lo = now
            if lo <= hi:
                tc = first_contact(self.plan[i], self.plan[j], lo, hi, self.r2)
                if tc is not None:
                    heappush(self._heap, (tc, EXCH, i, j, next(self._seq), pv))
                    pending[j] += 1
                    if links is not None:
                        self._link(i, j)
        lo_block = now
        yu = self.yield_until
        if cfg.interference and gap <= cfg.interference_distance:
            lo = self.last_pause[j] + cfg.interference_cooldown
            if lo < now:
                lo = now
            if yu[j] > lo:  # a robot yielding in a narrow passage ignores interference
                lo = yu[j]
            if lo <= hi:
                tc = first_contact(self.plan[j], self.plan[i], lo, hi, self.d2, moving_only=True)
                if tc is not None:
                    heappush(self._heap, (tc, INTF, j, i, next(self._seq), pv))
                    pending[j] += 1
                    if links is not None:
                        self._link(i, j)
                if lo == now and self._block_within_intf:
                    # the first moving contact within the clearance is no earlier than the
                    # first within the (larger) interference distance
                    lo_block = INF if tc is None else tc
        if yu[i] > lo_block or yu[j] > lo_block:  # no blocks while one yields
            lo_block = max(yu[i], yu[j])
        if self._blocking and gap <= cfg.blocking_clearance and self.blocked_by[j] < 0 \
                and lo_block <= hi:
            tc = first_contact(self.plan[j], self.plan[i], lo_block, hi, self._c2,
                               moving_only=True)
            if tc is not None:
                self._push(tc, BLOCK, j, i, pv)
                pending[j] += 1
                self._link(i, j)
        if self._stall_p and self.blocked_by[j] == i and self._stall_drawn[j] != self.blocks[j]:
            # a collision: i moves closer than the two Stage discs to j, which it blocked
            tc = first_contact(self.plan[i], self.plan[j], now, hi, self._stall_d2,
                               moving_only=True)
            if tc is not None:
                self._push(tc, STALL, i, j, pv)
                pending[j] += 1
                self._link(i, j)

    def _exchange(self, i: int, j: int, t: float) -> None:
        """Pair i < j is in range at t with a timer run out: exchange, then search again.

        ``exchange_timers="pair"``: one exchange, the pair's timer restarts.  ``"robot"`` (the
        fork's ``check_comparison_range``, src/PatrolAgent.cpp:1007-1037): each robot whose own
        clock for the other has run ``comm_timeout`` initiates one exchange (lower id first)
        and restarts only its own clock; both robots end with the fused vector either way.
        """
        le = self.last_exchange
        if self._one_sided:
            to = self.cfg.comm_timeout
            for a, b in ((i, j), (j, i)):
                if le[a][b] + to <= t:
                    self._exchange_once(a, b, t)
                    le[a][b] = t
        else:
            self._exchange_once(i, j, t)
            le[i][j] = t
        self._search_pair(i, j)

    def _exchange_once(self, a: int, b: int, t: float) -> None:
        """Robot a initiates an exchange with robot b: both get ``fusion(b_a, b_b)``."""
        bel = self.beliefs
        if bel[a].tobytes() != bel[b].tobytes():  # the same int8 rows: equal bytes, equal values
            oa, ob = bel[a].copy(), bel[b].copy()
            fused = self._fuse_vec(oa, ob)
            bel[a] = fused
            bel[b] = fused
            i, j = min(a, b), max(a, b)  # the tracker is told in id order (as before)
            self.tracker.changed(i, oa if i == a else ob, t)
            self.tracker.changed(j, ob if j == b else oa, t)
        i, j = (a, b) if a < b else (b, a)
        w = self.W
        c = int(w[i, j]) + 1
        w[i, j] = c
        w[j, i] = c
        self._ac_cache = None
        if c == 1:  # a new pair: the 0/1 network changed
            self._acb_cache = None
        ri, rj = self._find(i), self._find(j)
        if ri != rj:
            self._comp[max(ri, rj)] = min(ri, rj)
            self._n_comp -= 1
        self.exchange_log.append((t, i, j))
        self.n_exchanges += 1
        if not self._keep_logs and len(self.exchange_log) > 2 * self._log_window:
            self.exchange_base += trim_log(self.exchange_log, self._log_window)

    def _find(self, i: int) -> int:
        comp = self._comp
        while comp[i] != i:
            comp[i] = comp[comp[i]]
            i = comp[i]
        return i

    def _refresh(self) -> None:
        """Search again every pair that involves a robot whose plan changed.

        From ``INDEX_FROM`` robots on, only the pairs a search can affect are visited (the
        result is the same as searching all of them, which the smaller teams do): robots whose
        plan boxes are within reach of the changed robot's box (a vectorised box test over all
        robots, :meth:`_near`), plus its *linked* partners, i.e. those with pending pair events
        (to invalidate) or in a blocking relation with it (to re-time the unblock).  Any other
        pair's search is a no-op (see :meth:`_search_pair`).
        """
        dirty = self._dirty
        if not dirty:
            return
        n = self.n
        search = self._search_pair
        if self._links is not None:
            pairs: dict[tuple[int, int], float] = {}  # pair -> its box gap (INF: out of reach)
            for d in dirty:
                near, gaps = self._near(d)
                for k, g in zip(near, gaps):
                    if k != d:
                        pairs[(k, d) if k < d else (d, k)] = g
                for k in self._links[d]:
                    pairs.setdefault((k, d) if k < d else (d, k), INF)
            dirty.clear()
            links, pend, blocked = self._links, self._pair_pending, self.blocked_by
            for i, j in sorted(pairs):
                search(i, j, pairs[i, j])
                if not pend[i][j] and blocked[j] != i:
                    links[i].discard(j)
                    links[j].discard(i)
            return
        if len(dirty) == 1:  # the box test of _search_pair inlined: skip its no-op calls
            d = dirty.pop()
            boxes, reach = self.boxes, self._reach
            pend, blocked = self._pair_pending, self.blocked_by
            x0, x1, y0, y1 = boxes[d]
            for k, b in enumerate(boxes):  # d's own box always passes the test
                if (b[0] - x1 > reach or x0 - b[1] > reach or b[2] - y1 > reach
                        or y0 - b[3] > reach):
                    if k < d:
                        if pend[k][d] or blocked[d] == k:
                            search(k, d, INF)
                    elif pend[d][k] or blocked[k] == d:
                        search(d, k, INF)
                    continue
                if k < d:
                    search(k, d, max(b[0] - x1, x0 - b[1], b[2] - y1, y0 - b[3]))
                elif k > d:
                    search(d, k, max(b[0] - x1, x0 - b[1], b[2] - y1, y0 - b[3]))
            return
        pairs = sorted({(min(d, k), max(d, k)) for d in dirty for k in range(n) if k != d})
        for i, j in pairs:
            search(i, j)
        dirty.clear()

    def _near(self, d: int) -> tuple[list[int], list[float]]:
        """Robots whose plan box is within ``_reach`` of robot d's box (d included), and their
        gaps: the same box gap as :meth:`_search_pair` (the same float operations), for all
        robots at once."""
        x0, x1, y0, y1 = self._box_cols
        b = self.boxes[d]
        gap = np.maximum(np.maximum(x0 - b[1], b[0] - x1), np.maximum(y0 - b[3], b[2] - y1))
        near = np.flatnonzero(gap <= self._reach)
        return near.tolist(), gap[near].tolist()

    def _link(self, i: int, j: int) -> None:
        """Pair i, j has pending events or a blocking relation: search it when either changes."""
        links = self._links
        if links is not None:
            links[i].add(j)
            links[j].add(i)

    def _pause(self, h: int, t: float) -> None:
        """Interference ("pause"): robot h stops for ``interference_pause`` seconds at time t."""
        if t >= self.arrival[h] or t < self.depart[h] or self.cancelling[h]:
            return
        pause = self.cfg.interference_pause
        self.lost[h] += pause
        self.plan[h] = insert_pause(self.plan[h], t, pause)
        self.leg_arcs[h] = _arc_pause(self.leg_arcs[h], t, pause)
        self.arrival[h] += pause
        t_s, s_s, seg_len, seg_t = self.seg[h]
        if t >= t_s:  # the rest of the trapezoid runs ``pause`` s later (for cancel's speed)
            self.seg[h] = (t_s + pause, s_s, seg_len, seg_t)
        self._replanned(h, t, self.leg_end[h], ARRIVE)

    def _ros_stop(self, h: int, t: float) -> None:
        """Interference ("ros", PatrolAgent::do_interference_behavior): robot h cancels its
        goal, decelerates to rest at ``accel``, waits ``interference_pause``, then re-accelerates
        toward the same goal from rest (a new trapezoid over the remaining path); after
        ``interference_resend_limit`` resends on this leg it abandons the leg instead (ABORT).

        The braking covers ``v^2 / (2 accel)`` of path in ``v / accel`` seconds (``v`` the true
        trapezoid speed at t), at a constant rate like every other piece of motion.
        """
        if t >= self.arrival[h] or t < self.depart[h] or self.cancelling[h]:
            return
        cfg = self.cfg
        arcs = self.leg_arcs[h]
        s = arc_at(arcs, t)
        tb, brake = self._brake(h, t, s)
        end = self.leg_end[h]
        kept = []  # the plan and arc pieces only need to cover [t, ...) from now on
        if tb > 0.0:
            kept.append((t, t + tb, s, s + brake))
            self.braking[h] = kept[0]
        s_stop = s + brake
        t2 = t + tb + cfg.interference_pause
        if t2 > t + tb:
            kept.append((t + tb, t2, s_stop, s_stop))
        self.leg_stops[h] += 1
        before = self.arrival[h]
        if self.leg_stops[h] > cfg.interference_resend_limit:
            kind, reach = ABORT, s_stop
            self.arrival[h] = t2
            self.lost[h] += t2 - t
        else:
            kind, reach = ARRIVE, end
            tt = travel_time(end - s_stop, cfg.speed, cfg.accel)
            if tt > 0.0:
                kept.append((t2, t2 + tt, s_stop, end))
            self.seg[h] = (t2, s_stop, end - s_stop, tt)
            self.arrival[h] = t2 + tt
            self.lost[h] += max(0.0, self.arrival[h] - before)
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
        self._reissue(h, t, reach, kind)

    def _reissue(self, h: int, t: float, reach: float, kind: int) -> None:
        """Re-issue robot h's pass events (path points in (arc now, ``reach``)) and its end
        event (ARRIVE or ABORT) for its new plan."""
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
        if self._narrow and self._head_on(h, l_, t):
            return
        self._stop_blocked(h, l_, t)

    def _stop_blocked(self, h: int, l_: int, t: float) -> None:
        """Robot h stops where it is at t, blocked by robot l_ (any id order)."""
        s = arc_at(self.leg_arcs[h], t)
        self.leg_arcs[h] = [(t, INF, s, s)]  # pieces from now on suffice
        self.plan[h] = [(t, INF, *position(self.plan[h], t), 0.0, 0.0)]
        self._arr_before[h] = self.arrival[h]
        self.arrival[h] = INF
        self.blocked_by[h] = l_
        self.block_exit[h] = INF  # not known yet: the pair search below finds it
        self.block_fixed[h] = False
        self.block_since[h] = t
        self._link(l_, h)
        self.blocks[h] += 1
        self.version[h] += 1
        self._dirty.add(h)
        if self._recovery:
            self._push(t + self._abort_after, RECOVER, h, l_, self.blocks[h])

    def _moving_at(self, i: int, t: float) -> bool:
        for p in self.plan[i]:
            if p[0] <= t < p[1]:
                return p[4] != 0.0 or p[5] != 0.0
        return False

    def _head_on(self, h: int, l_: int, t: float) -> bool:
        """Robots h and l_ meet head-on on a single-lane edge at t: one yields (True), else
        False (the ordinary block applies).

        The yielder is the one nearer the passage end behind it (ties: h, the higher id);
        :meth:`_yield` plans its way back, the other waits where it is until the yielder is out.
        """
        if self.yield_until[l_] > t or self.blocked_by[l_] >= 0 or not self._moving_at(l_, t):
            return False
        ah, bh, dh = self.rest_at(h, arc_at(self.leg_arcs[h], t))
        if (min(ah, bh), max(ah, bh)) not in self.lane_edges:
            return False
        al, bl, dl = self.rest_at(l_, arc_at(self.leg_arcs[l_], t))
        if (al, bl) != (bh, ah):
            return False
        if dh <= dl:
            self._yield(h, l_, t, dh, dl)
        else:
            self._yield(l_, h, t, dl, dh)
        return True

    def _yield(self, y: int, o: int, t: float, dy: float, do: float) -> None:
        """Robot y turns (half a turn), drives back ``dy`` to the passage end behind it,
        waits there until robot o has passed that end by the clearance (plus the resume delay),
        turns again and goes on to its goal; o stops now and goes on once y is out."""
        cfg = self.cfg
        arcs = self.leg_arcs[y]
        s = arc_at(arcs, t)
        s_u = s - dy if s - dy > 0.0 else 0.0  # a leg from a rest point backs to its start
        t1 = t + self._half_turn
        t2 = t1 + travel_time(s - s_u, cfg.speed, cfg.accel)
        # o waits, then re-plans from rest (Blocking._unblock) at t_o
        self._stop_blocked(o, y, t)
        self.block_fixed[o] = True
        t_o = t2 + cfg.blocking_resume_delay
        self.block_exit[o] = t2
        self.block_version[o] += 1
        self._push(t_o, UNBLOCK, o, y, self.block_version[o])
        so = self.leg_arcs[o][0][2]
        rest_o = self.leg_end[o] - so
        ahead = (self._edge_len(o, t) - do) + cfg.blocking_clearance  # to pass y's end
        tt_o = travel_time(rest_o, cfg.speed, cfg.accel)
        t_pass = t_o + (tt_o * min(1.0, ahead / rest_o) if rest_o > 0.0 else 0.0)
        t3 = max(t2, t_pass) + cfg.blocking_resume_delay
        t4 = t3 + self._half_turn
        end = self.leg_end[y]
        tt = travel_time(end - s_u, cfg.speed, cfg.accel)
        xys, cum = self.leg_xys[y], self.leg[y][1]
        kept = [(t, t1, s, s), (t1, t2, s, s_u), (t2, t4, s_u, s_u), (t4, t4 + tt, s_u, end)]
        p, pu = point_at(xys, cum, s), point_at(xys, cum, s_u)
        plan = arc_plan(kept[:1], xys, cum)
        if t2 > t1:
            plan.append((t1, t2, *p, (pu[0] - p[0]) / (t2 - t1), (pu[1] - p[1]) / (t2 - t1)))
        plan += arc_plan(kept[2:], xys, cum)
        before = self.arrival[y]
        self.arrival[y] = t4 + tt
        plan.append((self.arrival[y], INF, *point_at(xys, cum, end), 0.0, 0.0))
        self.plan[y] = plan
        self.leg_arcs[y] = kept
        self.seg[y] = (t4, s_u, end - s_u, tt)
        self.braking[y] = None
        self.yield_until[y] = t4
        self.yields[y] += 1
        self.lost[y] += max(0.0, self.arrival[y] - before)
        self._reissue(y, t, end, ARRIVE)

    def _edge_len(self, i: int, t: float) -> float:
        a, b, _ = self.rest_at(i, arc_at(self.leg_arcs[i], t))
        return float(self.graph.cost[a, b])

    def _recover(self, h: int, t: float) -> None:
        """Blocked robot h has run move_base's recovery behaviours without a way through: the
        goal is aborted, PatrolAgent backs up (``backup_time``) and resends it, one of the
        leg's ``interference_resend_limit`` resends; past them it abandons the leg
        (Blocking._unblock)."""
        self.recoveries[h] += 1
        self.leg_stops[h] += 1
        self.block_fixed[h] = True
        self.block_exit[h] = t + self.cfg.backup_time
        self.block_version[h] += 1
        self._push(t + self.cfg.backup_time, UNBLOCK, h, self.blocked_by[h],
                   self.block_version[h])

    def _stall(self, i: int, j: int, t: float) -> None:
        """Robot i collides with robot j (blocked by i) at t: with ``stall_probability``
        both stall where they are for the stall time, then abandon their legs."""
        if self.blocked_by[j] != i or self._stall_drawn[j] == self.blocks[j]:
            return
        self._stall_drawn[j] = self.blocks[j]
        self.stall_draws += 1
        if self._stall_rng.random() >= self._stall_p:
            return
        self.stalls += 1
        until = t + self._stall_for
        self.lost[j] += until - self.block_since[j]
        self.lost[i] += self._stall_for
        self.blocked_by[j] = -1
        self.block_version[j] += 1
        for r in (i, j):
            s = arc_at(self.leg_arcs[r], t)
            self.leg_arcs[r] = [(t, until, s, s)]
            self.plan[r] = [(t, INF, *position(self.plan[r], t), 0.0, 0.0)]
            self.arrival[r] = until
            self.leg_stops[r] = self.cfg.interference_resend_limit + 1
            self._reissue(r, t, s, ABORT)

    def _schedule_unblock(self, h: int) -> None:
        """(Re)compute when blocked robot h may go on, from its blocker's current plan.

        Once the exit time is found and has passed, the blocker has cleared h's stop: the
        pending ``UNBLOCK`` stands whatever the blocker does next (a new search from now would
        find a later exit and postpone h's resume).
        """
        if self.block_exit[h] <= self.now or self.block_fixed[h]:
            return
        cfg = self.cfg
        l_ = self.blocked_by[h]
        x, y = self.plan[h][-1][2], self.plan[h][-1][3]
        hi = min(self.arrival[l_], cfg.duration)
        self.block_version[h] += 1
        # the stop is at the clearance (up to rounding): the blocker must get strictly farther
        r2 = self._c2 * (1.0 + 1e-9)
        te = first_exit(self.plan[l_], x, y, self.now, hi, r2) if hi >= self.now else None
        self.block_exit[h] = INF if te is None else te
        if te is not None:
            self._push(te + cfg.blocking_resume_delay, UNBLOCK, h, l_, self.block_version[h])

    def _unblock(self, h: int, t: float) -> None:
        cfg = self.cfg
        self.blocked_by[h] = -1
        arcs = self.leg_arcs[h]
        s = arcs[-1][2]
        self.block_fixed[h] = False
        if self.leg_stops[h] > cfg.interference_resend_limit or self.cancelling[h]:
            # blocked while stopping for an interference that abandons the leg, or while
            # braking after a cancel, or past the resends after recoveries: abandon now
            self.lost[h] += t - self.block_since[h]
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
        self.lost[h] += max(0.0, self.arrival[h] - self._arr_before[h])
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
