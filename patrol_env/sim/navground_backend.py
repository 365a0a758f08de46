"""The navground backend: robots as discs moved by navground through the map's walls.

Under ``backend="navground"`` this part replaces the event simulator's motion and contact
search (:mod:`~patrol_env.sim.legs` timing, :mod:`~patrol_env.sim.contacts` closed-form
search, :mod:`~patrol_env.sim.blocking`, the interference rules); the episode state, the
visits, perception, belief exchanges and their loss, anomalies, failures and the metrics are
the event simulator's own (docs/architecture.md, "The motion backend seam").

The world (navground 0.7, ``navground.sim.World``): the map's walls
(:func:`patrol_env.maps.walls.walls_of`) as line obstacles, one agent per robot: a disc of
``stage_radius`` (Stage's 0.225 m robot), the costmap's extra ``costmap_robot_radius -
stage_radius`` as the behaviour's safety margin, two-wheel differential drive with torque
limits (``2WDiffDyn``: ``speed`` m/s forward, ``turn_rate`` rad/s, ``accel`` m/s^2 and, when
``turn_accel`` > 0, that angular acceleration), the local behaviour ``local_planner`` and
the other robots sensed within ``SENSING_RANGE`` (the costmap's obstacle_range).

A decision gives the robot the graph's shortest route (:meth:`LegPlanner.route`) and, as its
global plan, the planned paths of the route's edges (:func:`patrol_env.maps.plans.edge_plans`,
straight edges for a map without an occupancy image).  The robot departs after the event
simulator's departure wait without the turn (bodies turn by themselves): ``decision_delay``,
``message_delay`` per message, its extra wait, the start jitter at the first decision.  It
steers for one waypoint at a time and takes the next one within ``WAYPOINT_SWITCH`` metres or
once past it (along the segment to it); a
vertex of the route is passed with its waypoint.

:meth:`NavgroundMotion.advance` steps the world at ``CONTROL_PERIOD`` (move_base's 5 Hz
controller) and after each step reads the positions: a robot within ``goal_tolerance`` of its
goal arrives (a visit; it must decide); pairs within ``comm_range`` whose exchange timer has
run out exchange beliefs (:meth:`Exchanges.exchange`); a pair coming within
``interference_distance`` counts one interference for the higher id if it moves (the
reference monitor's count); a travelling robot that has not moved ``PROGRESS`` metres for
``planner_patience`` s (nor turned ``TURN_PROGRESS`` rad) is stuck.  With ``recovery`` (the
ros presets) the controller layer runs as the event model's (docs/model.md, "The navground
backend"): move_base's four recovery behaviours, each after another
``planner_patience`` without progress and each a new global plan from where the robot stands
(the walls rasterised at ``REPLAN_RESOLUTION`` and inflated as the global costmap,
:mod:`patrol_env.maps.plans`), then the abort, PatrolAgent's back-up (``backup_time``
standing) and the goal resent, one of the leg's ``interference_resend_limit`` resends; past
them the leg is abandoned (no visit, it decides again where it stands).  Without ``recovery``
a stuck robot gets one new plan and, stuck again on the same leg, abandons it.  A collision
(two discs that overlapped in a step) stalls both robots with ``stall_probability``, for the
stall time of ``stall_mode``, then both abandon.  The simulator's events (anomalies,
failures) are applied in time order between the steps, through the simulator's dispatch table.  Deterministic: the world is a pure
function of the walls, the start poses and the decisions; the episode generator draws only
what the event simulator draws (start jitter, sensor, losses, failures, stalls).
"""

from __future__ import annotations

import math

import numpy as np

from patrol_env.sim.events import ABORT, TRUTH, SimError
from patrol_env.sim.failures import FAILURE_EVENTS
from patrol_env.sim.legs import check_goal
from patrol_env.sim.motion import INF
from patrol_env.sim.navground_bodies import (
    CONTROL_PERIOD,
    MIN_GOAL_TOLERANCE,
    PROGRESS,
    TURN_PROGRESS,
    WAYPOINT_SWITCH,
    Replanner,
    make_agent,
    make_world,
    navground,
    start_points,
)
from patrol_env.sim.navground_contacts import contacts, interference_stop, meet
from patrol_env.sim.navground_controller import (
    backed_up,
    collide,
    new_plan,
    recovery_step,
    replan,
    stalled,
)

