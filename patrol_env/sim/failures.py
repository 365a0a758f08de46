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

The part handles ``FAIL`` and ``REVIVE`` under every motion backend; it sends ``failed`` (the
contact rules let go of the robot) and ``lanes_changed`` (routes go round the single-lane
passages with a halted robot inside).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from patrol_env.sim.events import FAIL, REVIVE, Signals
from patrol_env.sim.legs import rest_at
from patrol_env.sim.motion import INF, arc_at, bbox, position
from patrol_env.sim.streams import FAILURES, child_stream

#: the event kinds the part applies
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

    def __init__(self, graph, config, lane_edges: frozenset, signals: Signals) -> None:
        """``lane_edges``: the single-lane edges (a < b) a halted robot closes
        (:attr:`Blocking.lane_edges`)."""
        self.graph = graph
        self.cfg = config
        self.n = config.n_robots
        self.lane_edges = lane_edges
        self._failed, self._lanes_changed = signals.failed, signals.lanes_changed
        self._one_sided = config.comm.exchange_timers == "robot"  # per-robot exchange clocks
        self._fail_scale = 3600.0 / config.faults.rate if config.faults.rate > 0.0 else INF
        self._revive_after = config.faults.recovery_time
        self.state: FailureState | None = None

    def handles(self) -> dict:
        """The event kinds it applies."""
        return {FAIL: self.on_fail, REVIVE: self.on_revive}

    def listens(self) -> dict:
        return {}

    def start(self, rng, events, world, robots, pairs) -> None:
        """A new episode: everyone works; the failure events are pushed.  The random lifetimes
        come from their own named child stream (:mod:`patrol_env.sim.streams`, made only when
        ``failure_rate`` > 0), so turning failures on or off changes no other draw."""
        self.ev, self.world, self.rob, self.pairs = events, world, robots, pairs
        n = self.n
        if self.state is not None and self.state.closed:  # the plain routes again
            self._lanes_changed.send({})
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

    def on_fail(self, a: int, b: int, t: float, ver: int) -> None:
        """FAIL: ``b`` = 0 scheduled, 1 random with lifetime version ``ver``."""
        if self.state.alive[a] and (b == 0 or ver == self.state.life[a]):
            self.fail(a, t)

    def on_revive(self, a: int, b: int, t: float, ver: int) -> None:
        """REVIVE: failed robot a comes back."""
        if not self.state.alive[a]:
            self._revive(a, t)

    def fail(self, i: int, t: float) -> None:
        """Robot i fails at t: it halts where it is (module docstring)."""
        rob = self.rob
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
                rob.rest[i] = rest_at(rob, i, s)
            rob.distance[i] += s
            rob.abandoned[i] = True
        r = rob.rest[i]  # None: at a vertex
        e = None if r is None else ((r[0], r[1]) if r[0] < r[1] else (r[1], r[0]))
        if e is not None and e in self.lane_edges and 0.0 < r[2] < float(self.graph.cost[e]):
            self.state.halted_lane[i] = e
            self._close(e, +1)
        rob.travel[i] = 0.0
        rob.messages[i] = 0
        rob.extra_wait[i] = 0.0
        rob.cancelling[i] = False
        rob.braking[i] = None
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
        self._failed.send(i, t)  # the contact rules let go of it (Blocking, UntilApart)
        rob.dirty.add(i)
        if self._revive_after is not None:
            self.ev.push(t + self._revive_after, REVIVE, i, 0, 0)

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
            self._lanes_changed.send(closed)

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
            if self._one_sided:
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
