"""The episode state of a :class:`~patrol_env.sim.core.PatrolSim` as data, made at each reset.

Five dataclasses hold what the simulator's parts share (docs/architecture.md, "Simulator"):

- :class:`Events`: the event heap, its sequence counter and the clock ``now``;
- :class:`World`: the ground truth, the anomaly schedule, the sensor, the beliefs and their
  trackers;
- :class:`Robots`: per robot, where it stands, its current leg and plan, its counters;
- :class:`Pairs`: per pair, the search versions and pending events, the exchange clocks, the
  exchange network and its log;
- :class:`Visits`: the visit counts and logs, and the idleness accumulators.

Each mechanism keeps its own state next to its code (``BlockingState`` in ``blocking.py``,
``ApartState`` in ``apart.py``, ``FailureState`` in ``failures.py``, ``ChannelState`` in
``channel.py``).  Per-robot and per-pair fields are python lists (fast scalar access in the
event loop) unless they are numpy arrays read by the metrics.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np

from patrol_env.sim.motion import INF, bbox


def trim_log(log: list, keep: int) -> int:
    """Drop all but the last ``keep`` entries of ``log`` (in place); the number dropped."""
    drop = len(log) - keep
    del log[:drop]
    return drop


@dataclass(eq=False)
class Events:
    """The event heap of ``(time, kind, a, b, seq, version)`` and the clock."""

    heap: list = field(default_factory=list)
    seq: itertools.count = field(default_factory=itertools.count)
    now: float = 0.0

    def push(self, t: float, kind: int, a: int, b: int, ver: int) -> None:
        heapq.heappush(self.heap, (t, kind, a, b, next(self.seq), ver))


@dataclass(eq=False)
class World:
    """The ground truth and what the robots believe of it."""

    rng: np.random.Generator
    anomalies: tuple[int, ...]
    truth_target: np.ndarray  # (m,) int8: the anomalies switched on
    truth: np.ndarray  # (m,) int8: the ground truth now
    schedule: list  # dynamic anomalies (sim/anomalies.py): (t, vertex, on) per change
    sensor: object = None  # perception.Sensor
    beliefs: np.ndarray | None = None  # (n, m) int8 in {-1, 0, 1}
    tracker: object = None  # metrics.BeliefTracker
    detection: object = None  # detection.DetectionTracker
    invalid_actions: int = 0  # counted by the env layer


@dataclass(eq=False)
class Robots:
    """Per robot (lists indexed by robot id): position, current leg and plan, counters."""

    vertex: list[int]  # the vertex reached or passed last
    prev: list[int]
    goal: list[int]
    plan: list[list]  # linear pieces (motion.py) up to the arrival and beyond
    start_wait: list[float]
    arrival: list[float] = None
    depart: list[float] = None
    travel: list[float] = None  # path length of the current leg
    leg: list[tuple[list[int], list[float]]] = None  # (vertices, cumulative lengths)
    leg_arcs: list[list[tuple[float, float, float, float]]] = None  # (t0, t1, s0, s1) pieces
    leg_xys: list[list] = None
    leg_edge0: list[tuple[int, int, float]] = None
    leg_end: list[float] = None  # path length at which the goal counts as reached
    seg: list[tuple] = None  # current trapezoid: (t, s, length, duration)
    leg_stops: list[int] = None  # "ros" interference stops on the current leg
    rest: list[tuple[int, int, float] | None] = None
    messages: list[int] = None  # coordination messages sent with the pending decision
    messages_sent: list[int] = None
    extra_wait: list[float] = None  # plain extra departure wait of the pending decision (s)
    aborted: list[int] = None  # legs abandoned
    abandoned: list[bool] = None  # the pending decision follows an abandoned leg
    cancelling: list[bool] = None  # cancelled (sim.cancel), braking to rest: ABORT next
    cancels: list[int] = None  # legs cancelled by sim.cancel
    braking: list[tuple | None] = None  # the latest braking arc piece
    version: list[int] = None  # of each robot's pending ARRIVE/PASS/ABORT events
    boxes: list[tuple[float, float, float, float]] = None  # bounding box of each plan
    box_cols: np.ndarray | None = None  # the boxes as columns (the pair index only)
    last_pause: list[float] = None
    interference: list[int] = None
    distance: list[float] = None
    decisions: list[int] = None
    pending: list[int] = None  # robots at a decision point, sorted
    dirty: set[int] = None  # robots whose plan changed since the last pair search

    @classmethod
    def start(cls, starts: tuple[int, ...], xy: list, start_wait: list[float], indexed: bool):
        """Every robot at rest on its start vertex, deciding."""
        n = len(starts)
        plan = [[(0.0, INF, *xy[v], 0.0, 0.0)] for v in starts]
        boxes = [bbox(p) for p in plan]
        return cls(
            vertex=list(starts),
            prev=[-1] * n,
            goal=list(starts),
            plan=plan,
            start_wait=start_wait,
            arrival=[0.0] * n,
            depart=[0.0] * n,
            travel=[0.0] * n,
            leg=[([v], [0.0]) for v in starts],
            leg_arcs=[[] for _ in range(n)],
            leg_xys=[[xy[v]] for v in starts],
            leg_edge0=[(v, v, 0.0) for v in starts],
            leg_end=[0.0] * n,
            seg=[(0.0, 0.0, 0.0, 0.0)] * n,
            leg_stops=[0] * n,
            rest=[None] * n,
            messages=[0] * n,
            messages_sent=[0] * n,
            extra_wait=[0.0] * n,
            aborted=[0] * n,
            abandoned=[False] * n,
            cancelling=[False] * n,
            cancels=[0] * n,
            braking=[None] * n,
            version=[0] * n,
            boxes=boxes,
            box_cols=np.array(boxes).T.copy() if indexed else None,
            last_pause=[-INF] * n,
            interference=[0] * n,
            distance=[0.0] * n,
            decisions=[0] * n,
            pending=list(range(n)),
            dirty=set(),
        )


@dataclass(eq=False)
class Pairs:
    """Per pair of robots (``[i][j]``, i < j unless noted): searches, exchanges, network."""

    n: int
    indexed: bool  # the pair index (sim/contacts.py): links of the pairs to search again
    pair_version: list[list[int]] = None  # of the pair's pending events
    pair_pending: list[list[int]] = None  # live events of pair (i < j)
    links: list[set[int]] | None = None
    last_exchange: list[list[float]] = None  # with exchange_timers="robot": [a][b] is a's clock
    W: np.ndarray = None  # (n, n) exchanges per pair
    exchange_log: list[tuple[float, int, int]] = field(default_factory=list)
    exchange_base: int = 0  # episode index of exchange_log[0]
    n_exchanges: int = 0
    comp: list[int] = None  # union-find over the exchange network
    n_comp: int = 0
    ac_cache: tuple[float, float] | None = (0.0, 0.0)  # algebraic connectivity (readout)
    acb_cache: float | None = None

    def __post_init__(self) -> None:
        n = self.n
        self.pair_version = [[0] * n for _ in range(n)]
        self.pair_pending = [[0] * n for _ in range(n)]
        self.links = [set() for _ in range(n)] if self.indexed else None
        self.last_exchange = [[-INF] * n for _ in range(n)]
        self.W = np.zeros((n, n), dtype=np.int64)
        self.comp = list(range(n))
        self.n_comp = n

    def link(self, i: int, j: int) -> None:
        """Pair i, j has pending events or a blocking relation: the pair index (sim/contacts.py)
        searches it again when either robot's plan changes."""
        links = self.links
        if links is not None:
            links[i].add(j)
            links[j].add(i)


