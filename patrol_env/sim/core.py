"""The event-driven simulator core: plain numpy/python, no PettingZoo.

Time is continuous.  Events sit in a heap of ``(time, kind, a, b, seq, version)``: at equal times events are applied
by kind, then by the robot ids ``a``, ``b``, and the ``itertools.count`` sequence makes the rest
deterministic (SimPy's scheme).  Kinds, in the order they are applied at equal times:

1. ``TRUTH``  the ground truth changes (an anomaly appears);
2. ``ARRIVE`` robot ``a`` reaches its goal: visit, measurement, the robot must decide;
3. ``PASS``   robot ``a`` passes vertex ``b`` on a multi-edge path (a visit if ``visit_on_pass``);
4. ``EXCH``   robots ``a < b`` exchange beliefs (equal-time exchanges: lower ``a``, then lower
   ``b`` first; with ``exchange_timers="robot"`` each robot whose own clock ran out
   initiates one, ``a`` first: :meth:`ContactSearch._exchange`);
5. ``INTF``   robot ``a`` (higher id) comes within ``interference_distance`` of robot ``b``
   (lower id): it pauses, stops (``"ros"``) or counts an interference (``"until_apart"``);
6. ``ABORT``  robot ``a`` abandons its leg (``interference_mode="ros"``, resends used up, or
   at rest after :meth:`LegPlanner.cancel`) and must decide again, no visit registered;
7. ``BLOCK``  robot ``a`` stops: robot ``b`` (lower id) is within ``blocking_clearance``;
8. ``UNBLOCK`` robot ``a`` goes on: ``b`` has been clear for ``blocking_resume_delay``;
9. ``APART``  robots ``a`` (higher id) and ``b`` are farther than ``interference_distance``
   again (``interference_mode="until_apart"``: :meth:`UntilApart._apart_exit`).
10. ``RECOVER`` blocked robot ``a`` has run move_base's recovery behaviours: it aborts, backs up
   and resends its goal (``recovery``; docs/model.md, "Meetings in narrow passages");
11. ``STALL`` robot ``a`` collides with robot ``b``, which it blocked: a stall is drawn;
12. ``FAIL``  robot ``a`` fails (``failures``, ``failure_rate``; :mod:`patrol_env.sim.failures`);
13. ``REVIVE`` failed robot ``a`` comes back (``recovery_time``) and must decide.

A robot stands either at a vertex or, after a goal reached within ``goal_tolerance`` or an
abandoned leg, at a *rest point* ``(a, b, d)`` on edge (a, b), ``d`` metres from a (heading
a -> b); its next leg starts there and leaves the edge by the nearer end (shortest path).
Each leg's motion is kept as *arc pieces* ``(t0, t1, s0, s1)`` (path length s0 -> s1 covered at a
constant rate on [t0, t1]); the plan's linear pieces are derived from them (motion.arc_plan).

Every robot follows a *plan* of linear pieces (see :mod:`patrol_env.sim.motion`) known up to its next
arrival ``T_i``.  For each pair the first contact after the pair's timeout is searched exactly on
``[now, min(T_i, T_j)]``; whenever a robot's plan changes (a decision or an interference pause),
its pairs are searched again from the current time, so each pair's timeline is covered exactly
once and stale events are dropped by a version number.  The pair search and the interference
pause live in :mod:`patrol_env.sim.contacts`, robots as obstacles and the meetings in
narrow passages (their state and their events, kinds 7, 8, 10 and 11) in
:mod:`patrol_env.sim.blocking`, robot failures (kinds 12, 13) in
:mod:`patrol_env.sim.failures`, the live metrics and the summary in
:mod:`patrol_env.sim.readout`; this module holds the episode state and the event loop.

Usage::

    sim = PatrolSim(graph, config)
    sim.reset(seed=0)
    while not sim.done:
        for i in sim.pending:              # robots at a decision point
            sim.decide(i, goal)
        sim.advance()                      # to the next decision point or the end
    sim.summary()
"""

from __future__ import annotations

import heapq
import itertools
from typing import TYPE_CHECKING

import numpy as np

from patrol_env.sim import metrics as M
from patrol_env.sim.anomalies import build_schedule
from patrol_env.sim.apart import UntilApart
from patrol_env.sim.blocking import BLOCKING_EVENTS, Blocking
from patrol_env.sim.channel import Channel
from patrol_env.sim.contacts import INDEX_FROM, ContactSearch
from patrol_env.sim.contacts import trim_log as _trim
from patrol_env.sim.detection import DetectionTracker
from patrol_env.sim.events import ABORT, APART, ARRIVE, EXCH, INTF, PASS, TRUTH, SimError
from patrol_env.sim.failures import FAILURE_EVENTS, Failures
from patrol_env.sim.legs import LegPlanner
from patrol_env.sim.motion import INF, bbox, position
from patrol_env.sim.perception import Sensor, flip_table, fuse_vectors, fuse_vectors_fork
from patrol_env.sim.readout import Readout

