"""Robot failures: the team loses robots, and may get them back (the ``failures`` part of
PatrolSim; docs/model.md, "Robot failures").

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
stay blocked (with ``planner_recovery`` they run move_base's recovery behaviours as usual).
``failure_mode="vanish"``: the robot leaves the world: its pairs are no longer searched at all,
and robots waiting for it go on after ``blocking_resume_delay``.

With ``failure_recovery_time`` the robot comes back (``REVIVE``) that many s after failing,
where it halted, with its software restarted: its beliefs reset to unknown (0), its own
exchange clocks restart, and it must decide (it joins ``pending``) from where it stands.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from patrol_env.sim.events import BLOCK, FAIL, REVIVE, UNBLOCK
from patrol_env.sim.motion import INF, arc_at, bbox, first_contact, first_exit, position
from patrol_env.sim.streams import FAILURES, child_stream

#: the event kinds :meth:`Failures.event` applies
FAILURE_EVENTS = frozenset((FAIL, REVIVE))


@dataclass(eq=False)
class FailureState:
    """Who works, when each failed, and the random lifetimes' stream of one episode."""

    alive: list[bool]
    failed_at: list[float]  # INF: working
    failure_log: list[tuple[float, int, str]] = field(default_factory=list)
    robot_failures: int = 0
    life: list[int] = None  # version of each robot's pending random failure
    rng: object = None  # the failures' child stream (failure_rate > 0), else None
    # the single-lane edge (a < b) a halted robot stands inside (it closes it), else None
    halted_lane: list[tuple[int, int] | None] = None
    closed: dict[tuple[int, int], int] = field(default_factory=dict)  # lane edge -> halted robots


