"""Robots as obstacles (``blocking="yield"``) and meetings in narrow passages: the single-lane
rules, move_base's recovery loop on a long block and stalls (the ``blocking`` part of
PatrolSim; docs/model.md, "Fidelity" and "Meetings in narrow passages").

It handles ``BLOCK``, ``UNBLOCK``, ``RECOVER`` and ``STALL``, gives the pair search
(:mod:`~patrol_env.sim.contacts`) the resume times (the blocks by a halted robot:
:mod:`~patrol_env.sim.halted`), sends ``replanned`` (a yield, a stall) and listens to
``cancelled`` and ``failed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from patrol_env.maps.passages import edge_widths
from patrol_env.sim.events import ABORT, ARRIVE, BLOCK, PASS, RECOVER, STALL, UNBLOCK, Signals
from patrol_env.sim.legs import rest_at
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


@dataclass(eq=False)
class BlockingState:
    """Per robot (lists by robot id), the episode state of the blocking mechanisms."""

    blocked_by: list[int]  # blocking="yield": the robot robot i waits for (-1: none)
    block_version: list[int]  # of each robot's pending UNBLOCK
    block_exit: list[float]  # when the blocker clears the stop (INF: not yet known)
    blocks: list[int]
    block_fixed: list[bool]  # the resume time is set (yield, backup), not searched
    block_since: list[float]
    arr_before: list[float]  # arrival before the current block
    yield_until: list[float]  # narrow passage: yielding (no blocks) until then
    yields: list[int]
    recoveries: list[int]  # move_base aborts after the recovery behaviours
    lost: list[float]  # seconds of arrival delay from meetings
    lost_to: list[float]  # the seconds lost are counted up to here (Blocking.lose)
    stall_drawn: list[int]  # the block (blocks[j]) whose collision was drawn
    # head_on_avoidance="orca": (other robot, extra wait s, leg departure) of the latest
    # head-on stop, owed again when that robot blocks the stopped one on the same leg
    head_on_owed: list[tuple[int, float, float] | None] = None
    stalls: int = 0
    stall_draws: int = 0
    stall_rng: object = None  # spawned from the episode generator when stalls can happen


class Blocking:
    """Robots as obstacles (``blocking="yield"``; the ``blocking`` part of PatrolSim, its
    :class:`BlockingState` made at each reset by :meth:`start`).

    A moving robot h whose centre comes within ``blocking_clearance`` of a lower-id robot l
    (exact first contact, as for exchanges) stops where it is (``BLOCK``).  Its plan becomes a
    stop with no end; whenever l's plan is (re)searched against h, the first time l is farther
    than the clearance from h's stop is found in closed form (``first_exit``) and h resumes
    ``blocking_resume_delay`` later (``UNBLOCK``), re-planning the rest of its leg as a new
    trapezoid from rest.  Only lower ids block higher ids, so waits never form a cycle; a chain
    (k waits for h, which waits for l) unwinds through the same searches as h's plan changes.
    """

    def __init__(self, graph, config, signals: Signals) -> None:
        """Setup: robots as obstacles, the single-lane edges (passage width below
        ``3 costmap_robot_radius + robot_radius``), the recovery cycle and the stall constants."""
        self.cfg, self.graph, self.n = config, graph, config.n_robots
        self._replanned = signals.replanned
        self._vanish = config.faults.mode == "vanish"
        self.on = config.interference.blocking == "yield"
        self.c2 = config.interference.blocking_clearance**2
        self.within_intf = config.interference.blocking_clearance <= config.interference.distance
        lane = 3.0 * config.interference.costmap_robot_radius + config.motion.stage_radius
        self.lane_width = lane
        if config.interference.narrow_passages and self.on:
            if config.interference.lane_widths == "plans":
                from patrol_env.maps.graph import MapError
                from patrol_env.maps.plans import plan_widths

                try:
                    widths = plan_widths(graph)
                except MapError as e:
                    raise MapError(
                        f"{e}: lane_widths='plans' reads the single-lane edges from the planned "
                        f"paths' widths; use lane_widths='chord' for this map"
                    ) from None
            else:
                widths = edge_widths(graph)
            self.lane_edges = frozenset(e for e, w in widths.items() if w < lane)
        else:
            self.lane_edges = frozenset()
        self._narrow = bool(self.lane_edges)
        self._recovery = config.interference.planner_recovery and self.on
        self._abort_after = (
            5.0 * config.interference.planner_patience
            + 2.0 * config.interference.recovery_rotate_time
        )
        self._half_turn = turn_time(math.pi, config.motion.turn_rate, config.motion.turn_accel)
        self.stall_p = config.interference.stall_probability if self.on else 0.0
        self.stall_d2 = (2.0 * config.motion.stage_radius) ** 2
        self._stall_for = (
            config.interference.dead_robot_time
            if config.interference.stall_mode == "dead_robot"
            else self._abort_after + config.interference.backup_time
        )

    def handles(self) -> dict:
        """The event kinds it applies."""
        return {
            BLOCK: self.on_block,
            UNBLOCK: self.on_unblock,
            RECOVER: self.on_recover,
            STALL: self.on_stall,
        }

    def listens(self) -> dict:
        """The signals it follows."""
        return {"cancelled": self.release, "failed": self.on_failed}

    def start(self, rng, events, robots, pairs, failures) -> None:
        """A new episode: nobody blocked; the stall stream is spawned when stalls can happen;
        the failures' state (who has halted where)."""
        self.ev, self.rob, self.pairs, self.fst = events, robots, pairs, failures
        n = self.n
        self.state = BlockingState(
            blocked_by=[-1] * n,
            block_version=[0] * n,
            block_exit=[INF] * n,
            blocks=[0] * n,
            block_fixed=[False] * n,
            block_since=[0.0] * n,
            arr_before=[0.0] * n,
            yield_until=[-INF] * n,
            yields=[0] * n,
            recoveries=[0] * n,
            lost=[0.0] * n,
            lost_to=[0.0] * n,
            stall_drawn=[-1] * n,
            head_on_owed=[None] * n,
            stall_rng=rng.spawn(1)[0] if self.stall_p > 0.0 else None,
        )

    # the events (a stale one, by its version or the current blocker, is dropped)
    def on_block(self, a: int, b: int, t: float, ver: int) -> None:
        """BLOCK: robot a stops, b (lower id, or a halted robot of any id) within the clearance."""
        lo, hi = (b, a) if b < a else (a, b)
        if ver == self.pairs.pair_version[lo][hi]:
            self.pairs.pair_pending[lo][hi] -= 1
            self._block(a, b, t)

    def on_unblock(self, a: int, b: int, t: float, ver: int) -> None:
        """UNBLOCK: robot a goes on, b clear for ``blocking_resume_delay``."""
        st = self.state
        if ver == st.block_version[a] and st.blocked_by[a] == b:
            self._unblock(a, t)

    def on_recover(self, a: int, b: int, t: float, ver: int) -> None:
        """RECOVER: robot a, blocked by b, has run move_base's recovery behaviours."""
        st = self.state
        if ver == st.blocks[a] and st.blocked_by[a] == b:
            self._recover(a, t)

    def on_stall(self, a: int, b: int, t: float, ver: int) -> None:
        """STALL: robot a collides with robot b, which it blocked."""
        if ver == self.pairs.pair_version[a][b]:
            self.pairs.pair_pending[a][b] -= 1
            self._stall(a, b, t)

    def release(self, i: int, t: float) -> None:
        """Robot i's goal is cancelled: resting behind a blocker, it abandons now (its wait so
        far counts as lost)."""
        st = self.state
        if st.blocked_by[i] >= 0:
            self.lose(i, st.block_since[i], t)
            st.blocked_by[i] = -1
            st.block_version[i] += 1

    def on_failed(self, i: int, t: float) -> None:
        """Robot i has failed at t: it yields to nobody and waits for nobody (its wait so far
        counts as lost); under ``failure_mode="vanish"`` the robots waiting for it go on after
        the resume delay."""
        st = self.state
        st.yield_until[i] = -INF
        if st.blocked_by[i] >= 0:
            self.lose(i, st.block_since[i], t)
            st.blocked_by[i] = -1
        st.block_version[i] += 1
        if not self._vanish:
            return
        for k in range(self.n):
            if st.blocked_by[k] == i:
                st.block_fixed[k] = True
                st.block_exit[k] = t
                st.block_version[k] += 1
                self.ev.push(
                    t + self.cfg.interference.blocking_resume_delay,
                    UNBLOCK,
                    k,
                    i,
                    st.block_version[k],
                )

    def _block(self, h: int, l_: int, t: float) -> None:
        st = self.state
        rob = self.rob
        if t < rob.depart[h] or t >= rob.arrival[h]:
            return
        if st.blocked_by[l_] == h:  # l_ waits behind h in a single-lane passage
            return
        if self._narrow and self._in_lane(h, l_, t):
            return
        self.stop_blocked(h, l_, t)

    def stop_blocked(self, h: int, l_: int, t: float) -> None:
        """Robot h stops where it is at t, blocked by robot l_ (any id order)."""
        st = self.state
        rob = self.rob
        s = arc_at(rob.leg_arcs[h], t)
        rob.leg_arcs[h] = [(t, INF, s, s)]  # pieces from now on suffice
        rob.plan[h] = [(t, INF, *position(rob.plan[h], t), 0.0, 0.0)]
        st.arr_before[h] = rob.arrival[h]
        rob.arrival[h] = INF
        st.blocked_by[h] = l_
        st.block_exit[h] = INF  # not known yet: the pair search below finds it
        st.block_fixed[h] = False
        st.block_since[h] = t
        self.pairs.link(l_, h)
        st.blocks[h] += 1
        rob.version[h] += 1
        rob.dirty.add(h)
        if self._recovery:
            self.ev.push(t + self._abort_after, RECOVER, h, l_, st.blocks[h])

    def lose(self, i: int, a: float, b: float) -> None:
        """Robot i loses the seconds [a, b] to a meeting (an arrival that moves from a to b, or
        a stop from a to b): the part within the episode not counted yet is added.  The seconds
        counted so far end at ``lost_to[i]``, so only ``[max(a, lost_to[i]), min(b, T)]`` is new:
        each robot's time lost is a union of disjoint intervals of [0, T] even where mechanisms
        overlap (a blocked robot that stalls, a restart after a recovery that is blocked again,
        a cancel during a stall)."""
        st = self.state
        lo = st.lost_to[i]
        if a < lo:
            a = lo
        d = self.cfg.duration
        if b > d:
            b = d
        if b > a:
            st.lost[i] += b - a
            st.lost_to[i] = b

    def _moving_at(self, i: int, t: float) -> bool:
        rob = self.rob
        for p in rob.plan[i]:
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
        st = self.state
        rob = self.rob
        if st.yield_until[l_] > t or not self._moving_at(l_, t):
            return False
        ah, bh, dh = rest_at(rob, h, arc_at(rob.leg_arcs[h], t))
        if (min(ah, bh), max(ah, bh)) not in self.lane_edges:
            return False
        al, bl, dl = rest_at(rob, l_, arc_at(rob.leg_arcs[l_], t))
        if (al, bl) == (bh, ah):
            if st.blocked_by[l_] >= 0:
                return False
            if dh <= dl:
                self._yield(h, l_, t, dh, dl)
            else:
                self._yield(l_, h, t, dl, dh)
            return True
        if (al, bl) != (ah, bh) or dh <= dl:
            return False
        if st.blocked_by[l_] < 0:  # l_ follows h: it waits behind h
            self.stop_blocked(l_, h, t)
        return True

    def _yield(self, y: int, o: int, t: float, dy: float, do: float) -> None:
        """Robot y turns (half a turn), drives back ``dy`` to the passage end behind it,
        waits there until robot o has passed that end by the clearance (plus the resume delay),
        turns again and goes on to its goal; o stops now and goes on once y is out."""
        st = self.state
        rob = self.rob
        cfg = self.cfg
        arcs = rob.leg_arcs[y]
        s = arc_at(arcs, t)
        s_u = s - dy if s - dy > 0.0 else 0.0  # a leg from a rest point backs to its start
        t1 = t + self._half_turn
        t2 = t1 + travel_time(s - s_u, cfg.motion.speed, cfg.motion.accel)
        # o waits, then re-plans from rest (Blocking._unblock) at t_o
        self.stop_blocked(o, y, t)
        st.block_fixed[o] = True
        t_o = t2 + cfg.interference.blocking_resume_delay
        st.block_exit[o] = t2
        st.block_version[o] += 1
        self.ev.push(t_o, UNBLOCK, o, y, st.block_version[o])
        so = rob.leg_arcs[o][0][2]
        rest_o = rob.leg_end[o] - so
        ahead = (self._edge_len(o, t) - do) + cfg.interference.blocking_clearance  # to pass y's end
        tt_o = travel_time(rest_o, cfg.motion.speed, cfg.motion.accel)
        t_pass = t_o + (tt_o * min(1.0, ahead / rest_o) if rest_o > 0.0 else 0.0)
        t3 = max(t2, t_pass) + cfg.interference.blocking_resume_delay
        t4 = t3 + self._half_turn
        end = rob.leg_end[y]
        tt = travel_time(end - s_u, cfg.motion.speed, cfg.motion.accel)
        xys, cum = rob.leg_xys[y], rob.leg[y][1]
        kept = [(t, t1, s, s), (t1, t2, s, s_u), (t2, t4, s_u, s_u), (t4, t4 + tt, s_u, end)]
        p, pu = point_at(xys, cum, s), point_at(xys, cum, s_u)
        plan = arc_plan(kept[:1], xys, cum)
        if t2 > t1:
            plan.append((t1, t2, *p, (pu[0] - p[0]) / (t2 - t1), (pu[1] - p[1]) / (t2 - t1)))
        plan += arc_plan(kept[2:], xys, cum)
        before = rob.arrival[y]
        rob.arrival[y] = t4 + tt
        plan.append((rob.arrival[y], INF, *point_at(xys, cum, end), 0.0, 0.0))
        rob.plan[y] = plan
        rob.leg_arcs[y] = kept
        rob.seg[y] = (t4, s_u, end - s_u, tt)
        rob.braking[y] = None
        st.yield_until[y] = t4
        st.yields[y] += 1
        self.lose(y, before, rob.arrival[y])
        self._replanned.send(y, t, end, ARRIVE)

    def _edge_len(self, i: int, t: float) -> float:
        a, b, _ = rest_at(self.rob, i, arc_at(self.rob.leg_arcs[i], t))
        return float(self.graph.cost[a, b])

    def _recover(self, h: int, t: float) -> None:
        """Blocked robot h has run move_base's recovery behaviours without a way through: the
        goal is aborted, PatrolAgent backs up (``backup_time``) and resends it, one of the
        leg's ``interference_resend_limit`` resends; past them it abandons the leg
        (Blocking._unblock)."""
        st = self.state
        st.recoveries[h] += 1
        self.rob.leg_stops[h] += 1
        st.block_fixed[h] = True
        st.block_exit[h] = t + self.cfg.interference.backup_time
        st.block_version[h] += 1
        self.ev.push(
            t + self.cfg.interference.backup_time,
            UNBLOCK,
            h,
            st.blocked_by[h],
            st.block_version[h],
        )

    def _stall(self, i: int, j: int, t: float) -> None:
        """Robot i collides with robot j (blocked by i) at t: with ``stall_probability``
        both stall where they are for the stall time, then abandon their legs."""
        st = self.state
        rob = self.rob
        if st.blocked_by[j] != i or st.stall_drawn[j] == st.blocks[j]:
            return
        st.stall_drawn[j] = st.blocks[j]
        st.stall_draws += 1
        if st.stall_rng.random() >= self.stall_p:
            return
        st.stalls += 1
        until = t + self._stall_for
        self.lose(j, st.block_since[j], until)
        self.lose(i, t, until)
        st.blocked_by[j] = -1
        st.block_version[j] += 1
        for r in (i, j):
            s = arc_at(rob.leg_arcs[r], t)
            rob.leg_arcs[r] = [(t, until, s, s)]
            rob.plan[r] = [(t, INF, *position(rob.plan[r], t), 0.0, 0.0)]
            rob.arrival[r] = until
            rob.leg_stops[r] = self.cfg.interference.resend_limit + 1
            self._replanned.send(r, t, s, ABORT)

    def schedule_unblock(self, h: int) -> None:
        """(Re)compute when blocked robot h may go on, from its blocker's current plan.

        Once the exit time is found and has passed, the blocker has cleared h's stop: the
        pending ``UNBLOCK`` stands whatever the blocker does next (a new search from now would
        find a later exit and postpone h's resume).
        """
        st = self.state
        rob = self.rob
        if st.block_exit[h] <= self.ev.now or st.block_fixed[h]:
            return
        cfg = self.cfg
        l_ = st.blocked_by[h]
        x, y = rob.plan[h][-1][2], rob.plan[h][-1][3]
        hi = min(rob.arrival[l_], cfg.duration)
        st.block_version[h] += 1
        # the stop is at the clearance (up to rounding): the blocker must get strictly farther
        r2 = self.c2 * (1.0 + 1e-9)
        te = first_exit(rob.plan[l_], x, y, self.ev.now, hi, r2) if hi >= self.ev.now else None
        st.block_exit[h] = INF if te is None else te
        if te is not None:
            owed = st.head_on_owed[h]
            extra = owed[1] if owed and owed[0] == l_ and owed[2] == rob.depart[h] else 0.0
            self.ev.push(
                te + cfg.interference.blocking_resume_delay + extra,
                UNBLOCK,
                h,
                l_,
                st.block_version[h],
            )

    def _unblock(self, h: int, t: float) -> None:
        st = self.state
        rob = self.rob
        cfg = self.cfg
        st.blocked_by[h] = -1
        st.head_on_owed[h] = None
        arcs = rob.leg_arcs[h]
        s = arcs[-1][2]
        st.block_fixed[h] = False
        if rob.leg_stops[h] > cfg.interference.resend_limit or rob.cancelling[h]:
            # blocked while stopping for an interference that abandons the leg, or while
            # braking after a cancel, or past the resends after recoveries: abandon now
            self.lose(h, st.block_since[h], t)
            rob.leg_arcs[h] = [(t, t, s, s)]
            rob.arrival[h] = t
            rob.version[h] += 1
            self.ev.push(t, ABORT, h, rob.goal[h], rob.version[h])
            rob.dirty.add(h)
            return
        end = rob.leg_end[h]
        tt = travel_time(end - s, cfg.motion.speed, cfg.motion.accel)
        kept = [(t, t + tt, s, end)] if tt > 0.0 else [(t, t, s, s)]
        rob.leg_arcs[h] = kept
        rob.seg[h] = (t, s, end - s, tt)
        rob.arrival[h] = t + tt
        self.lose(h, st.arr_before[h], rob.arrival[h])
        xys, cum = rob.leg_xys[h], rob.leg[h][1]
        plan = arc_plan(kept, xys, cum)
        plan.append((rob.arrival[h], INF, *point_at(xys, cum, end), 0.0, 0.0))
        rob.plan[h] = plan
        rob.version[h] += 1
        ver = rob.version[h]
        verts = rob.leg[h][0]
        for k in range(1, len(verts) - 1):
            if s < cum[k] < end:
                self.ev.push(arc_time(kept, cum[k]), PASS, h, verts[k], ver)
        self.ev.push(rob.arrival[h], ARRIVE, h, rob.goal[h], ver)
        rob.dirty.add(h)
