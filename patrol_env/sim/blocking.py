"""Robots as obstacles (``blocking="yield"``) and meetings in narrow passages: the single-lane
rules, move_base's recovery loop on a long block and stalls (a mixin of PatrolSim; docs/model.md,
"Fidelity" and "Meetings in narrow passages")."""

from __future__ import annotations

import math

from patrol_env.maps.passages import edge_widths
from patrol_env.sim.events import ABORT, ARRIVE, BLOCK, PASS, RECOVER, STALL, UNBLOCK
from patrol_env.sim.motion import (
    INF,
    arc_at,
    arc_plan,
    arc_time,
    first_exit,
    point_at,
    position,
    travel_time,
    turn_time,
)

#: the event kinds :meth:`Blocking._blocking_event` applies
BLOCKING_EVENTS = frozenset((BLOCK, UNBLOCK, RECOVER, STALL))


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

    def _init_passages(self, graph, config) -> None:
        """Setup: robots as obstacles, the single-lane edges (passage width below
        ``3 costmap_robot_radius + robot_radius``), the recovery cycle and the stall constants."""
        self._blocking = config.blocking == "yield"
        self._c2 = config.blocking_clearance**2
        self._block_within_intf = config.blocking_clearance <= config.interference_distance
        lane = 3.0 * config.costmap_robot_radius + config.robot_radius
        self.lane_width = lane
        self.lane_edges = (
            frozenset(e for e, w in edge_widths(graph).items() if w < lane)
            if config.narrow_passages and self._blocking
            else frozenset()
        )
        self._narrow = bool(self.lane_edges)
        self._recovery = config.recovery and self._blocking
        self._abort_after = 5.0 * config.planner_patience + 2.0 * config.recovery_rotate_time
        self._half_turn = turn_time(math.pi, config.turn_rate, config.turn_accel)
        self._stall_p = config.stall_probability if self._blocking else 0.0
        self._stall_d2 = (2.0 * config.robot_radius) ** 2
        self._stall_for = (
            config.dead_robot_time
            if config.stall_mode == "dead_robot"
            else self._abort_after + config.backup_time
        )

    def _reset_passages(self, rng) -> None:
        """Episode state of the blocking and narrow-passage mechanisms."""
        n = self.n
        self.blocked_by = [-1] * n  # blocking="yield": the lower-id robot robot i waits for
        self.block_version = [0] * n
        self.block_exit = [INF] * n  # when the blocker clears the stop (INF: not yet known)
        self.blocks = [0] * n
        self.block_fixed = [False] * n  # the resume time is set (yield, backup), not searched
        self.block_since = [0.0] * n
        self._arr_before = [0.0] * n  # arrival before the current block
        self.yield_until = [-INF] * n  # narrow passage: yielding (no blocks) until then
        self.yields = [0] * n
        self.recoveries = [0] * n  # move_base aborts after the recovery behaviours
        self.lost = [0.0] * n  # seconds of arrival delay from meetings
        self.lost_to = [0.0] * n  # the seconds lost are counted up to here (Blocking._lose)
        self.stalls = 0
        self.stall_draws = 0
        self._stall_drawn = [-1] * n  # the block (blocks[j]) whose collision was drawn
        self._stall_rng = rng.spawn(1)[0] if self._stall_p > 0.0 else None

    def _blocking_event(self, kind: int, a: int, b: int, t: float, ver: int) -> None:
        """Apply a BLOCK, UNBLOCK, RECOVER or STALL event popped by ``PatrolSim.advance`` (a
        stale one, by its version or the current blocker, is dropped)."""
        if kind == BLOCK:  # b < a, or a failed robot b > a (sim/failures.py)
            lo, hi = (b, a) if b < a else (a, b)
            if ver == self.pair_version[lo][hi]:
                self._pair_pending[lo][hi] -= 1
                self._block(a, b, t)
        elif kind == UNBLOCK:
            if ver == self.block_version[a] and self.blocked_by[a] == b:
                self._unblock(a, t)
        elif kind == RECOVER:
            if ver == self.blocks[a] and self.blocked_by[a] == b:
                self._recover(a, t)
        elif ver == self.pair_version[a][b]:  # STALL
            self._pair_pending[a][b] -= 1
            self._stall(a, b, t)

    def _block(self, h: int, l_: int, t: float) -> None:
        if t < self.depart[h] or t >= self.arrival[h]:
            return
        if self.blocked_by[l_] == h:  # l_ waits behind h in a single-lane passage
            return
        if self._narrow and self._in_lane(h, l_, t):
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

    def _lose(self, i: int, a: float, b: float) -> None:
        """Robot i loses the seconds [a, b] to a meeting (an arrival that moves from a to b, or
        a stop from a to b): the part within the episode not counted yet is added.  The seconds
        counted so far end at ``lost_to[i]``, so only ``[max(a, lost_to[i]), min(b, T)]`` is new:
        each robot's time lost is a union of disjoint intervals of [0, T] even where mechanisms
        overlap (a blocked robot that stalls, a restart after a recovery that is blocked again,
        a cancel during a stall)."""
        lo = self.lost_to[i]
        if a < lo:
            a = lo
        d = self.cfg.duration
        if b > d:
            b = d
        if b > a:
            self.lost[i] += b - a
            self.lost_to[i] = b

    def _moving_at(self, i: int, t: float) -> bool:
        for p in self.plan[i]:
            if p[0] <= t < p[1]:
                return p[4] != 0.0 or p[5] != 0.0
        return False

    def _in_lane(self, h: int, l_: int, t: float) -> bool:
        """Moving robot h comes within the clearance of moving robot l_ on a single-lane edge
        at t: the lane's rule applies (True) instead of the ordinary block of h (False).

        Head-on (opposite directions): the robot nearer the passage end behind it yields (ties:
        h, the higher id); :meth:`_yield` plans its way back, the other waits where it is until
        the yielder is out.  Same direction: the robot behind is blocked by the one ahead,
        whatever their ids (no overtaking); when that is h, the ordinary block applies.
        """
        if self.yield_until[l_] > t or not self._moving_at(l_, t):
            return False
        ah, bh, dh = self.rest_at(h, arc_at(self.leg_arcs[h], t))
        if (min(ah, bh), max(ah, bh)) not in self.lane_edges:
            return False
        al, bl, dl = self.rest_at(l_, arc_at(self.leg_arcs[l_], t))
        if (al, bl) == (bh, ah):
            if self.blocked_by[l_] >= 0:
                return False
            if dh <= dl:
                self._yield(h, l_, t, dh, dl)
            else:
                self._yield(l_, h, t, dl, dh)
            return True
        if (al, bl) != (ah, bh) or dh <= dl:
            return False
        if self.blocked_by[l_] < 0:  # l_ follows h: it waits behind h
            self._stop_blocked(l_, h, t)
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
        self._lose(y, before, self.arrival[y])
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
        self._push(t + self.cfg.backup_time, UNBLOCK, h, self.blocked_by[h], self.block_version[h])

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
        self._lose(j, self.block_since[j], until)
        self._lose(i, t, until)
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
            self._lose(h, self.block_since[h], t)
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
        self._lose(h, self._arr_before[h], self.arrival[h])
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
