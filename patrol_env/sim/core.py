"""The event-driven simulator core: plain numpy/python, no PettingZoo.

Time is continuous.  Events sit in a heap of ``(time, kind, a, b, seq, version)``: at equal
times events are applied by kind, then by the robot ids ``a``, ``b``, and the
``itertools.count`` sequence makes the rest deterministic (SimPy's scheme).  Kinds, in the
order they are applied at equal times:

1. ``TRUTH``  the ground truth changes (an anomaly appears);
2. ``ARRIVE`` robot ``a`` reaches its goal: visit, measurement, the robot must decide;
3. ``PASS``   robot ``a`` passes vertex ``b`` on a multi-edge path (a visit if ``visit_on_pass``);
4. ``EXCH``   robots ``a < b`` exchange beliefs (equal-time exchanges: lower ``a``, then lower
   ``b`` first; with ``exchange_timers="robot"`` each robot whose own clock ran out
   initiates one, ``a`` first: :meth:`ContactSearch.exchange`);
5. ``INTF``   robot ``a`` (higher id) comes within ``interference_distance`` of robot ``b``
   (lower id): it pauses, stops (``"ros"``) or counts an interference (``"until_apart"``);
6. ``ABORT``  robot ``a`` abandons its leg (``interference_mode="ros"``, resends used up, or
   at rest after :meth:`LegPlanner.cancel`) and must decide again, no visit registered;
7. ``BLOCK``  robot ``a`` stops: robot ``b`` (lower id) is within ``blocking_clearance``;
8. ``UNBLOCK`` robot ``a`` goes on: ``b`` has been clear for ``blocking_resume_delay``;
9. ``APART``  robots ``a`` (higher id) and ``b`` are farther than ``interference_distance``
   again (``interference_mode="until_apart"``: :meth:`UntilApart.exit`).
10. ``RECOVER`` blocked robot ``a`` has run move_base's recovery behaviours: it aborts, backs up
   and resends its goal (``planner_recovery``; docs/model.md, "Meetings in narrow passages");
11. ``STALL`` robot ``a`` collides with robot ``b``, which it blocked: a stall is drawn;
12. ``FAIL``  robot ``a`` fails (``failures``, ``failure_rate``; :mod:`patrol_env.sim.failures`);
13. ``REVIVE`` failed robot ``a`` comes back (``failure_recovery_time``) and must decide.

A robot stands either at a vertex or, after a goal reached within ``goal_tolerance`` or an
abandoned leg, at a *rest point* ``(a, b, d)`` on edge (a, b), ``d`` metres from a (heading
a -> b); its next leg starts there and leaves the edge by the nearer end (shortest path).
Each leg's motion is kept as *arc pieces* ``(t0, t1, s0, s1)`` (path length s0 -> s1 covered at a
constant rate on [t0, t1]); the plan's linear pieces are derived from them (motion.arc_plan).

Every robot follows a *plan* of linear pieces (see :mod:`patrol_env.sim.motion`) known up to
its next arrival ``T_i``.  For each pair the first contact after the pair's timeout is searched
exactly on ``[now, min(T_i, T_j)]``; whenever a robot's plan changes (a decision or an
interference pause), its pairs are searched again from the current time, so each pair's
timeline is covered exactly once and stale events are dropped by a version number.

The episode state is data (:mod:`patrol_env.sim.state`, made at each reset): ``events`` (the
heap and the clock), ``world`` (truth, sensor, beliefs), ``robots`` (legs, plans, counters),
``pairs`` (search versions, exchange clocks, the exchange network) and ``visits`` (visit logs,
idleness accumulators).  The simulator's parts are collaborators it owns, each holding the
state it reads and the parts it calls, set once (docs/architecture.md, "Simulator"):

- ``legs`` (:mod:`~patrol_env.sim.legs`): routes, decisions, departure waits, ``cancel``,
  ABORT; the route caches;
- ``contacts`` (:mod:`~patrol_env.sim.contacts`): the pair search, the exchanges (EXCH) and the
  interference pause or stop (INTF);
- ``blocking`` (:mod:`~patrol_env.sim.blocking`): robots as obstacles and the meetings in
  narrow passages (kinds 7, 8, 10 and 11), with its ``BlockingState``;
- ``apart`` (:mod:`~patrol_env.sim.apart`): the 2014 interference count (INTF, APART), with its
  ``ApartState``;
- ``failures`` (:mod:`~patrol_env.sim.failures`): robot failures (kinds 12, 13), with its
  ``FailureState``;
- ``channel`` (:mod:`~patrol_env.sim.channel`): message and exchange loss, with its
  ``ChannelState``;
- ``visiting`` (:mod:`~patrol_env.sim.visits`): visits and measurements;
- ``readout`` (:mod:`~patrol_env.sim.readout`): the live metrics and the summary.

This module holds the event loop, which pops each event and hands it to the part that owns it,
and :class:`PatrolSim`'s public surface: the state its callers read, the containers bound at
reset as its attributes (the same objects, ``_SHARED``) and the numbers as properties
delegating to their owner (``_SCALARS``), and the parts' public methods (``_CALLS``).

Usage::

    sim = PatrolSim(graph, config.world, starts, anomalies)   # a WorldConfig only
    sim.reset(seed=0)
    while not sim.done:
        for i in sim.pending:              # robots at a decision point
            sim.decide(i, goal)
        sim.advance()                      # to the next decision point or the end
    sim.summary()
"""

