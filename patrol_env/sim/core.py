"""The event-driven simulator core: plain numpy/python, no PettingZoo.

Time is continuous.  Events sit in a heap of ``(time, kind, a, b, seq, version)``: at equal
times events are applied by kind (the 13 kinds and their order: :mod:`patrol_env.sim.events`),
then by the robot ids ``a``, ``b``, and the ``itertools.count`` sequence makes the rest
deterministic (SimPy's scheme).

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
idleness accumulators); each mechanism keeps its own state next to its code.

The simulator's parts (docs/architecture.md, "Simulator") each declare the event kinds they
handle (``handles()``: kind -> handler ``(a, b, t, version)``, which drops a stale event itself)
and the named signals they listen to (``listens()``; :class:`~patrol_env.sim.events.Signals`:
``decided``, ``arrived``, ``passed``, ``replanned``, ``cancelled``, ``failed``,
``lanes_changed``).  :class:`PatrolSim` builds its dispatch table (one handler per kind; two
parts declaring one kind is an error) and connects the listeners, in the order of
:attr:`PatrolSim.parts`, from these declarations.  A part sends a signal instead of calling the
parts that react to it; it reads other mechanisms' *state* (handed to its ``start``), never
their code.  The parts every motion backend shares:

- ``ground`` (:mod:`~patrol_env.sim.anomalies`): the ground truth over time (TRUTH);
- ``legs`` (:mod:`~patrol_env.sim.legs`): the routes and their caches, and the event model's
  legs: decisions, departure waits, ``cancel``, ARRIVE, PASS, ABORT;
- ``failures`` (:mod:`~patrol_env.sim.failures`): robot failures (FAIL, REVIVE);
- ``visiting`` (:mod:`~patrol_env.sim.visits`): visits and measurements;
- ``exchanges`` (:mod:`~patrol_env.sim.exchanges`) and ``channel``
  (:mod:`~patrol_env.sim.channel`): belief exchanges, message and exchange loss;
- ``readout`` (:mod:`~patrol_env.sim.readout`): the live metrics and the summary;
- ``blocking``'s state (:mod:`~patrol_env.sim.blocking`): the meeting counters.

The motion seam (:meth:`PatrolSim._motion_parts`, the one place that chooses) adds the parts
that move the robots and find their contacts.  ``backend="event"``: this module's event loop
with ``contacts`` (:mod:`~patrol_env.sim.contacts`: the exact pair search, EXCH, INTF, APART),
``blocking`` (kinds 7, 8, 10, 11) and ``apart`` (:mod:`~patrol_env.sim.apart`, the 2014
interference count); ``backend="navground"``: ``bodies``
(:mod:`~patrol_env.sim.navground_backend`), which steps the bodies and applies the shared
parts' events through the same dispatch table.

:class:`PatrolSim`'s public surface is explicit: the containers its callers read are plain
attributes bound at reset to their owners' objects (changed only in place), the numbers are
read-only properties, and the methods delegate to their part (:meth:`count_invalid_action` and
:meth:`place` are the two writes from outside).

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
from collections.abc import Callable

import numpy as np

from patrol_env.sim import metrics as M
from patrol_env.sim.anomalies import GroundTruth
from patrol_env.sim.apart import UntilApart
from patrol_env.sim.blocking import Blocking
from patrol_env.sim.channel import Channel
from patrol_env.sim.contacts import INDEX_FROM, ContactSearch
from patrol_env.sim.detection import DetectionTracker
from patrol_env.sim.events import Signals, SimError, connect_signals, dispatch_table
from patrol_env.sim.exchanges import Exchanges
from patrol_env.sim.failures import Failures
from patrol_env.sim.knowledge import Knowledge
from patrol_env.sim.legs import LegPlanner
from patrol_env.sim.motion import position
from patrol_env.sim.perception import Sensor, flip_table
from patrol_env.sim.readout import Readout
from patrol_env.sim.state import Events, Pairs, Robots, Visits, World
from patrol_env.sim.visits import Visiting
from patrol_env.sim.world_config import WorldConfig, check_on_graph

__all__ = ["LOG_WINDOW", "PatrolSim", "SimError"]

#: Without ``record_series`` or ``record_trajectories`` the visit and exchange logs keep only
#: their latest entries (at least this many, and at least n * (m + 1): more than one step can
#: add, so a policy reading ``view.visit_log_since`` every step never misses one), so long
#: episodes run in flat memory; the counters (``n_visits``, ``n_exchanges``) stay exact.
LOG_WINDOW = 1024


class PatrolSim:
    """One patrol episode at a time on a fixed graph and config (see module docstring)."""

    #: team size from which the pair search visits only the pairs that can change (same result)
    index_from = INDEX_FROM
    #: ``decide(i, goal)``: robot i (at a decision point) heads for ``goal``; the motion
    #: backend's own method (:meth:`LegPlanner.decide` or the bodies'), set by the seam
    decide: Callable[[int, int], None]
    #: ``advance()``: run until some robot must decide (``pending``) or the episode ends
    #: (``done``); the event loop or the bodies' steps, set by the seam
    advance: Callable[[], None]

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
        check_on_graph(config, graph, start_vertices, anomalies)  # the rules needing the map
        self.graph = graph
        #: the world config (sim/world_config.py): nothing of the env layer is in it
        self.cfg = config
        #: keep the system-error and consensus series (the env's recording option)
        self.record_series = bool(record_series)
        self.n = config.n_robots
        self.m = graph.n_vertices
        self.q = config.quorum
        self.place(start_vertices, anomalies)
        self.flip = flip_table(
            config.perception.noise,
            config.perception.robot_noise or (0.0,) * self.n,
            config.perception.vertex_noise,
        )
        # logs (trim_log): complete with record_series / record_trajectories, else a window
        keep_logs = record_series or record_trajectories
        log_window = max(LOG_WINDOW, self.n * self.m + self.n)
        self._routes = bool(record_trajectories)
        self.signals = signals = Signals()
        # the parts every motion backend shares (module docstring)
        self.ground = GroundTruth(config, graph.neighbors)  # sim/anomalies.py
        self.legs = LegPlanner(graph, config, signals)  # sim/legs.py
        self.blocking = Blocking(graph, config, signals)  # sim/blocking.py
        self.failures = Failures(graph, config, self.blocking.lane_edges, signals)
        self.channel = Channel(config, self.n, keep_logs)  # sim/channel.py: messages, exchanges
        self.exchanges = Exchanges(config, self.channel, keep_logs, log_window)
        self.visiting = Visiting(config, self.m, keep_logs, log_window, self._routes)
        self.readout = Readout(self.n, self.m, self.q)  # sim/readout.py
        shared = (self.ground, self.legs, self.failures, self.visiting, self.readout)
        # what each robot knows of the team (sim/knowledge.py): kept when the env layer's
        # observation asks for it ("channels" or "known"), else None
        self.knowledge = (
            None if knowledge is None else Knowledge(config, self.n, self.m, knowledge, keep_logs)
        )
        kept = () if self.knowledge is None else (self.knowledge,)
        #: the parts whose declarations make the dispatch table and the signals' listeners
        self.parts = shared + self._motion_parts(config) + kept
        self.handlers = dispatch_table(self.parts)
        connect_signals(self.parts, signals)
        self.done = True

    def _motion_parts(self, config) -> tuple:
        """The motion seam: the parts that move the robots and find their contacts, chosen by
        ``backend``; sets the motion's ``decide``, ``cancel`` and ``advance``."""
        if config.backend == "navground":
            from patrol_env.sim.navground_backend import NavgroundMotion

            self.bodies = bodies = NavgroundMotion(self)  # sim/navground_backend.py
            self.contacts = self.apart = None
            # decide and advance: the motion's own methods (hot: no call in between)
            self.decide, self._cancel, self.advance = bodies.decide, bodies.cancel, bodies.advance
            return ()
        self.bodies = None
        self.apart = UntilApart(config)  # sim/apart.py: interference_mode="until_apart"
        self.contacts = ContactSearch(
            config, self.blocking, self.apart, self.exchanges, self.signals
        )  # sim/contacts.py
        legs = self.legs
        self.decide, self._cancel, self.advance = legs.decide, legs.cancel, self._run_events
        return (self.contacts, self.blocking, self.apart)

    # ------------------------------------------------------------------------------------------
    def place(self, start_vertices: tuple[int, ...], anomalies: tuple[int, ...] | None) -> None:
        """The start vertices and the anomalies (None: drawn at each reset) of the next
        episodes."""
        self.start_vertices = tuple(int(v) for v in start_vertices)
        self.fixed_anomalies = anomalies

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode at t = 0 with the episode generator ``rng``."""
        cfg, n, m = self.cfg, self.n, self.m
        self.events = events = Events()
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
        self.ground.start(rng, events, world)  # the truth's changes (sim/anomalies.py)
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
        self.robots = robots = Robots.start(self.start_vertices, self.legs.xy, start_wait, indexed)
        self.pairs = pairs = Pairs(n, indexed)
        self.visits = visits = Visits(n, m, self._routes)
        # each part's episode state; a part reads the states of the parts started before it
        self.failures.start(rng, events, world, robots, pairs)  # sim/failures.py
        failed = self.failures.state
        self.blocking.start(rng, events, robots, pairs, failed)  # sim/blocking.py
        if self.contacts is not None:  # the event backend's contact parts
            self.apart.start(robots, failed)  # sim/apart.py
            self.contacts.start(events, robots, pairs, failed)
        self.legs.start(events, robots)
        self.exchanges.start(world, pairs)
        self.visiting.start(events, world, visits, robots)
        if self._routes:
            visits.route_log = [(0.0, i, v) for i, v in enumerate(self.start_vertices)]
        for i, v in enumerate(self.start_vertices):
            self.visiting.visit(i, v, 0.0)
        self.channel.start(rng, events, robots)  # spawned last, only for a loss on
        self.readout.start(
            events, world, robots, pairs, visits, self.blocking.state, failed, self.channel.state
        )
        self._bind()
        if self.bodies is not None:
            self.bodies.start(rng)
        if self.knowledge is not None:
            self.knowledge.start(self, rng)

    def _bind(self) -> None:
        """The episode containers callers read on the simulator: their owners' very objects."""
        world, rob, pairs, vis = self.world, self.robots, self.pairs, self.visits
        blk, failed = self.blocking.state, self.failures.state
        # the world (sim/state.py World)
        self.anomalies, self.truth, self.schedule = world.anomalies, world.truth, world.schedule
        self.sensor, self.beliefs = world.sensor, world.beliefs
        self.tracker, self.detection = world.tracker, world.detection
        # the robots (sim/state.py Robots)
        self.vertex, self.prev, self.goal, self.plan = rob.vertex, rob.prev, rob.goal, rob.plan
        self.start_wait, self.pending, self.rest = rob.start_wait, rob.pending, rob.rest
        self.arrival, self.depart, self.travel = rob.arrival, rob.depart, rob.travel
        self.leg, self.leg_edge0, self.leg_arcs = rob.leg, rob.leg_edge0, rob.leg_arcs
        self.aborted, self.abandoned = rob.aborted, rob.abandoned
        self.cancelling, self.cancels = rob.cancelling, rob.cancels
        self.interference, self.distance, self.decisions = (
            rob.interference,
            rob.distance,
            rob.decisions,
        )
        # the pairs (sim/state.py Pairs)
        self.W, self.last_exchange, self.exchange_log = (
            pairs.W,
            pairs.last_exchange,
            pairs.exchange_log,
        )
        # the visits (sim/state.py Visits)
        self.last_visit, self.last_visit_by = vis.last_visit, vis.last_visit_by
        self.visit_count, self.visit_count_by = vis.visit_count, vis.visit_count_by
        self.visit_log, self.route_log, self.visit_reward = (
            vis.visit_log,
            vis.route_log,
            vis.visit_reward,
        )
        # the meetings (sim/blocking.py BlockingState)
        self.blocked_by, self.block_since, self.blocks = blk.blocked_by, blk.block_since, blk.blocks
        self.lost, self.yields, self.recoveries = blk.lost, blk.yields, blk.recoveries
        # the failures (sim/failures.py FailureState)
        self.alive, self.failed_at, self.failure_log = (
            failed.alive,
            failed.failed_at,
            failed.failure_log,
        )

    # ------------------------------------------------------------------------------------------
    # numbers of the episode state, read-only (their owners count them)
    @property
    def now(self) -> float:
        """The clock (``events.now``)."""
        return self.events.now

    @property
    def invalid_actions(self) -> int:
        """Actions the env layer replaced as invalid (``world.invalid_actions``)."""
        return self.world.invalid_actions

    @property
    def n_exchanges(self) -> int:
        """Belief exchanges so far (``pairs.n_exchanges``)."""
        return self.pairs.n_exchanges

    @property
    def exchange_base(self) -> int:
        """Episode index of ``exchange_log[0]`` (``pairs.exchange_base``)."""
        return self.pairs.exchange_base

    @property
    def n_visits(self) -> int:
        """Visits so far (``visits.n_visits``)."""
        return self.visits.n_visits

    @property
    def visit_base(self) -> int:
        """Episode index of ``visit_log[0]`` (``visits.visit_base``)."""
        return self.visits.visit_base

    @property
    def stalls(self) -> int:
        """Collisions that stalled both robots (``blocking.state.stalls``)."""
        return self.blocking.state.stalls

    @property
    def stall_draws(self) -> int:
        """Stall draws made (``blocking.state.stall_draws``)."""
        return self.blocking.state.stall_draws

    @property
    def robot_failures(self) -> int:
        """Robot failures so far (``failures.state.robot_failures``)."""
        return self.failures.state.robot_failures

    @property
    def exchanges_lost(self) -> int:
        """Exchange attempts lost (``channel.exchanges_lost``)."""
        return self.channel.exchanges_lost

    @property
    def messages_lost(self) -> int:
        """Coordination-message deliveries lost (``channel.messages_lost``)."""
        return self.channel.messages_lost

    @property
    def message_draws(self) -> int:
        """Coordination-message deliveries drawn (``channel.message_draws``)."""
        return self.channel.message_draws

    @property
    def exchange_draws(self) -> list | None:
        """The exchange channel's draws, when logged (``channel.exchange_draws``)."""
        return self.channel.exchange_draws

    @property
    def message_draws_log(self) -> list | None:
        """The message channel's draws, when logged (``channel.message_draws_log``)."""
        return self.channel.message_draws_log

    # ------------------------------------------------------------------------------------------
    # the calls: each delegates to its part
    def cancel(self, i: int) -> None:
        """Robot i (travelling) cancels its goal (the motion backend's ``cancel``); a failed
        robot ignores it (its software is down: the request is lost)."""
        if self.failures.state.alive[i]:
            self._cancel(i)

    def send(self, i: int, count: int = 1) -> None:
        """Robot i (deciding) sends ``count`` coordination messages (:meth:`LegPlanner.send`)."""
        self.legs.send(i, count)

    def wait(self, i: int, seconds: float) -> None:
        """Robot i (deciding) waits ``seconds`` more before departing (:meth:`LegPlanner.wait`)."""
        self.legs.wait(i, seconds)

    def count_invalid_action(self) -> None:
        """The env layer replaced one action as invalid (``invalid_actions``)."""
        self.world.invalid_actions += 1

    def metrics(self) -> dict:
        """Live team metrics (:meth:`Readout.metrics`)."""
        return self.readout.metrics()

    def summary(self) -> dict:
        """End-of-episode summary (:meth:`Readout.summary`)."""
        return self.readout.summary()

    def leg_distance_done(self, i: int) -> float:
        """Path length covered so far on robot i's current leg (:meth:`Readout.leg_distance_done`)."""
        return self.readout.leg_distance_done(i)

    def interval_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """Per vertex, the sum and number of completed revisit intervals (:meth:`Readout.interval_stats`)."""
        return self.readout.interval_stats()

    def idleness_integral(self, t: float | None = None) -> float:
        """Integral over [0, t] of the summed instantaneous idleness (:meth:`Visiting.idleness_integral`)."""
        return self.visiting.idleness_integral(t)

    def message_delivered(self, sender: int, receiver: int, t: float | None = None) -> bool:
        """Whether a coordination message reaches ``receiver`` (:meth:`Channel.message_delivered`)."""
        return self.channel.message_delivered(sender, receiver, t)

    def robots_remaining(self) -> int:
        """Robots working now (:meth:`Failures.robots_remaining`)."""
        return self.failures.robots_remaining()

    def position(self, i: int) -> tuple[float, float]:
        """Robot i's position (metres) now."""
        return position(self.plan[i], self.events.now)

    def moving(self, i: int) -> bool:
        """Whether robot i is travelling now (not dwelling at a vertex)."""
        return self.depart[i] <= self.events.now < self.arrival[i]

    # ------------------------------------------------------------------------------------------
    def _run_events(self) -> None:
        """The event backend's loop: pop each event and hand it to the part that handles its
        kind (the dispatch table), searching changed plans' pairs before each."""
        if self.done:
            raise SimError("the episode is over; call reset()")
        rob, ev = self.robots, self.events
        if rob.pending:
            raise SimError(f"robots {rob.pending} must decide before advance()")
        heap = ev.heap
        dur = self.cfg.duration
        dirty, pending = rob.dirty, rob.pending
        pop = heapq.heappop
        refresh = self.contacts.refresh
        handlers = self.handlers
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
            handlers[kind](a, b, t, ver)

    def _finish(self, t: float) -> None:
        self.events.now = t
        self.visiting.idle_advance(t)
        self.world.tracker._integrate(t)
        self.done = True