if TYPE_CHECKING:  # the config type only; the simulator imports nothing of the env layer
    from patrol_env.config import PatrolConfig

__all__ = ["LOG_WINDOW", "PatrolSim", "SimError"]

#: Without ``record_series`` or ``record_trajectories`` the visit and exchange logs keep only
#: their latest entries (at least this many, and at least n * (m + 1): more than one step can
#: add, so a policy reading ``view.visit_log_since`` every step never misses one), so long
#: episodes run in flat memory; the counters (``n_visits``, ``n_exchanges``) stay exact.
LOG_WINDOW = 1024


class PatrolSim(LegPlanner, ContactSearch, Blocking, UntilApart, Failures, Readout, Channel):
    """One patrol episode at a time on a fixed graph and config (see module docstring)."""

    #: team size from which the pair search visits only the pairs that can change (same result)
    index_from = INDEX_FROM

    def __init__(
        self,
        graph,
        config: PatrolConfig,
        start_vertices: tuple[int, ...],
        anomalies: tuple[int, ...] | None,
    ) -> None:
        self.graph = graph
        self.cfg = config
        self.n = config.n_robots
        self.m = graph.n_vertices
        self.q = config.quorum
        self.start_vertices = tuple(int(v) for v in start_vertices)
        self.fixed_anomalies = anomalies  # None: drawn at reset ("random")
        self.xy = [(float(x), float(y)) for x, y in graph.pos]
        self._paths: dict[tuple[int, int], tuple[list[int], list, list[float], float]] = {}
        self._boxes: dict[tuple[int, int], tuple[float, float, float, float]] = {}
        self._turns: dict[tuple[int, int, int], float] = {}
        self._shapes: dict[tuple, tuple] = {}
        self.flip = flip_table(
            config.noise, config.robot_noise or (0.0,) * self.n, config.vertex_noise
        )
        self._fuse_vec = fuse_vectors_fork if config.fusion == "fork" else fuse_vectors
        self._one_sided = config.exchange_timers == "robot"  # the fork's per-robot clocks
        self._sense_next = config.sense_at == "next_goal"
        self._zero_until = (
            config.anomaly_appear_time if config.reading_before_appear == "zero" else 0.0
        )
        # the reading replaces the belief (the fork's fusion with a decided reading does too)
        self._overwrite = config.measurement_update == "overwrite" or config.fusion == "fork"
        self.r2 = config.comm_range**2
        self.d2 = config.interference_distance**2
        # a pair leaving the distance is at it (up to rounding) when it is searched for its
        # next contact: the separation is taken just beyond it, as for the blocking exit
        self._d2_out = self.d2 * (1.0 + 1e-9)
        self._intf = config.interference_mode != "none"
        self._apart = config.interference_mode == "until_apart"  # count until apart, no stop
        self._init_passages(graph, config)  # sim/blocking.py
        self._init_channels(config)  # sim/channel.py: message and exchange loss
        self._init_failures(config)  # sim/failures.py
        self.done = True

    # ------------------------------------------------------------------------------------------
    # ------------------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode at t = 0 with the episode generator ``rng``."""
        cfg, n, m = self.cfg, self.n, self.m
        self.rng = rng
        self.now = 0.0
        self.done = False
        self._heap: list = []
        self._seq = itertools.count()
        if self.fixed_anomalies is None:
            anomalies = tuple(sorted(int(v) for v in rng.choice(m, cfg.n_anomalies, replace=False)))
        else:
            anomalies = self.fixed_anomalies
        self.anomalies = anomalies
        self.truth_target = np.zeros(m, dtype=np.int8)
        self.truth_target[list(anomalies)] = 1
        self.truth = np.zeros(m, dtype=np.int8)
        if cfg.anomaly_appear_time <= 0.0:
            self.truth[:] = self.truth_target
            self._schedule_switch(0.0, on=True)
        elif cfg.anomaly_appear_time < cfg.duration:
            self._push(cfg.anomaly_appear_time, TRUTH, 1, 0, 0)
        # dynamic anomalies (sim/anomalies.py): one TRUTH event (a = 2, b = index) per change
        self.schedule = build_schedule(cfg, self.graph.neighbors, anomalies, rng)
        for k, change in enumerate(self.schedule):
            self._push(change[0], TRUTH, 2, k, 0)
        # start jitter: drawn before the sensor's first block (nothing drawn when it is 0)
        self.start_wait = (
            rng.uniform(0.0, cfg.start_jitter, n).tolist() if cfg.start_jitter > 0.0 else [0.0] * n
        )
        self.sensor = Sensor(self.flip, rng)
        self.beliefs = np.zeros((n, m), dtype=np.int8)
        self.tracker = M.BeliefTracker(self.beliefs, self.truth, self.q, 0.0, cfg.record_series)
        self.detection = DetectionTracker(self.truth, 0.0)  # sim/detection.py
        self.tracker.listener = self.detection.consensus
        # robots
        self.vertex = list(self.start_vertices)
        self.prev: list[int] = [-1] * n
        self.goal = list(self.start_vertices)
        self.plan: list[list] = [[(0.0, INF, *self.xy[v], 0.0, 0.0)] for v in self.vertex]
        self.arrival = [0.0] * n
        self.depart = [0.0] * n
        self.travel = [0.0] * n  # path length of the current leg
        self.leg: list[tuple[list[int], list[float]]] = [([v], [0.0]) for v in self.vertex]
        self.leg_arcs: list[list[tuple[float, float, float, float]]] = [[] for _ in range(n)]
        self.leg_xys: list[list] = [[self.xy[v]] for v in self.vertex]
        self.leg_edge0: list[tuple[int, int, float]] = [(v, v, 0.0) for v in self.vertex]
        self.leg_end = [0.0] * n  # path length at which the goal counts as reached
        self.seg = [(0.0, 0.0, 0.0, 0.0)] * n  # current trapezoid: (t, s, length, duration)
        self.leg_stops = [0] * n  # "ros" interference stops on the current leg
        self.rest: list[tuple[int, int, float] | None] = [None] * n
        self.messages = [0] * n  # coordination messages sent with the pending decision
        self.messages_sent = [0] * n
        self.extra_wait = [0.0] * n  # plain extra departure wait of the pending decision (s)
        self.aborted = [0] * n  # legs abandoned
        self.abandoned = [False] * n  # the pending decision follows an abandoned leg
        self.cancelling = [False] * n  # cancelled (sim.cancel), braking to rest: ABORT next
        self.cancels = [0] * n  # legs cancelled by sim.cancel
        self.braking: list[tuple | None] = [None] * n  # the latest braking arc piece
        self._reset_passages(rng)  # sim/blocking.py: blocks, yields, recoveries, stalls
        self._reset_failures(rng)  # sim/failures.py: who works, the failure events
        self.version = [0] * n
        self.boxes = [bbox(p) for p in self.plan]
        # the pair index (sim/contacts.py, from INDEX_FROM robots): box columns, pair links
        indexed = n >= self.index_from
        self._box_cols = np.array(self.boxes).T.copy() if indexed else None
        self._links: list[set[int]] | None = [set() for _ in range(n)] if indexed else None
        self.last_pause = [-INF] * n
        self.interference = [0] * n
        # interference_mode="until_apart": pairs (i < j) within the distance, per robot the
        # number of lower-id robots within it, and whether its current leg has counted
        self._inside = [[False] * n for _ in range(n)] if self._apart else None
        self._near_lower = [0] * n
        self._counted = [False] * n
        self.distance = [0.0] * n
        self.decisions = [0] * n
        self.pending: list[int] = list(range(n))
        self._dirty: set[int] = set()
        # pairs
        self.pair_version = [[0] * n for _ in range(n)]
        self._pair_pending = [[0] * n for _ in range(n)]  # live events of pair (i<j)
        self._reach = max(
            cfg.comm_range,
            cfg.interference_distance if self._intf else 0.0,
            cfg.blocking_clearance if self._blocking else 0.0,
        )
        self.last_exchange = [[-INF] * n for _ in range(n)]
        self.W = np.zeros((n, n), dtype=np.int64)
        self._diag = np.diag_indices(n)
        # logs (see _trim): complete with record_series / record_trajectories, else a window
        self._keep_logs = cfg.record_series or cfg.record_trajectories
        self._log_window = max(LOG_WINDOW, n * m + n)
        self.exchange_log: list[tuple[float, int, int]] = []
        self.exchange_base = 0  # episode index of exchange_log[0]
        self.n_exchanges = 0
        self._ac_cache: tuple[float, float] | None = (0.0, 0.0)
        self._acb_cache: float | None = None
        # visits and idleness
        self.last_visit = np.zeros(m)
        self._lastv = [0.0] * m  # python mirror of last_visit (fast scalar access)
        self.last_visit_by = np.zeros((n, m))
        self.visit_count = np.zeros(m, dtype=np.int64)
        self.visit_count_by = np.zeros((n, m), dtype=np.int64)
        self.visit_log: list[tuple[float, int, int]] = []
        self.visit_base = 0  # episode index of visit_log[0]
        self.n_visits = 0
        self._cycles_at = -1
        self._cycles = 0
        self._routes = cfg.record_trajectories
        self.route_log: list[tuple[float, int, int]] = (
            [(0.0, i, v) for i, v in enumerate(self.vertex)] if self._routes else []
        )
        self._seen = [False] * m
        self._isum = [0.0] * m
        self._icnt = [0] * m
        self._worst = 0.0
        self._psum = 0.0
        self._psq = 0.0
        self._nint = 0
        self._mean_sum = 0.0  # sum over vertices with an interval of their mean interval
        self._n_with = 0
        self._comp = list(range(n))  # union-find over the exchange network
        self._n_comp = n
        self._slast = 0.0  # sum of last_visit
        self._idle_int = 0.0
        self._t_idle = 0.0
        self.visit_reward = [0.0] * n  # idleness collected by each robot's visits
        self.invalid_actions = 0
        for i, v in enumerate(self.vertex):
            self._visit(i, v, 0.0)
        self._reset_channels(rng)  # sim/channel.py: spawned last, only when a loss is on

    # ------------------------------------------------------------------------------------------
    def _push(self, t: float, kind: int, a: int, b: int, ver: int) -> None:
        heapq.heappush(self._heap, (t, kind, a, b, next(self._seq), ver))

    def _idle_advance(self, t: float) -> None:
        dt = t - self._t_idle
        if dt > 0.0:
            self._idle_int += dt * (self.m * (t + self._t_idle) * 0.5 - self._slast)
            self._t_idle = t

    def idleness_integral(self, t: float | None = None) -> float:
        """Integral over [0, t] of the summed instantaneous idleness of all vertices."""
        t = self.now if t is None else t
        dt = t - self._t_idle
        return self._idle_int + dt * (self.m * (t + self._t_idle) * 0.5 - self._slast)

    def _visit(self, i: int, v: int, t: float) -> None:
        """Register a visit of robot i to vertex v at time t, and its measurement."""
        dt = t - self._t_idle  # _idle_advance(t), inlined
        if dt > 0.0:
            self._idle_int += dt * (self.m * (t + self._t_idle) * 0.5 - self._slast)
            self._t_idle = t
        last = self._lastv[v]
        if self._seen[v]:
            iv = t - last
            icnt, isum = self._icnt, self._isum
            c = icnt[v]
            if c:
                self._mean_sum -= isum[v] / c
            else:
                self._n_with += 1
            total = isum[v] + iv
            isum[v] = total
            icnt[v] = c + 1
            self._mean_sum += total / (c + 1)
            self._psum += iv
            self._psq += iv * iv
            self._nint += 1
            if iv > self._worst:
                self._worst = iv
        else:
            self._seen[v] = True
        gain = t - last
        self.visit_reward[i] += gain
        self._slast += gain
        self.last_visit[v] = t
        self._lastv[v] = t
        self.last_visit_by[i, v] = t
        self.visit_count[v] += 1
        self.visit_count_by[i, v] += 1
        log = self.visit_log
        log.append((t, i, v))
        self.n_visits += 1
        if len(log) > 2 * self._log_window and not self._keep_logs:
            self.visit_base += _trim(log, self._log_window)
        if not self._sense_next:
            self._measure(i, v, t)

    def _measure(self, i: int, v: int, t: float) -> None:
        """Robot i measures vertex v at time t (``sense_at``) and updates its belief."""
        if t < self._zero_until:  # the fork's service answers "no" until the appearance
            reading = 0
        else:
            reading = self.sensor.read(i, int(self.truth[v]), v)
        if reading:  # a 0 reading opens nothing in the detection tracker
            self.detection.reading(t, v, reading)
        old = int(self.beliefs[i, v])
        code = 1 if reading else -1
        if self._overwrite:
            new = code
        else:  # perception.fuse(old, code), inlined
            s = old + code
            new = 1 if s > 1 else (-1 if s < -1 else s)
        if new != old:
            self.beliefs[i, v] = new
            self.tracker.changed_one(i, v, old, t)

    # ------------------------------------------------------------------------------------------
    # ------------------------------------------------------------------------------------------
    # ------------------------------------------------------------------------------------------
    def advance(self) -> None:
        """Run events until some robot must decide (``pending``) or the episode ends (``done``)."""
        if self.done:
            raise SimError("the episode is over; call reset()")
        if self.pending:
            raise SimError(f"robots {self.pending} must decide before advance()")
        heap = self._heap
        dur = self.cfg.duration
        dirty, pending, version = self._dirty, self.pending, self.version
        pair_version, pair_pending = self.pair_version, self._pair_pending
        pop = heapq.heappop
        while True:
            if dirty:
                self._refresh()
            if pending and (not heap or heap[0][0] > self.now):
                return
            if not heap or heap[0][0] > dur:
                self._finish(dur)
                return
            t, kind, a, b, _, ver = pop(heap)
            self.now = t
            if kind == ARRIVE:
                if ver == version[a]:
                    self._arrive(a, b, t)
            elif kind == EXCH:
                if ver == pair_version[a][b]:
                    pair_pending[a][b] -= 1
                    self._exchange(a, b, t)
            elif kind == PASS:
                if ver == version[a]:
                    self.prev[a] = self.vertex[a]
                    self.vertex[a] = b
                    if self._routes:
                        self.route_log.append((t, a, b))
                    if self.cfg.visit_on_pass:
                        self._visit(a, b, t)
            elif kind == INTF:
                if ver == self.pair_version[b][a]:
                    self._pair_pending[b][a] -= 1
                    if self._apart:
                        self._apart_enter(a, b, t)
                    elif self.cfg.interference_mode == "ros":
                        self._ros_stop(a, t)
                    else:
                        self._pause(a, t)
            elif kind == ABORT:
                if ver == self.version[a]:
                    self._abort(a, t)
            elif kind == APART:
                if ver == pair_version[b][a]:
                    pair_pending[b][a] -= 1
                    self._apart_exit(a, b, t)
            elif kind in BLOCKING_EVENTS:  # BLOCK, UNBLOCK, RECOVER, STALL (sim/blocking.py)
                self._blocking_event(kind, a, b, t, ver)
            elif kind in FAILURE_EVENTS:  # FAIL, REVIVE (sim/failures.py)
                self._failure_event(kind, a, b, t, ver)
            else:  # TRUTH: a = 1 switches the anomalies on, 0 off, 2 applies change b
                if a == 2:
                    _, v, on = self.schedule[b]
                    self.truth[v] = on
                else:
                    self.truth[:] = self.truth_target if a else 0
                self.tracker.retruth(self.truth, t)
                self.tracker.consensus_time = None
                self.tracker._after(t)
                self.detection.truth(t, self.truth)
                if a != 2:
                    self._schedule_switch(t, on=bool(a))

    def _schedule_switch(self, t: float, on: bool) -> None:
        """Intermittent anomalies: the next on/off switch after the one at time t."""
        cfg = self.cfg
        if cfg.anomaly_on_time <= 0.0:
            return
        nxt = t + (cfg.anomaly_on_time if on else cfg.anomaly_off_time)
        if nxt < cfg.duration:
            self._push(nxt, TRUTH, 0 if on else 1, 0, 0)

    def _arrive(self, i: int, g: int, t: float) -> None:
        end = self.leg_end[i]
        self.rest[i] = None
        self.abandoned[i] = False
        if self.cfg.goal_tolerance > 0.0:  # reached within the tolerance: on the last edge?
            a, b, d = self.rest_at(i, end)
            if d < float(self.graph.cost[a, b]) - 1e-9:
                self.rest[i] = (a, b, d)
        self.prev[i] = self.vertex[i]
        self.vertex[i] = g
        self.distance[i] += self.travel[i]
        self.travel[i] = 0.0
        if self._routes:
            self.route_log.append((t, i, g))
        self._visit(i, g, t)
        self.pending.append(i)
        self.pending.sort()

    def _finish(self, t: float) -> None:
        self.now = t
        self._idle_advance(t)
        self.tracker._integrate(t)
        self.done = True

    # ------------------------------------------------------------------------------------------
    def position(self, i: int) -> tuple[float, float]:
        """Robot i's position (metres) now."""
        return position(self.plan[i], self.now)

    def moving(self, i: int) -> bool:
        """Whether robot i is travelling now (not dwelling at a vertex)."""
        return self.depart[i] <= self.now < self.arrival[i]
