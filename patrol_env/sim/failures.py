"""Robot failures: the team loses robots, and may get them back (a mixin of PatrolSim;
docs/model.md, "Robot failures").

A failure of robot i at time t (``FAIL``: a scheduled ``(t, i)`` of ``failures``, or the end of
an exponential lifetime of mean ``3600 / failure_rate`` s drawn from the failures' own child
stream of the episode generator) halts it at once where it stands at t: its plan becomes a stop
with no end at its position, every pending event of the robot is dropped (its version is
bumped), it leaves ``pending``, and it neither visits, measures, decides nor exchanges beliefs
again while failed.  Its beliefs freeze and keep counting in the belief metrics.

``failure_mode="stop"``: the halted robot stays a physical obstacle: it blocks any moving robot
that comes within ``blocking_clearance`` (whatever the ids: it waits for nobody, so no cycle of
waits can form), in a narrow passage too, and lower-id contacts still count interference for a
higher-id robot that comes within ``interference_distance`` of it.  Robots already blocked by it
stay blocked (with ``recovery`` they run move_base's recovery behaviours as usual).
``failure_mode="vanish"``: the robot leaves the world: its pairs are no longer searched at all,
and robots waiting for it go on after ``blocking_resume_delay``.

With ``recovery_time`` the robot comes back (``REVIVE``) ``recovery_time`` s after failing,
where it halted, with its software restarted: its beliefs reset to unknown (0), its own
exchange clocks restart, and it must decide (it joins ``pending``) from where it stands.
"""

from __future__ import annotations

import numpy as np

from patrol_env.maps.graph import _all_pairs
from patrol_env.sim.events import BLOCK, FAIL, REVIVE, UNBLOCK
from patrol_env.sim.motion import INF, arc_at, bbox, first_contact, first_exit, position
from patrol_env.sim.streams import FAILURES, child_stream

#: the event kinds :meth:`Failures._failure_event` applies
FAILURE_EVENTS = frozenset((FAIL, REVIVE))

#: metres added to a single-lane edge with a halted robot inside when a route is chosen: the
#: planners go round it wherever the map allows (docs/model.md, "Robot failures")
BLOCKED_PENALTY = 1.0e6