#: the squared waypoint switch distance
SWITCH2 = WAYPOINT_SWITCH * WAYPOINT_SWITCH


def _angle(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class NavgroundMotion:
    """The motion and contact part of PatrolSim under ``backend="navground"``."""

    # contacts and meetings from positions (sim/navground_contacts.py)
    _contacts, _meet, _interference_stop = contacts, meet, interference_stop
    # the controller layer: recovery, back-up, resends, stalls (sim/navground_controller.py)
    _recovery_step, _backed_up, collide, _stalled = recovery_step, backed_up, collide, stalled
    _new_plan, _replan = new_plan, replan

    def __init__(self, sim) -> None:
        from patrol_env.maps.graph import MapError
        from patrol_env.maps.plans import edge_plans
        from patrol_env.maps.walls import walls_of

        self.core, self.nsim = navground()
        self.sim = sim
        graph, cfg = sim.graph, sim.cfg
        self.cfg, self.graph, self.n = cfg, graph, sim.n
        self.walls = walls_of(graph)  # MapError when the map has no floor plan
        try:
            plans = edge_plans(graph)
        except MapError:
            plans = {}
        self.edge_points: dict[tuple[int, int], list[tuple[float, float]]] = {}
        for u in range(graph.n_vertices):
            for v in graph.neighbors[u]:
                p = plans.get((u, int(v)))
                pts = p["points"] if p is not None and p["points"] else None
                if pts is None:
                    pts = [tuple(graph.pos[u]), tuple(graph.pos[v])]
                self.edge_points[(u, int(v))] = [(float(x), float(y)) for x, y in pts]
        self.tol = max(cfg.motion.goal_tolerance, MIN_GOAL_TOLERANCE)
        self.tol2 = self.tol * self.tol
        self.intf = cfg.interference.mode  # the controller rule on a meeting
        self.r2 = cfg.comm.range**2
        self.d2 = cfg.interference.distance**2
        self.touch2 = (2.0 * cfg.motion.stage_radius) ** 2
        self.recover = (
            cfg.interference.planner_recovery
        )  # move_base's recovery cycle, the abort and the back-up
        self.world = None
        self.replanner = Replanner(self.walls, graph.pos)

    # ------------------------------------------------------------------------------------------
    def start(self, rng) -> None:
        """A new episode: a new world with every robot at rest on its start vertex."""
        sim = self.sim
        self.rob, self.ev, self.pairs = sim.robots, sim.events, sim.pairs
        starts = start_points(self.graph.pos, sim.start_vertices, self.cfg.motion.stage_radius)
        self.agents = [
            make_agent(self.core, self.nsim, self.cfg, i, x, y) for i, (x, y) in enumerate(starts)
        ]
        self.world = make_world(self.nsim, self.walls, self.agents)
        n = self.n
        self.xs = [x for x, _ in starts]
        self.ys = [y for _, y in starts]
        self.goal_xy = list(zip(self.xs, self.ys))
        self.way: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self.way_vertex: list[dict[int, int]] = [{} for _ in range(n)]
        self.way_k = [0] * n
        self.targeted = [False] * n  # the behaviour has the current waypoint as its target
        self.odometer = [0.0] * n
        self.mark = [(0.0, 0.0, 0.0, 0.0)] * n  # (time, x, y, heading) of the last progress
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        self.pair_list = ([p[0] for p in pairs], [p[1] for p in pairs])
        self.pair_i, self.pair_j = (np.array(c, dtype=np.intp) for c in self.pair_list)
        self.near = np.zeros(len(pairs), dtype=bool)  # pairs within interference_distance
        self.touching = np.zeros(len(pairs), dtype=bool)  # pairs closer than two radii
        #: times a pair of bodies came closer than two robot radii (a near-contact)
        self.near_contacts = 0
        self.halted = [False] * n
        self.replanned = [False] * n  # the current leg has been planned again once
        self.hold_until = [-INF] * n  # an interference stop: standing still until then
        self.stopping = [False] * n  # braking for a "ros" interference stop
        self.stop_from = [0.0] * n  # when that interference stop began
        # the controller layer (module docstring): recovery behaviours run in this stuck
        # spell, when the next is due, the back-up and a stall (standing still until then)
        self.stage = [0] * n
        self.due = [INF] * n
        self.backup_until = [-INF] * n
        self.stall_until = [-INF] * n
        blk = sim.blocking
        self.stall_rng = blk.state.stall_rng  # the event model's stall stream (or None)
        self.stall_for = blk._stall_for
        self.agent_ids = {id(a): i for i, a in enumerate(self.agents)}
        self.colliding: set[tuple[int, int]] = set()  # pairs in collision at the last step
        self.publish()

    # ------------------------------------------------------------------------------------------
    def decide(self, i: int, goal: int) -> None:
        """Robot i (at a decision point) heads for ``goal`` by the graph's shortest route."""
        sim, rob, cfg = self.sim, self.rob, self.cfg
        cur = check_goal(rob, i, goal, sim.m, self.ev.now)
        sim.signals.decided.send(i, goal, self.ev.now)  # sense_at="next_goal": a measurement
        verts, _, cum, _ = sim.legs.route(cur, goal)
        pts: list[tuple[float, float]] = []
        at_vertex: dict[int, int] = {}
        for a, b in zip(verts, verts[1:]):
            seg = self.edge_points[(a, b)]
            pts.extend(seg if not pts else seg[1:])
            at_vertex[len(pts) - 1] = b
        # steer first for the waypoint after the one nearest to where the body is (on the
        # route's first edge: a body stands at its vertex, or on the edge it abandoned)
        x, y = self.xs[i], self.ys[i]
        first = len(self.edge_points[(verts[0], verts[1])])
        k0 = min(range(first), key=lambda k: (math.dist((x, y), pts[k]), -k))
        k0 = min(k0 + 1, len(pts) - 1)
        t = self.ev.now
        wait = (
            cfg.motion.decision_delay + cfg.comm.message_delay * rob.messages[i] + rob.extra_wait[i]
        )
        if rob.decisions[i] == 0:
            wait += rob.start_wait[i]
        rob.messages_sent[i] += rob.messages[i]
        rob.messages[i] = 0
        rob.extra_wait[i] = 0.0
        self.way[i] = pts
        self.way_vertex[i] = at_vertex
        self.way_k[i] = k0
        self.targeted[i] = False
        self.replanned[i] = False
        self.hold_until[i] = -INF
        self.stopping[i] = False
        rob.leg_stops[i] = 0
        self.stage[i] = 0
        self.due[i] = t + wait + cfg.interference.planner_patience
        self.backup_until[i] = -INF
        self.stall_until[i] = -INF
        self.odometer[i] = 0.0
        rob.depart[i] = t + wait
        rob.arrival[i] = INF
        rob.travel[i] = cum[-1]
        rob.leg[i] = (verts, cum)
        rob.leg_xys[i] = [tuple(self.graph.pos[w]) for w in verts]
        rob.leg_edge0[i] = (cur, verts[1], 0.0)
        rob.leg_end[i] = cum[-1]
        rob.leg_arcs[i] = [(t + wait, t + wait, 0.0, 0.0)]
        rob.goal[i] = goal
        self.goal_xy[i] = (float(self.graph.pos[goal][0]), float(self.graph.pos[goal][1]))
        rob.rest[i] = None
        rob.version[i] += 1
        rob.decisions[i] += 1
        rob.pending.remove(i)
        self.mark[i] = (t + wait, x, y, float(self.agents[i].orientation))

    def cancel(self, i: int) -> None:
        """Robot i (travelling) cancels its goal: it stops and decides again where it stands
        (an abandoned leg, no visit; :meth:`PatrolSim.cancel` drops it for a failed robot)."""
        rob, t = self.rob, self.ev.now
        if i in rob.pending or t >= rob.arrival[i]:
            raise SimError(
                f"robot_{i} cannot cancel at t={t:.3f}: it is not travelling "
                f"(it is deciding or has reached its goal)"
            )
        rob.cancelling[i] = True

    # ------------------------------------------------------------------------------------------
    def advance(self) -> None:
        """Step the world until some robot must decide or the episode ends (module docstring)."""
        sim, rob, ev = self.sim, self.rob, self.ev
        if sim.done:
            raise SimError("the episode is over; call reset()")
        if rob.pending:
            raise SimError(f"robots {rob.pending} must decide before advance()")
        dur = self.cfg.duration
        heap = ev.heap
        while True:
            t_next = ev.now + CONTROL_PERIOD
            end = t_next >= dur
            if end:
                t_next = dur
            while heap and heap[0][0] <= t_next:  # the simulator's events, in time order
                self._event(*self._pop())
            rob.dirty.clear()
            self._step(t_next)
            if end or rob.pending:
                self.publish()
                if end:
                    sim._finish(dur)
                return

    def _pop(self):
        import heapq

        t, kind, a, b, _, ver = heapq.heappop(self.ev.heap)
        self.ev.now = max(self.ev.now, t)
        return t, kind, a, b, ver

    def _event(self, t: float, kind: int, a: int, b: int, ver: int) -> None:
        sim = self.sim
        if kind == TRUTH:
            sim.handlers[kind](a, b, t, ver)
        elif kind in FAILURE_EVENTS:
            self.publish()  # the failure reads where the robot is
            sim.handlers[kind](a, b, t, ver)
            self._sync_failure(a)
        elif kind == ABORT:  # not scheduled by this backend
            return

    def _sync_failure(self, i: int) -> None:
        """After a FAIL or REVIVE of robot i: a failed body stops where it is (``stop``) or
        leaves the world (``vanish``); a revived one is back, deciding."""
        agent = self.agents[i]
        alive = self.sim.failures.state.alive[i]
        if not alive:
            self.halted[i] = True
            agent.behavior.target = self.core.Target.Stop()
            if self.cfg.faults.mode == "vanish":
                agent.enabled = False
        else:
            self.halted[i] = False
            agent.enabled = True
            self.way[i] = []

    def _step(self, t: float) -> None:
        """One control period of the world to time t, then arrivals, contacts and patience."""
        rob = self.rob
        agents, way, halted, pending = self.agents, self.way, self.halted, rob.pending
        core = self.core
        now0 = self.ev.now
        n = self.n
        for i in range(n):  # targets: departing robots get theirs, cancelled ones stop
            if halted[i] or not way[i] or i in pending:
                continue
            if rob.cancelling[i]:
                agents[i].behavior.target = core.Target.Stop()
            elif (
                not self.targeted[i]
                and rob.depart[i] <= now0
                and not self.stopping[i]
                and self.hold_until[i] == -INF
                and self.backup_until[i] == -INF
                and self.stall_until[i] == -INF
            ):
                k = self.way_k[i]
                last = k == len(way[i]) - 1
                agents[i].behavior.target = core.Target.Point(way[i][k], self.tol if last else 0.0)
                self.targeted[i] = True
        self.world.update(t - now0)
        self.ev.now = t
        xs, ys, odo = self.xs, self.ys, self.odometer
        hypot = math.hypot
        for i, a in enumerate(agents):
            x, y = a.position.tolist()
            if not (math.isfinite(x) and math.isfinite(y)):
                raise SimError(f"navground moved robot_{i} to ({x}, {y}) at t={t:.1f}")
            if way[i]:
                odo[i] += hypot(x - xs[i], y - ys[i])
            xs[i] = x
            ys[i] = y
        depart = rob.depart
        for i in range(n):
            if way[i] and not halted[i] and depart[i] <= t and i not in pending:
                self._follow(i, t)
        self._contacts(t)

    def publish(self) -> None:
        """Write the bodies' positions (and legs' progress) into the episode state, where the
        env layer, the channel and the failures read them (``sim.position``)."""
        rob, t = self.rob, self.ev.now
        for i in range(self.n):
            rob.plan[i] = [(t, INF, self.xs[i], self.ys[i], 0.0, 0.0)]
            if self.way[i] and rob.depart[i] <= t:
                rob.leg_arcs[i] = [(rob.depart[i], t, 0.0, min(self.odometer[i], rob.leg_end[i]))]

    def _follow(self, i: int, t: float) -> None:
        """Robot i's waypoints, arrival, cancel and patience after a step."""
        rob = self.rob
        x, y = self.xs[i], self.ys[i]
        if rob.cancelling[i]:
            if math.hypot(*self.agents[i].velocity.tolist()) < 1e-3:
                rob.cancelling[i] = False
                rob.cancels[i] += 1
                self._abandon(i, t)
            return
        gx, gy = self.goal_xy[i]
        if (x - gx) ** 2 + (y - gy) ** 2 <= self.tol2:
            self._arrive(i, rob.goal[i], t)
            return
        way, k = self.way[i], self.way_k[i]
        last = len(way) - 1
        k0 = k
        while k < last:
            (ax, ay), (bx, by) = way[k - 1], way[k]
            if (x - bx) ** 2 + (y - by) ** 2 > SWITCH2 and (x - bx) * (bx - ax) + (y - by) * (
                by - ay
            ) <= 0.0:
                break
            v = self.way_vertex[i].get(k)
            if v is not None:
                self._pass(i, v, t)
            k += 1
        if k != k0:
            self.way_k[i] = k
            if self.targeted[i]:
                self.agents[i].behavior.target = self.core.Target.Point(
                    way[k], self.tol if k == last else 0.0
                )
        if self.stall_until[i] > -INF:
            self._stalled(i, t)
            return
        if self.backup_until[i] > -INF:
            self._backed_up(i, t)
            return
        if self.stopping[i] or self.hold_until[i] > -INF:
            self._interference_stop(i, t)
            return
        t0, x0, y0, h0 = self.mark[i]
        if (x - x0) ** 2 + (y - y0) ** 2 >= PROGRESS * PROGRESS:
            self.mark[i] = (t, x, y, h0)
            self.stage[i] = 0
            self.due[i] = t + self.cfg.interference.planner_patience
        elif self.recover:
            if t >= self.due[i]:
                h = float(self.agents[i].orientation)
                if abs(_angle(h - h0)) >= TURN_PROGRESS:  # turning in place is progress
                    self.mark[i] = (t, x, y, h)
                    self.stage[i] = 0
                    self.due[i] = t + self.cfg.interference.planner_patience
                else:
                    self._recovery_step(i, t)
        elif t - t0 >= self.cfg.interference.planner_patience:
            h = float(self.agents[i].orientation)
            if abs(_angle(h - h0)) >= TURN_PROGRESS:  # turning in place is progress
                self.mark[i] = (t, x, y, h)
            elif self.replanned[i] or not self._replan(i, t):
                rob.aborted[i] += 1
                self._abandon(i, t)

    def _pass(self, i: int, v: int, t: float) -> None:
        rob, sim = self.rob, self.sim
        if v == rob.goal[i]:
            return
        rob.prev[i] = rob.vertex[i]
        rob.vertex[i] = v
        sim.signals.passed.send(i, v, t)

    def _stop(self, i: int, t: float) -> None:
        self.agents[i].behavior.target = self.core.Target.Stop()
        self.way[i] = []
        self.targeted[i] = False
        rob = self.rob
        rob.distance[i] += self.odometer[i]
        rob.travel[i] = 0.0
        rob.arrival[i] = t
        rob.pending.append(i)
        rob.pending.sort()

    def _arrive(self, i: int, g: int, t: float) -> None:
        """Robot i reaches its goal within the tolerance: the local planner's zero command,
        which Stage applies at once (its robot model has no acceleration bounds), so the body
        stands where it reached the goal, as in the event model."""
        rob, sim = self.rob, self.sim
        self.agents[i].twist = self.core.Twist2((0.0, 0.0), 0.0)
        rob.abandoned[i] = False
        rob.prev[i] = rob.vertex[i]
        rob.vertex[i] = g
        sim.signals.arrived.send(i, g, t)
        self._stop(i, t)

    def _abandon(self, i: int, t: float) -> None:
        """Robot i abandons its leg where it stands: it decides again, no visit."""
        self.rob.abandoned[i] = True
        self._stop(i, t)