@dataclass(eq=False)
class Visits:
    """Visits per vertex (and robot), their logs, and the idleness accumulators."""

    n: int
    m: int
    routes: bool  # record_trajectories: the route log is kept
    last_visit: np.ndarray = None  # (m,)
    lastv: list[float] = None  # python mirror of last_visit (fast scalar access)
    last_visit_by: np.ndarray = None  # (n, m)
    visit_count: np.ndarray = None  # (m,) int64
    visit_count_by: np.ndarray = None  # (n, m) int64
    visit_log: list[tuple[float, int, int]] = field(default_factory=list)
    visit_base: int = 0  # episode index of visit_log[0]
    n_visits: int = 0
    cycles_at: int = -1  # n_visits when the complete cycles were last counted
    cycles: int = 0
    route_log: list[tuple[float, int, int]] = field(default_factory=list)
    seen: list[bool] = None
    isum: list[float] = None  # per vertex, the sum of its completed revisit intervals
    icnt: list[int] = None  # and their number
    worst: float = 0.0
    psum: float = 0.0  # pooled intervals: sum, sum of squares, number
    psq: float = 0.0
    nint: int = 0
    mean_sum: float = 0.0  # sum over vertices with an interval of their mean interval
    n_with: int = 0
    slast: float = 0.0  # sum of last_visit
    idle_int: float = 0.0  # idleness integral up to t_idle
    t_idle: float = 0.0
    visit_reward: list[float] = None  # idleness collected by each robot's visits

    def idleness_integral(self, t: float) -> float:
        """Integral over [0, t] of the summed instantaneous idleness of all vertices."""
        dt = t - self.t_idle
        return self.idle_int + dt * (self.m * (t + self.t_idle) * 0.5 - self.slast)

    def __post_init__(self) -> None:
        n, m = self.n, self.m
        self.last_visit = np.zeros(m)
        self.lastv = [0.0] * m
        self.last_visit_by = np.zeros((n, m))
        self.visit_count = np.zeros(m, dtype=np.int64)
        self.visit_count_by = np.zeros((n, m), dtype=np.int64)
        self.seen = [False] * m
        self.isum = [0.0] * m
        self.icnt = [0] * m
        self.visit_reward = [0.0] * n