class Failures:
    """Robot failures and recoveries (state lives on PatrolSim; module docstring)."""

    def _init_failures(self, config) -> None:
        """Setup: whether failures are on, their mode and recovery time."""
        self._failing = bool(config.failures) or config.failure_rate > 0.0
        self._vanish = config.failure_mode == "vanish"
        self._fail_scale = 3600.0 / config.failure_rate if config.failure_rate > 0.0 else INF
        self._revive_after = config.recovery_time
        self._closed: dict[tuple[int, int], int] = {}  # lane edge -> robots halted inside it
        self._route_dist, self._route_hop = self.graph.dist, self.graph.next_hop

    def _reset_failures(self, rng) -> None:
        """Episode state: everyone works; the failure events are pushed.  The random lifetimes
        come from their own named child stream (:mod:`patrol_env.sim.streams`, made only when
        ``failure_rate`` > 0), so turning failures on or off changes no other draw."""
        n = self.n
        self.alive = [True] * n
        self.failed_at = [INF] * n
        self.failure_log: list[tuple[float, int, str]] = []
        self.robot_failures = 0
        self._life = [0] * n  # version of each robot's pending random failure
        # the single-lane edge (a < b) a halted robot stands inside (it closes it), else None
        self._halted_lane: list[tuple[int, int] | None] = [None] * n
        if self._closed:  # the previous episode closed passages: the plain routes again
            self._closed.clear()
            self._reroute()
        self._fail_rng = child_stream(rng, FAILURES) if self._fail_scale < INF else None
        for t, i in self.cfg.failures:
            self._push(float(t), FAIL, i, 0, 0)
        if self._fail_rng is not None:
            for i, life in enumerate(self._fail_rng.exponential(self._fail_scale, n).tolist()):
                self._push(life, FAIL, i, 1, 0)

    def robots_remaining(self) -> int:
        """Robots working now."""
        return sum(self.alive)

    def _failure_event(self, kind: int, a: int, b: int, t: float, ver: int) -> None:
        """Apply a FAIL (``b`` = 0 scheduled, 1 random with lifetime version ``ver``) or a
        REVIVE event popped by ``PatrolSim.advance``."""
        if kind == FAIL:
            if self.alive[a] and (b == 0 or ver == self._life[a]):
                self._fail(a, t)
        elif not self.alive[a]:
            self._revive(a, t)

    def _fail(self, i: int, t: float) -> None:
        """Robot i fails at t: it halts where it is (module docstring)."""
        self.alive[i] = False
        self.failed_at[i] = t
        self.failure_log.append((t, i, "fail"))
        self.robot_failures += 1
        self._life[i] += 1  # its pending random failure is void
        if i in self.pending:  # at a decision point: it stands where it arrived
            self.pending.remove(i)
        elif self.leg_arcs[i]:  # on a leg (travelling, waiting, blocked): it rests there
            s = arc_at(self.leg_arcs[i], t)
            if s > 0.0 or self.leg[i][0][0] < 0:  # else still at the vertex it leaves
                self.rest[i] = self.rest_at(i, s)
            self.distance[i] += s
            self.abandoned[i] = True
        r = self.rest[i]  # None: at a vertex
        e = None if r is None else ((r[0], r[1]) if r[0] < r[1] else (r[1], r[0]))
        if e is not None and e in self.lane_edges and 0.0 < r[2] < float(self.graph.cost[e]):
            self._halted_lane[i] = e
            self._close(e, +1)
        self.travel[i] = 0.0
        self.messages[i] = 0
        self.extra_wait[i] = 0.0
        self.cancelling[i] = False
        self.braking[i] = None
        self.yield_until[i] = -INF
        if self.blocked_by[i] >= 0:  # its wait so far counts as lost (Blocking._lose)
            self._lose(i, self.block_since[i], t)
            self.blocked_by[i] = -1
        self.block_version[i] += 1
        x, y = position(self.plan[i], t)
        self.plan[i] = [(t, INF, x, y, 0.0, 0.0)]
        self.leg_arcs[i] = [(t, INF, 0.0, 0.0)]
        self.leg[i] = ([self.vertex[i]], [0.0])
        self.leg_xys[i] = [(x, y)]
        self.depart[i] = INF  # never moving, never blocked, never travelling
        self.arrival[i] = INF
        self.boxes[i] = bbox(self.plan[i])
        if self._box_cols is not None:
            self._box_cols[:, i] = self.boxes[i]
        self.version[i] += 1  # its ARRIVE, PASS and ABORT events are void
        if self._vanish:
            self._leave_world(i, t)
        self._dirty.add(i)
        if self._revive_after is not None:
            self._push(t + self._revive_after, REVIVE, i, 0, 0)

    def _search_dead_block(self, i: int, j: int, hi: float) -> None:
        """Pair i < j, one of them halted (``failure_mode="stop"``) inside a single-lane
        passage (elsewhere it is passed, docs/model.md "Robot failures"): the first time the
        other, moving on that passage's edge, comes within ``blocking_clearance`` of the halted one's stop pushes a ``BLOCK``
        of the mover by the halted robot, whatever their ids (a halted robot waits for nobody,
        so no cycle of waits forms).  A mover already within the clearance is blocked only
        while it gets closer: moving away, it is searched again from where it is out."""
        if self.alive[i] == self.alive[j]:
            return
        h, d = (i, j) if self.alive[i] else (j, i)
        lane = self._halted_lane[d]
        if lane is None or self.blocked_by[h] >= 0:
            return  # elsewhere the others pass it, as move_base plans round an obstacle
        now = self.now
        lo = now if self.yield_until[h] <= now else self.yield_until[h]
        if lo > hi:
            return
        x, y = self.plan[d][0][2], self.plan[d][0][3]
        plan = self.plan[h]
        tc = _halted_contact(plan, x, y, lo, hi, self._c2)
        while tc is not None:  # a contact counts only on the halted robot's own lane edge
            a, b, _ = self.rest_at(h, arc_at(self.leg_arcs[h], tc))
            if ((a, b) if a < b else (b, a)) == lane:
                self._push(tc, BLOCK, h, d, self.pair_version[i][j])
                self._pair_pending[i][j] += 1
                self._link(i, j)
                return
            nxt = next((p[1] for p in plan if p[0] <= tc < p[1]), INF)  # the next piece
            tc = _halted_contact(plan, x, y, nxt, hi, self._c2) if nxt <= hi else None

    def _leave_world(self, i: int, t: float) -> None:
        """``failure_mode="vanish"``: robots waiting for i go on after the resume delay, and
        the 2014 interference count forgets the pairs i was within the distance of."""
        for k in range(self.n):
            if self.blocked_by[k] == i:
                self.block_fixed[k] = True
                self.block_exit[k] = t
                self.block_version[k] += 1
                self._push(t + self.cfg.blocking_resume_delay, UNBLOCK, k, i, self.block_version[k])
            if self._apart:
                lo, hi = (k, i) if k < i else (i, k)
                if k != i and self._inside[lo][hi]:
                    self._inside[lo][hi] = False
                    self._near_lower[hi] -= 1
                    if self._near_lower[hi] == 0:
                        self._counted[hi] = False

    def _close(self, e: tuple[int, int], k: int) -> None:
        """One more (k = +1) or one fewer (k = -1) halted robot inside lane edge ``e``: the
        planners' routes avoid the edges with one (``BLOCKED_PENALTY``)."""
        was = e in self._closed
        c = self._closed.get(e, 0) + k
        if c > 0:
            self._closed[e] = c
        else:
            self._closed.pop(e, None)
        if was != (e in self._closed):
            self._reroute()

    def _reroute(self) -> None:
        """The routes every new leg takes (LegPlanner.route): the graph's shortest paths, with
        ``BLOCKED_PENALTY`` metres added to each closed lane edge for the choice of route only
        (a leg through one still has its true length); the route caches are emptied."""
        g = self.graph
        if self._closed:
            cost = np.array(g.cost)
            for a, b in self._closed:
                cost[a, b] += BLOCKED_PENALTY
                cost[b, a] += BLOCKED_PENALTY
            self._route_dist, _, self._route_hop = _all_pairs(cost, list(g.neighbors))
        else:
            self._route_dist, self._route_hop = g.dist, g.next_hop
        self._paths.clear()
        self._boxes.clear()
        self._shapes.clear()

    def _revive(self, i: int, t: float) -> None:
        """Robot i comes back at t where it halted, restarted: unknown beliefs, fresh exchange
        clocks, and a decision to take (it joins ``pending``)."""
        self.alive[i] = True
        self.failed_at[i] = INF
        if self._halted_lane[i] is not None:
            self._close(self._halted_lane[i], -1)
        self._halted_lane[i] = None
        self.failure_log.append((t, i, "recover"))
        old = self.beliefs[i].copy()
        if old.any():
            self.beliefs[i] = 0
            self.tracker.changed(i, old, t)
        le = self.last_exchange
        for k in range(self.n):
            if self._one_sided:
                le[i][k] = -INF
            else:
                le[min(i, k)][max(i, k)] = -INF
        self.depart[i] = t
        self.arrival[i] = t
        self.leg_arcs[i] = []
        self.pending.append(i)
        self.pending.sort()
        self._dirty.add(i)
        if self._fail_rng is not None:  # a new lifetime from now (memoryless)
            self._push(
                t + float(self._fail_rng.exponential(self._fail_scale)), FAIL, i, 1, self._life[i]
            )


def _halted_contact(plan: list, x: float, y: float, lo: float, hi: float, r2: float):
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