from __future__ import annotations

import heapq
from operator import attrgetter

import numpy as np

from patrol_env.sim import metrics as M
from patrol_env.sim.anomalies import build_schedule
from patrol_env.sim.apart import UntilApart
from patrol_env.sim.blocking import BLOCKING_EVENTS, Blocking
from patrol_env.sim.channel import Channel
from patrol_env.sim.contacts import INDEX_FROM, ContactSearch
from patrol_env.sim.detection import DetectionTracker
from patrol_env.sim.events import ABORT, APART, ARRIVE, EXCH, INTF, PASS, TRUTH, SimError
from patrol_env.sim.failures import FAILURE_EVENTS, Failures
from patrol_env.sim.knowledge import Knowledge
from patrol_env.sim.legs import LegPlanner
from patrol_env.sim.motion import position
from patrol_env.sim.perception import Sensor, flip_table
from patrol_env.sim.readout import Readout
from patrol_env.sim.state import Events, Pairs, Robots, Visits, World
from patrol_env.sim.visits import Visiting
from patrol_env.sim.world_config import WorldConfig

__all__ = ["LOG_WINDOW", "PatrolSim", "SimError"]

#: Without ``record_series`` or ``record_trajectories`` the visit and exchange logs keep only
#: their latest entries (at least this many, and at least n * (m + 1): more than one step can
#: add, so a policy reading ``view.visit_log_since`` every step never misses one), so long
#: episodes run in flat memory; the counters (``n_visits``, ``n_exchanges``) stay exact.
LOG_WINDOW = 1024


#: the episode state read on PatrolSim (by the env layer, the view, render, batch, the agents
#: and the tests), by owner.  Containers, made at reset and only ever changed in place, are
#: bound at reset as attributes of PatrolSim: the very objects the parts read and write.
_SHARED = {
    "world": "rng anomalies truth_target truth schedule sensor beliefs tracker detection",
    "robots": "vertex prev goal plan start_wait arrival depart travel leg leg_arcs leg_xys "
    "leg_edge0 leg_end seg leg_stops rest messages messages_sent extra_wait aborted abandoned "
    "cancelling cancels braking version boxes last_pause interference distance decisions pending",
    "pairs": "pair_version last_exchange W exchange_log",
    "visits": "last_visit last_visit_by visit_count visit_count_by visit_log route_log "
    "visit_reward",
    "blocking.state": "blocked_by block_since blocks lost yields recoveries",
    "failures.state": "alive failed_at failure_log",
}

#: numbers of the episode state: properties of PatrolSim reading (and writing) their owner's
_SCALARS = {
    "events": "now",
    "world": "invalid_actions",
    "pairs": "exchange_base n_exchanges",
    "visits": "visit_base n_visits",
    "blocking.state": "stalls stall_draws",
    "failures.state": "robot_failures",
    "channel": "exchanges_lost messages_lost message_draws exchange_draws message_draws_log",
}

