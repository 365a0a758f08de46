"""Exact contact search between robot pairs, and the interference pause (PatrolSim's
``contacts``).

For each pair the first belief exchange (distance <= ``comm_range`` after the pair's timeout) and
the first interference (distance <= ``interference_distance`` while the higher-id robot moves,
after its cooldown) are searched in closed form on ``[now, min(T_i, T_j)]`` with
:func:`~patrol_env.sim.motion.first_contact`.  A pair is searched again whenever one of its plans
changes; pending events of the pair are invalidated by a version number.

The part handles ``EXCH`` (the exchange itself is :class:`~patrol_env.sim.exchanges.Exchanges`')
and ``INTF`` (a pause or a "ros" stop; under ``interference_mode="until_apart"`` also ``APART``,
counted by :class:`~patrol_env.sim.apart.UntilApart`).  It consults the event model's contact
rules, :class:`~patrol_env.sim.blocking.Blocking` and :class:`~patrol_env.sim.apart.UntilApart`,
during the search, and sends ``replanned`` after an interference changed a plan.
"""

from __future__ import annotations

from heapq import heappush

import numpy as np

from patrol_env.sim.events import ABORT, APART, ARRIVE, BLOCK, EXCH, INTF, STALL, Signals
from patrol_env.sim.halted import search_dead_block
from patrol_env.sim.head_on import head_on_extra
from patrol_env.sim.legs import brake
from patrol_env.sim.motion import (
    INF,
    arc_at,
    arc_plan,
    first_apart,
    first_contact,
    insert_pause,
    point_at,
    travel_time,
)

#: team size from which :meth:`ContactSearch.refresh` visits only the pairs that can change
INDEX_FROM = 16