class Failures:
    """Robot failures and recoveries (module docstring): set up from the config once, their
    :class:`FailureState` made at each reset (:meth:`start`)."""

    def __init__(self, graph, config) -> None:
        self.graph = graph
        self.cfg = config
        self.n = config.n_robots
        self.failing = bool(config.faults.schedule) or config.faults.rate > 0.0
        self.vanish = config.faults.mode == "vanish"
        self._fail_scale = 3600.0 / config.faults.rate if config.faults.rate > 0.0 else INF
        self._revive_after = config.faults.recovery_time
        self.state: FailureState | None = None

    def connect(self, legs, contacts, blocking, apart) -> None:
        """The parts it calls (set once)."""
        self.legs, self.contacts, self.blocking, self.apart = legs, contacts, blocking, apart

    def start(self, rng, events, world, robots, pairs) -> None:
        """A new episode: everyone works; the failure events are pushed.  The random lifetimes
        come from their own named child stream (:mod:`patrol_env.sim.streams`, made only when
        ``failure_rate`` > 0), so turning failures on or off changes no other draw."""
        self.ev, self.world, self.rob, self.pairs = events, world, robots, pairs
        n = self.n
        if self.state is not None and self.state.closed:  # the plain routes again
            self.legs.reroute({})
        self.state = st = FailureState([True] * n, [INF] * n, life=[0] * n, halted_lane=[None] * n)
        st.rng = child_stream(rng, FAILURES) if self._fail_scale < INF else None
        for t, i in self.cfg.faults.schedule:
            events.push(float(t), FAIL, i, 0, 0)
        if st.rng is not None:
            for i, life in enumerate(st.rng.exponential(self._fail_scale, n).tolist()):
                events.push(life, FAIL, i, 1, 0)

    def robots_remaining(self) -> int:
        """Robots working now."""
        return sum(self.state.alive)

    def event(self, kind: int, a: int, b: int, t: float, ver: int) -> None:
        """Apply a FAIL (``b`` = 0 scheduled, 1 random with lifetime version ``ver``) or a
        REVIVE event popped by ``PatrolSim.advance``."""
        if kind == FAIL:
            if self.state.alive[a] and (b == 0 or ver == self.state.life[a]):
                self.fail(a, t)
        elif not self.state.alive[a]:
            self._revive(a, t)

    def fail(self, i: int, t: float) -> None:
        """Robot i fails at t: it halts where it is (module docstring)."""
        rob = self.rob
        blk = self.blocking.state
        self.state.alive[i] = False
        self.state.failed_at[i] = t
        self.state.failure_log.append((t, i, "fail"))
        self.state.robot_failures += 1
        self.state.life[i] += 1  # its pending random failure is void
        if i in rob.pending:  # at a decision point: it stands where it arrived
            rob.pending.remove(i)
        elif rob.leg_arcs[i]:  # on a leg (travelling, waiting, blocked): it rests there
            s = arc_at(rob.leg_arcs[i], t)
            if s > 0.0 or rob.leg[i][0][0] < 0:  # else still at the vertex it leaves
                rob.rest[i] = self.legs.rest_at(i, s)
            rob.distance[i] += s
            rob.abandoned[i] = True
        r = rob.rest[i]  # None: at a vertex
        e = None if r is None else ((r[0], r[1]) if r[0] < r[1] else (r[1], r[0]))
        if (
            e is not None
            and e in self.blocking.lane_edges
            and 0.0 < r[2] < float(self.graph.cost[e])
        ):
            self.state.halted_lane[i] = e
            self._close(e, +1)
        rob.travel[i] = 0.0
        rob.messages[i] = 0
        rob.extra_wait[i] = 0.0
        rob.cancelling[i] = False
        rob.braking[i] = None
        blk.yield_until[i] = -INF
        if blk.blocked_by[i] >= 0:  # its wait so far counts as lost (Blocking.lose)
            self.blocking.lose(i, blk.block_since[i], t)
            blk.blocked_by[i] = -1
        blk.block_version[i] += 1
        x, y = position(rob.plan[i], t)
        rob.plan[i] = [(t, INF, x, y, 0.0, 0.0)]
        rob.leg_arcs[i] = [(t, INF, 0.0, 0.0)]
        rob.leg[i] = ([rob.vertex[i]], [0.0])
        rob.leg_xys[i] = [(x, y)]
        rob.depart[i] = INF  # never moving, never blocked, never travelling
        rob.arrival[i] = INF
        rob.boxes[i] = bbox(rob.plan[i])
        if rob.box_cols is not None:
            rob.box_cols[:, i] = rob.boxes[i]
        rob.version[i] += 1  # its ARRIVE, PASS and ABORT events are void
        if self.vanish:
            self._leave_world(i, t)
        rob.dirty.add(i)
        if self._revive_after is not None:
            self.ev.push(t + self._revive_after, REVIVE, i, 0, 0)

    def search_dead_block(self, i: int, j: int, hi: float) -> None:
        """Pair i < j, one of them halted (``failure_mode="stop"``) inside a single-lane
        passage (elsewhere it is passed, docs/model.md "Robot failures"): the first time the
        other, moving on that passage's edge, comes within ``blocking_clearance`` of the halted
        one's stop pushes a ``BLOCK`` of the mover by the halted robot, whatever their ids (a
        halted robot waits for nobody, so no cycle of waits forms).  A mover already within
        the clearance is blocked only while it gets closer: moving away, it is searched again
        from where it is out."""
        blk, st, rob = self.blocking.state, self.state, self.rob
        if st.alive[i] == st.alive[j]:
            return
        h, d = (i, j) if st.alive[i] else (j, i)
        lane = st.halted_lane[d]
        if lane is None or blk.blocked_by[h] >= 0:
            return  # elsewhere the others pass it, as move_base plans round an obstacle
        now = self.ev.now
        lo = now if blk.yield_until[h] <= now else blk.yield_until[h]
        if lo > hi:
            return
        x, y = rob.plan[d][0][2], rob.plan[d][0][3]
        plan = rob.plan[h]
        c2 = self.blocking.c2
        tc = _halted_contact(plan, x, y, lo, hi, c2)
        while tc is not None:  # a contact counts only on the halted robot's own lane edge
            a, b, _ = self.legs.rest_at(h, arc_at(rob.leg_arcs[h], tc))
            if ((a, b) if a < b else (b, a)) == lane:
                self.ev.push(tc, BLOCK, h, d, self.pairs.pair_version[i][j])
                self.pairs.pair_pending[i][j] += 1
                self.contacts.link(i, j)
                return
            nxt = next((p[1] for p in plan if p[0] <= tc < p[1]), INF)  # the next piece
            tc = _halted_contact(plan, x, y, nxt, hi, c2) if nxt <= hi else None

    def _leave_world(self, i: int, t: float) -> None:
        """``failure_mode="vanish"``: robots waiting for i go on after the resume delay, and
        the 2014 interference count forgets the pairs i was within the distance of."""
        near, blk = self.apart.state, self.blocking.state
        for k in range(self.n):
            if blk.blocked_by[k] == i:
                blk.block_fixed[k] = True
                blk.block_exit[k] = t
                blk.block_version[k] += 1
                self.ev.push(
                    t + self.cfg.interference.blocking_resume_delay,
                    UNBLOCK,
                    k,
                    i,
                    blk.block_version[k],
                )
            if near is not None:
                lo, hi = (k, i) if k < i else (i, k)
                if k != i and near.inside[lo][hi]:
                    near.inside[lo][hi] = False
                    near.near_lower[hi] -= 1
                    if near.near_lower[hi] == 0:
                        near.counted[hi] = False

    def _close(self, e: tuple[int, int], k: int) -> None:
        """One more (k = +1) or one fewer (k = -1) halted robot inside lane edge ``e``: the
        planners' routes avoid the edges with one (LegPlanner.reroute)."""
        closed = self.state.closed
        was = e in closed
        c = closed.get(e, 0) + k
        if c > 0:
            closed[e] = c
        else:
            closed.pop(e, None)
        if was != (e in closed):
            self.legs.reroute(closed)

    def _revive(self, i: int, t: float) -> None:
        """Robot i comes back at t where it halted, restarted: unknown beliefs, fresh exchange
        clocks, and a decision to take (it joins ``pending``)."""
        rob = self.rob
        st = self.state
        st.alive[i] = True
        st.failed_at[i] = INF
        if st.halted_lane[i] is not None:
            self._close(st.halted_lane[i], -1)
        st.halted_lane[i] = None
        self.state.failure_log.append((t, i, "recover"))
        old = self.world.beliefs[i].copy()
        if old.any():
            self.world.beliefs[i] = 0
            self.world.tracker.changed(i, old, t)
        le = self.pairs.last_exchange
        for k in range(self.n):
            if self.contacts.one_sided:
                le[i][k] = -INF
            else:
                le[min(i, k)][max(i, k)] = -INF
        rob.depart[i] = t
        rob.arrival[i] = t
        rob.leg_arcs[i] = []
        rob.pending.append(i)
        rob.pending.sort()
        rob.dirty.add(i)
        if self.state.rng is not None:  # a new lifetime from now (memoryless)
            self.ev.push(
                t + float(self.state.rng.exponential(self._fail_scale)),
                FAIL,
                i,
                1,
                self.state.life[i],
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