#: the parts' public methods and constants, bound once in ``__init__`` as attributes of PatrolSim
_CALLS = {
    "legs": "decide cancel send wait route rest_at xy",
    "readout": "metrics summary algebraic_connectivity algebraic_connectivity_binary "
    "leg_distance_done interval_stats total_distance meeting_time",
    "visiting": "idleness_integral",
    "blocking": "lane_edges lane_width",
    "channel": "message_delivered",
    "failures": "robots_remaining",
}


def _forward(part: str, name: str) -> property:
    """A property of PatrolSim reading and writing ``self.<part>.<name>``."""

    owner = attrgetter(part)

    def set_(self, value) -> None:
        setattr(owner(self), name, value)

    return property(attrgetter(f"{part}.{name}"), set_, doc=f"``self.{part}.{name}``")


class PatrolSim:
    """One patrol episode at a time on a fixed graph and config (see module docstring)."""

    #: team size from which the pair search visits only the pairs that can change (same result)
    index_from = INDEX_FROM

    def __init__(
        self,
        graph,
        config: WorldConfig,
        start_vertices: tuple[int, ...],
        anomalies: tuple[int, ...] | None,
        *,
        record_series: bool = False,
        record_trajectories: bool = False,
        knowledge: str | None = None,
    ) -> None:
        if not isinstance(config, WorldConfig):
            raise TypeError(
                f"PatrolSim needs a WorldConfig (PatrolConfig.world), got {type(config).__name__}"
            )
        self.graph = graph
        #: the world config (sim/world_config.py): nothing of the env layer is in it
        self.cfg = config
        #: keep the system-error and consensus series (the env's recording option)
        self.record_series = bool(record_series)
        self.n = config.n_robots
        self.m = graph.n_vertices
        self.q = config.quorum
        self.start_vertices = tuple(int(v) for v in start_vertices)
        self.fixed_anomalies = anomalies  # None: drawn at reset ("random")
        self.flip = flip_table(
            config.perception.noise,
            config.perception.robot_noise or (0.0,) * self.n,
            config.perception.vertex_noise,
        )
        # logs (trim_log): complete with record_series / record_trajectories, else a window
        keep_logs = record_series or record_trajectories
        log_window = max(LOG_WINDOW, self.n * self.m + self.n)
        self._routes = bool(record_trajectories)
        # the parts (module docstring), then who calls whom, set once
        self.legs = LegPlanner(graph, config)  # sim/legs.py
        self.contacts = ContactSearch(config, keep_logs, log_window)  # sim/contacts.py
        self.blocking = Blocking(graph, config)  # sim/blocking.py
        self.apart = UntilApart(config)  # sim/apart.py: interference_mode="until_apart"
        self.failures = Failures(graph, config)  # sim/failures.py
        self.channel = Channel(
            config, self.n, keep_logs
        )  # sim/channel.py: message and exchange loss
        self.visiting = Visiting(config, self.m, keep_logs, log_window)  # sim/visits.py
        self.readout = Readout(
            self.n, self.m, self.q, self.visiting, self.blocking, self.failures, self.channel
        )  # sim/readout.py
        legs, contacts, blocking, apart = self.legs, self.contacts, self.blocking, self.apart
        legs.connect(self.visiting, contacts, blocking, apart, self.failures)
        contacts.connect(legs, blocking, apart, self.failures, self.channel)
        blocking.connect(legs, contacts)
        apart.connect(contacts, self.failures)
        self.failures.connect(legs, contacts, blocking, apart)
        for part, names in _CALLS.items():
            for name in names.split():
                setattr(self, name, getattr(getattr(self, part), name))
        # the motion backend seam: under backend="navground" bodies replace the event model's
        # motion and contact search (sim/navground_backend.py; docs/architecture.md)
        self.bodies = None
        if config.backend == "navground":
            from patrol_env.sim.navground_backend import NavgroundMotion

            self.bodies = NavgroundMotion(self)
            self.decide, self.cancel = self.bodies.decide, self.bodies.cancel
        # what each robot knows of the team (sim/knowledge.py): kept when the env layer's
        # observation asks for it ("channels" or "known"), else None
        self.knowledge = (
            None if knowledge is None else Knowledge(config, self.n, self.m, knowledge, keep_logs)
        )
        if self.knowledge is not None:
            self.decide = self.knowledge.announcing(self.decide)
        self.done = True

    # ------------------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode at t = 0 with the episode generator ``rng``."""
        cfg, n, m = self.cfg, self.n, self.m
        self.events = Events()
        self.done = False
        if self.fixed_anomalies is None:
            anomalies = tuple(
                sorted(int(v) for v in rng.choice(m, cfg.anomalies.count, replace=False))
            )
        else:
            anomalies = self.fixed_anomalies
        target = np.zeros(m, dtype=np.int8)
        target[list(anomalies)] = 1
        self.world = world = World(rng, anomalies, target, np.zeros(m, dtype=np.int8), [])
        if cfg.anomalies.appear_time <= 0.0:
            world.truth[:] = target
            self._schedule_switch(0.0, on=True)
        elif cfg.anomalies.appear_time < cfg.duration:
            self.events.push(cfg.anomalies.appear_time, TRUTH, 1, 0, 0)
        # dynamic anomalies (sim/anomalies.py): one TRUTH event (a = 2, b = index) per change
        world.schedule = build_schedule(cfg, self.graph.neighbors, anomalies, rng)
        for k, change in enumerate(world.schedule):
            self.events.push(change[0], TRUTH, 2, k, 0)
        # start jitter: drawn before the sensor's first block (nothing drawn when it is 0)
        start_wait = (
            rng.uniform(0.0, cfg.motion.start_jitter, n).tolist()
            if cfg.motion.start_jitter > 0.0
            else [0.0] * n
        )
        world.sensor = Sensor(self.flip, rng)
        world.beliefs = np.zeros((n, m), dtype=np.int8)
        world.tracker = M.BeliefTracker(world.beliefs, world.truth, self.q, 0.0, self.record_series)
        world.detection = DetectionTracker(world.truth, 0.0)  # sim/detection.py
        world.tracker.listener = world.detection.consensus
        indexed = n >= self.index_from  # the pair index (sim/contacts.py)
        self.robots = Robots.start(self.start_vertices, self.legs.xy, start_wait, indexed)
        self.pairs = Pairs(n, indexed)
        self.visits = visits = Visits(n, m, self._routes)
        self.blocking.start(rng, self.events, self.robots, self.pairs)  # sim/blocking.py
        self.failures.start(rng, self.events, self.world, self.robots, self.pairs)
        self.apart.start(self.robots)  # sim/apart.py
        self.contacts.start(self.events, self.world, self.robots, self.pairs)
        self.legs.start(self.events, self.robots)
        self.visiting.start(self.events, self.world, visits)
        self.readout.start(self.events, self.world, self.robots, self.pairs, visits)
        if self._routes:
            visits.route_log = [(0.0, i, v) for i, v in enumerate(self.start_vertices)]
        for i, v in enumerate(self.start_vertices):
            self.visiting.visit(i, v, 0.0)
        self.channel.start(rng, self.events, self.robots)  # spawned last, only for a loss on
        for part, names in _SHARED.items():
            owner = attrgetter(part)(self)
            for name in names.split():
                setattr(self, name, getattr(owner, name))
        if self.bodies is not None:
            self.bodies.start(rng)
        if self.knowledge is not None:
            self.knowledge.start(self, rng)

    # ------------------------------------------------------------------------------------------
    def advance(self) -> None:
        """Run events until some robot must decide (``pending``) or the episode ends (``done``)."""
        if self.bodies is not None:
            return self.bodies.advance()
        if self.done:
            raise SimError("the episode is over; call reset()")
        rob, pairs, ev = self.robots, self.pairs, self.events
        if rob.pending:
            raise SimError(f"robots {rob.pending} must decide before advance()")
        heap = ev.heap
        cfg = self.cfg
        dur = cfg.duration
        dirty, pending, version = rob.dirty, rob.pending, rob.version
        pair_version, pair_pending = pairs.pair_version, pairs.pair_pending
        pop = heapq.heappop
        contacts = self.contacts
        refresh, exchange = contacts.refresh, contacts.exchange
        while True:
            if dirty:
                refresh()
            if pending and (not heap or heap[0][0] > ev.now):
                return
            if not heap or heap[0][0] > dur:
                self._finish(dur)
                return
            t, kind, a, b, _, ver = pop(heap)
            ev.now = t
            if kind == ARRIVE:
                if ver == version[a]:
                    self._arrive(a, b, t)
            elif kind == EXCH:
                if ver == pair_version[a][b]:
                    pair_pending[a][b] -= 1
                    exchange(a, b, t)
            elif kind == PASS:
                if ver == version[a]:
                    rob.prev[a] = rob.vertex[a]
                    rob.vertex[a] = b
                    if self._routes:
                        self.visits.route_log.append((t, a, b))
                    if cfg.perception.visit_on_pass:
                        self.visiting.visit(a, b, t)
            elif kind == INTF:
                if ver == pair_version[b][a]:
                    pair_pending[b][a] -= 1
                    if self.apart.on:
                        self.apart.enter(a, b, t)
                    elif cfg.interference.mode == "ros":
                        contacts.ros_stop(a, t)
                    else:
                        contacts.pause(a, t)
            elif kind == ABORT:
                if ver == version[a]:
                    self.legs.abort(a, t)
            elif kind == APART:
                if ver == pair_version[b][a]:
                    pair_pending[b][a] -= 1
                    self.apart.exit(a, b, t)
            elif kind in BLOCKING_EVENTS:  # BLOCK, UNBLOCK, RECOVER, STALL (sim/blocking.py)
                self.blocking.event(kind, a, b, t, ver)
            elif kind in FAILURE_EVENTS:  # FAIL, REVIVE (sim/failures.py)
                self.failures.event(kind, a, b, t, ver)
            else:
                self._truth_event(a, b, t)

    def _truth_event(self, a: int, b: int, t: float) -> None:
        """TRUTH: a = 1 switches the anomalies on, 0 off, 2 applies change b of the schedule."""
        world = self.world
        if a == 2:
            _, v, on = world.schedule[b]
            world.truth[v] = on
        else:
            world.truth[:] = world.truth_target if a else 0
        world.tracker.retruth(world.truth, t)
        world.tracker.consensus_time = None
        world.tracker._after(t)
        world.detection.truth(t, world.truth)
        if a != 2:
            self._schedule_switch(t, on=bool(a))

    def _schedule_switch(self, t: float, on: bool) -> None:
        """Intermittent anomalies: the next on/off switch after the one at time t."""
        cfg = self.cfg
        if cfg.anomalies.on_time <= 0.0:
            return
        nxt = t + (cfg.anomalies.on_time if on else cfg.anomalies.off_time)
        if nxt < cfg.duration:
            self.events.push(nxt, TRUTH, 0 if on else 1, 0, 0)

    def _arrive(self, i: int, g: int, t: float) -> None:
        rob = self.robots
        end = rob.leg_end[i]
        rob.rest[i] = None
        rob.abandoned[i] = False
        if self.cfg.motion.goal_tolerance > 0.0:  # reached within the tolerance: on the last edge?
            a, b, d = self.legs.rest_at(i, end)
            if d < float(self.graph.cost[a, b]) - 1e-9:
                rob.rest[i] = (a, b, d)
        rob.prev[i] = rob.vertex[i]
        rob.vertex[i] = g
        rob.distance[i] += rob.travel[i]
        rob.travel[i] = 0.0
        if self._routes:
            self.visits.route_log.append((t, i, g))
        self.visiting.visit(i, g, t)
        rob.pending.append(i)
        rob.pending.sort()

    def _finish(self, t: float) -> None:
        self.events.now = t
        self.visiting.idle_advance(t)
        self.world.tracker._integrate(t)
        self.done = True

    # ------------------------------------------------------------------------------------------
    def position(self, i: int) -> tuple[float, float]:
        """Robot i's position (metres) now."""
        return position(self.plan[i], self.events.now)

    def moving(self, i: int) -> bool:
        """Whether robot i is travelling now (not dwelling at a vertex)."""
        return self.depart[i] <= self.events.now < self.arrival[i]


for _part, _names in _SCALARS.items():
    for _name in _names.split():
        setattr(PatrolSim, _name, _forward(_part, _name))