class ContactSearch:
    """Pair search, refresh of changed plans, interference pauses: the ``contacts`` part of
    PatrolSim.  It keeps no state of its own: it reads and writes the robots' plans and the
    pairs' versions, pending events and exchange clocks (sim/state.py), and reads the robot
    failures' state."""

    def __init__(self, config, blocking, apart, exchanges, signals: Signals) -> None:
        self.cfg = config
        self.blocking, self.apart, self.exchanges = blocking, apart, exchanges
        self._replanned_sig = signals.replanned
        self._failing = bool(config.faults.schedule) or config.faults.rate > 0.0
        self._vanish = config.faults.mode == "vanish"
        self.n = config.n_robots
        self.r2 = config.comm.range**2
        self.d2 = config.interference.distance**2
        # a pair leaving the distance is at it (up to rounding) when it is searched for its
        # next contact: the separation is taken just beyond it, as for the blocking exit
        self._d2_out = self.d2 * (1.0 + 1e-9)
        self._intf = config.interference.mode != "none"
        self.one_sided = config.comm.exchange_timers == "robot"  # the fork's per-robot clocks
        self._ros = config.interference.mode == "ros"
        self._head_on = config.interference.head_on_avoidance == "orca"
        # beyond this box gap no pair event can happen
        self.reach = max(
            config.comm.range,
            config.interference.distance if self._intf else 0.0,
            config.interference.blocking_clearance if blocking.on else 0.0,
        )

    def handles(self) -> dict:
        """The event kinds it applies: exchanges and, with interference on, INTF (and APART)."""
        out = {EXCH: self.on_exchange}
        if self._intf:
            out[INTF] = self.on_interference
        if self.apart.on:
            out[APART] = self.on_apart
        return out

    def listens(self) -> dict:
        return {}

    def start(self, events, robots, pairs, failures) -> None:
        """A new episode's state (sim/state.py) and the failures' state (who works)."""
        self.ev, self.rob, self.pairs = events, robots, pairs
        self._alive = failures.alive

    def on_exchange(self, i: int, j: int, t: float, ver: int) -> None:
        """EXCH: pair i < j is in range with a timer run out (:meth:`exchange`)."""
        pairs = self.pairs
        if ver == pairs.pair_version[i][j]:
            pairs.pair_pending[i][j] -= 1
            self.exchange(i, j, t)

    def on_interference(self, h: int, l_: int, t: float, ver: int) -> None:
        """INTF: robot h (higher id) comes within the interference distance of robot l."""
        pairs = self.pairs
        if ver == pairs.pair_version[l_][h]:
            pairs.pair_pending[l_][h] -= 1
            if self.apart.on:
                self.apart.enter(h, l_, t)
                self.search_pair(l_, h)
            elif self._ros:
                self.ros_stop(h, t, l_)
            else:
                self.pause(h, t)

    def on_apart(self, h: int, l_: int, t: float, ver: int) -> None:
        """APART: robots h and l (lower id) are farther than the interference distance again."""
        pairs = self.pairs
        if ver == pairs.pair_version[l_][h]:
            pairs.pair_pending[l_][h] -= 1
            self.apart.exit(h, l_, t)
            self.search_pair(l_, h)

    def search_pair(self, i: int, j: int, gap: float | None = None) -> None:
        """(Re)search the first exchange and interference of pair i < j from now on.

        Pending events of the pair are invalidated (version bump).  A pair whose plans' bounding
        boxes are farther apart than both ranges cannot meet before either robot re-plans, so it
        is skipped after the bump (and the bump itself is skipped when nothing is pending).
        ``gap`` is that box gap when the caller has it (any value above the reach if it only
        knows the boxes are out of reach).
        """
        pairs = self.pairs
        dead = self._failing and not (self._alive[i] and self._alive[j])
        if dead and self._vanish:  # a robot out of the world: the pair has no events
            if pairs.pair_pending[i][j]:
                pairs.pair_version[i][j] += 1
                pairs.pair_pending[i][j] = 0
            return
        blocking = self.blocking
        blk = blocking.state
        blocked_by = blk.blocked_by
        if blocked_by[j] == i:
            blocking.schedule_unblock(j)
        elif blocked_by[i] == j:  # a follower in a single-lane passage (Blocking)
            blocking.schedule_unblock(i)
        if gap is None:
            boxes = self.rob.boxes
            bi, bj = boxes[i], boxes[j]
            gap = max(bi[0] - bj[1], bj[0] - bi[1], bi[2] - bj[3], bj[2] - bi[3])
        pending = pairs.pair_pending[i]
        versions = pairs.pair_version[i]
        apart = self.apart
        inside = apart.on and apart.state.inside[i][j]
        if gap > self.reach and not inside:
            if pending[j]:
                versions[j] += 1
                pending[j] = 0
            return
        cfg, rob = self.cfg, self.rob
        pv = versions[j] + 1
        versions[j] = pv
        pending[j] = 0
        ev = self.ev
        now = ev.now
        arrival = rob.arrival
        hi = arrival[i]  # min(T_i, T_j, duration)
        if arrival[j] < hi:
            hi = arrival[j]
        if cfg.duration < hi:
            hi = cfg.duration
        if hi < now:
            return
        links = pairs.links
        plan = rob.plan
        if gap <= cfg.comm.range and not dead:  # a failed robot exchanges nothing
            le = pairs.last_exchange  # one-sided: le[a][b] is robot a's clock for robot b
            last = min(le[i][j], le[j][i]) if self.one_sided else le[i][j]
            lo = last + cfg.comm.timeout
            if lo < now:
                lo = now
            if lo <= hi:
                tc = first_contact(plan[i], plan[j], lo, hi, self.r2)
                if tc is not None:
                    heappush(ev.heap, (tc, EXCH, i, j, next(ev.seq), pv))
                    pending[j] += 1
                    if links is not None:
                        pairs.link(i, j)
        lo_block = now
        yu = blk.yield_until
        if apart.on and (inside or gap <= cfg.interference.distance):
            # "until_apart" (sim/apart.py): inside, when the pair separates; else its first
            # contact, moving or not (the reference checks whenever the robot has a goal)
            tc = (
                first_apart(plan[j], plan[i], now, hi, self._d2_out)
                if inside
                else first_contact(plan[j], plan[i], now, hi, self.d2)
            )
            if tc is not None:
                heappush(ev.heap, (tc, APART if inside else INTF, j, i, next(ev.seq), pv))
                pending[j] += 1
                if links is not None:
                    pairs.link(i, j)
            if not inside and blocking.within_intf:  # a moving contact within the
                lo_block = INF if tc is None else tc  # (smaller) clearance is no earlier
        elif self._intf and gap <= cfg.interference.distance:
            lo = rob.last_pause[j] + cfg.interference.cooldown
            if lo < now:
                lo = now
            if yu[j] > lo:  # a robot yielding in a narrow passage ignores interference
                lo = yu[j]
            if lo <= hi:
                tc = first_contact(plan[j], plan[i], lo, hi, self.d2, moving_only=True)
                if tc is not None:
                    heappush(ev.heap, (tc, INTF, j, i, next(ev.seq), pv))
                    pending[j] += 1
                    if links is not None:
                        pairs.link(i, j)
                if lo == now and blocking.within_intf:
                    # the first moving contact within the clearance is no earlier than the
                    # first within the (larger) interference distance
                    lo_block = INF if tc is None else tc
        if yu[i] > lo_block or yu[j] > lo_block:  # no blocks while one yields
            lo_block = max(yu[i], yu[j])
        if (
            blocking.on
            and gap <= cfg.interference.blocking_clearance
            and blocked_by[j] < 0
            and not dead
            and lo_block <= hi
        ):
            tc = first_contact(plan[j], plan[i], lo_block, hi, blocking.c2, moving_only=True)
            if tc is not None:
                ev.push(tc, BLOCK, j, i, pv)
                pending[j] += 1
                pairs.link(i, j)
        if dead and blocking.on and gap <= cfg.interference.blocking_clearance:
            search_dead_block(blocking, i, j, hi)  # a halted robot blocks any id (sim/halted.py)
        if blocking.stall_p and blocked_by[j] == i and blk.stall_drawn[j] != blk.blocks[j]:
            # a collision: i moves closer than the two Stage discs to j, which it blocked
            tc = first_contact(plan[i], plan[j], now, hi, blocking.stall_d2, moving_only=True)
            if tc is not None:
                ev.push(tc, STALL, i, j, pv)
                pending[j] += 1
                pairs.link(i, j)

    def exchange(self, i: int, j: int, t: float) -> None:
        """Pair i < j is in range at t with a timer run out: exchange
        (:meth:`Exchanges.exchange`), then search again."""
        self.exchanges.exchange(i, j, t)
        self.search_pair(i, j)

    def refresh(self) -> None:
        """Search again every pair that involves a robot whose plan changed.

        From ``INDEX_FROM`` robots on, only the pairs a search can affect are visited (the
        result is the same as searching all of them, which the smaller teams do): robots whose
        plan boxes are within reach of the changed robot's box (a vectorised box test over all
        robots, :meth:`_near`), plus its *linked* partners, i.e. those with pending pair events
        (to invalidate) or in a blocking relation with it (to re-time the unblock).  Any other
        pair's search is a no-op (see :meth:`search_pair`).
        """
        dirty = self.rob.dirty
        if not dirty:
            return
        n = self.n
        search = self.search_pair
        if self.pairs.links is not None:
            pairs: dict[tuple[int, int], float] = {}  # pair -> its box gap (INF: out of reach)
            for d in dirty:
                near, gaps = self._near(d)
                for k, g in zip(near, gaps):
                    if k != d:
                        pairs[(k, d) if k < d else (d, k)] = g
                for k in self.pairs.links[d]:
                    pairs.setdefault((k, d) if k < d else (d, k), INF)
            dirty.clear()
            links, pend = self.pairs.links, self.pairs.pair_pending
            blocked = self.blocking.state.blocked_by
            for i, j in sorted(pairs):
                search(i, j, pairs[i, j])
                if not pend[i][j] and blocked[j] != i and blocked[i] != j:
                    links[i].discard(j)
                    links[j].discard(i)
            return
        if len(dirty) == 1:  # the box test of search_pair inlined: skip its no-op calls
            d = dirty.pop()
            boxes, reach = self.rob.boxes, self.reach
            pend, blocked = self.pairs.pair_pending, self.blocking.state.blocked_by
            x0, x1, y0, y1 = boxes[d]
            for k, b in enumerate(boxes):  # d's own box always passes the test
                if b[0] - x1 > reach or x0 - b[1] > reach or b[2] - y1 > reach or y0 - b[3] > reach:
                    if k < d:
                        if pend[k][d] or blocked[d] == k or blocked[k] == d:
                            search(k, d, INF)
                    elif pend[d][k] or blocked[k] == d or blocked[d] == k:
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
        gaps: the same box gap as :meth:`search_pair` (the same float operations), for all
        robots at once."""
        x0, x1, y0, y1 = self.rob.box_cols
        b = self.rob.boxes[d]
        gap = np.maximum(np.maximum(x0 - b[1], b[0] - x1), np.maximum(y0 - b[3], b[2] - y1))
        near = np.flatnonzero(gap <= self.reach)
        return near.tolist(), gap[near].tolist()

    def pause(self, h: int, t: float) -> None:
        """Interference ("pause"): robot h stops for ``interference_pause`` seconds at time t."""
        rob = self.rob
        if t >= rob.arrival[h] or t < rob.depart[h] or rob.cancelling[h]:
            return
        pause = self.cfg.interference.pause
        self.blocking.lose(h, t, t + pause)
        rob.plan[h] = insert_pause(rob.plan[h], t, pause)
        rob.leg_arcs[h] = _arc_pause(rob.leg_arcs[h], t, pause)
        rob.arrival[h] += pause
        t_s, s_s, seg_len, seg_t = rob.seg[h]
        if t >= t_s:  # the rest of the trapezoid runs ``pause`` s later (for cancel's speed)
            rob.seg[h] = (t_s + pause, s_s, seg_len, seg_t)
        self._replanned(h, t, rob.leg_end[h], ARRIVE)

    def ros_stop(self, h: int, t: float, l_: int | None = None) -> None:
        """Interference ("ros", PatrolAgent::do_interference_behavior): robot h cancels its
        goal, decelerates to rest at ``accel``, waits ``interference_pause`` (plus, under
        ``head_on_avoidance="orca"``, :func:`~patrol_env.sim.head_on.head_on_extra` against
        robot ``l_``), then re-accelerates
        toward the same goal from rest (a new trapezoid over the remaining path); after
        ``interference_resend_limit`` resends on this leg it abandons the leg instead (ABORT).

        The braking covers ``v^2 / (2 accel)`` of path in ``v / accel`` seconds (``v`` the true
        trapezoid speed at t), at a constant rate like every other piece of motion.
        """
        rob = self.rob
        if t >= rob.arrival[h] or t < rob.depart[h] or rob.cancelling[h]:
            return
        cfg = self.cfg
        arcs = rob.leg_arcs[h]
        s = arc_at(arcs, t)
        tb, brake_len = brake(rob, cfg, h, t, s)
        end = rob.leg_end[h]
        kept = []  # the plan and arc pieces only need to cover [t, ...) from now on
        if tb > 0.0:
            kept.append((t, t + tb, s, s + brake_len))
            rob.braking[h] = kept[0]
        s_stop = s + brake_len
        t2 = t + tb + cfg.interference.pause
        if self._head_on and l_ is not None:
            blocking = self.blocking
            extra = head_on_extra(rob, blocking.graph.cost, blocking.lane_edges, h, l_, t)
            if extra > 0.0:  # after the stop, or after the wait for l if l then blocks h
                t2 += extra
                if blocking.on:
                    blocking.state.head_on_owed[h] = (l_, extra, rob.depart[h])
        if t2 > t + tb:
            kept.append((t + tb, t2, s_stop, s_stop))
        rob.leg_stops[h] += 1
        before = rob.arrival[h]
        if rob.leg_stops[h] > cfg.interference.resend_limit:
            kind, reach = ABORT, s_stop
            rob.arrival[h] = t2
            self.blocking.lose(h, t, t2)
        else:
            kind, reach = ARRIVE, end
            tt = travel_time(end - s_stop, cfg.motion.speed, cfg.motion.accel)
            if tt > 0.0:
                kept.append((t2, t2 + tt, s_stop, end))
            rob.seg[h] = (t2, s_stop, end - s_stop, tt)
            rob.arrival[h] = t2 + tt
            self.blocking.lose(h, before, rob.arrival[h])
        rob.leg_arcs[h] = kept
        xys, cum = rob.leg_xys[h], rob.leg[h][1]
        plan = arc_plan(kept, xys, cum)
        plan.append((rob.arrival[h], INF, *point_at(xys, cum, kept[-1][3]), 0.0, 0.0))
        rob.plan[h] = plan
        self._replanned(h, t, reach, kind)

    def _replanned(self, h: int, t: float, reach: float, kind: int) -> None:
        """Book an interference of robot h at t and re-issue its pass events (path points in
        (arc now, ``reach``)) and its end event (ARRIVE or ABORT) for the new plan."""
        rob = self.rob
        rob.last_pause[h] = t
        rob.interference[h] += 1
        self._replanned_sig.send(h, t, reach, kind)


def _arc_pause(
    arcs: list[tuple[float, float, float, float]], t: float, pause: float
) -> list[tuple[float, float, float, float]]:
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
