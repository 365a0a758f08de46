"""The Bayesian family (docs/baselines.md): GBS, SEBS and CBLS, as in ROS patrolling_sim.

Notation: ``I(v)`` is the shared idleness in seconds (``view.idleness()``: every robot's visits,
over the coordination channel); ``c`` is the edge cost in the reference simulator's units,
``graph.native_cost`` (pixels for ``.graph`` maps, metres otherwise), kept in those units inside
every formula that mixes costs and idleness; ``N`` is the team size.

GBS (Greedy Bayesian Strategy)
    For each neighbour v of the current vertex: ``g = I(v) / max(c, edge_min)`` and
    ``P = G1 ** (1 - g / G2)`` when ``g < G2``, else 1 (:func:`gbs_probability`); go to the argmax
    (ties at random with ``self.rng``).  G2 and edge_min come, in this order, from the explicit
    parameters ``G2`` / ``edge_min``, from ``map_tables[graph.name]`` (the reference's per-map
    values; cumberland by default) and from ``base_G2 = 100`` / ``base_edge_min = 1``.  A team
    size missing from a map's ``G2`` table gets ``base_G2`` when ``table_fallback="default"``
    (our reading of the reference: G2 is set only for the listed sizes, else it keeps 100), or
    the value of the nearest listed size (ties to the smaller team) with ``"nearest"``;
    the map's ``edge_min`` applies in both cases (:func:`resolve_gbs_constants`).
SEBS (State Exchange Bayesian Strategy)
    GBS's P with ``G2 = 100`` and ``edge_min = 1`` on every map (no per-map table); when k >= 1
    OTHER robots intend v (their announced goal, :meth:`ScriptedPolicy.intentions`, which includes
    the goals chosen earlier in the same ``act`` call; a robot that has not decided yet at t = 0
    announces nothing, as the reference's ``tab_intention`` starts at -1, SEBS_Agent.cpp:128-131),
    P(v) is multiplied by
    ``base ** (N - k) / (base ** N - 1)`` with ``base = factor_base = 2`` (:func:`sebs_factor`).
    Argmax, ties at random.
CBLS (Concurrent Bayesian Learning Strategy)
    Shared state, rebuilt by every robot from the coordination channel: for each vertex the visit
    count ``n_v`` and the running mean ``a_v`` of the idleness found at a visit.  Both start at 0
    and every entry ``(t, robot, v)`` of ``view.visit_log`` is folded in once, in log order, by
    ``a_v <- (a_v n_v + (t - last_v)) / (n_v + 1); n_v <- n_v + 1; last_v <- t`` (``last_v``
    starts at 0).  The start visits at t = 0 are the first log entries, so a start vertex begins
    with ``n_v = 1, a_v = 0`` and any other vertex with ``n_v = 0, a_v = 0``.  The log is read
    incrementally (an index of the entries already folded in), never rescanned.  At t = 0 a
    robot knows only its own start visit and those of the robots that have already decided
    (:meth:`visit_counts`; the reference sets ``node_count = 1`` at the own start only,
    CBLS_Agent.cpp:134-139, and counts another robot's start when its first message arrives).
    A(v) is 0 everywhere at t = 0, so this changes no decision while messages are instantaneous.
    ``A(v) = (a_v n_v + I(v)) / (n_v + 1)``.  (The intervals telescope: ``a_v n_v`` is the time
    of v's latest visit, so ``A(v) = t / (n_v + 1)``; the running mean is kept as specified.)
    Private: a weight ``w(u -> v)`` per directed arc, initially 1, one table per robot.
    Decision at c: the candidates C are the neighbours not intended by another robot (intentions
    as for SEBS: none from robots that have not decided at t = 0), in the ``.graph`` file's
    neighbour order (``meta["file_neighbors"]``; id order for graphs without a file), or all
    neighbours if none is free; ``|C| = 1`` -> take it (nothing is stored, so nothing is learnt
    at the next arrival).  Prior ``p(v) = A(v)`` if deg(v) = 1; else ``m(v) = max A(u)`` over
    v's neighbours u not intended by others (0 if none, and 0 when no neighbour of c was free:
    algorithms.cpp:3771, ``all_neigh_occupied``; c itself is one of them) and
    ``p(v) = A(v)`` if ``m(v) <= m_threshold`` else ``prior_self A(v) + prior_neighbor m(v)``
    (0.75 / 0.25); normalised, uniform if the sum is ``<= prior_sum_threshold`` (0.001).
    Posterior ``q(v) ∝ p(v) w(c -> v)``; argmax; ties (within 1e-12 relative) go to the LAST of
    the candidates with the smallest edge cost in C's order (the ``<=`` scan of
    algorithms.cpp:3901-3940).  No random numbers.
    Stored: (c, C, H) with ``H = min(1, -sum q log2 q / log2 |C|)`` (0 log 0 = 0).
    Learning, at the robot's next own arrival (its next decision), if (c, C, H) was stored:
    ``delta = 1 - H``; the current shared idleness of the stored candidates C is read (the vertex
    just reached has I = 0, as the own visit is already registered); candidates whose I equals the
    max get ``w(c -> v) += delta``, those whose I equals the min get ``w(c -> v) -= delta`` (a
    candidate that is both, i.e. all equal, counts as min); each w is clamped to
    ``[w_min, w_max] = [0.5, 2.0]``.

Delivery (``delivery``, ``poll_period``; docs/baselines.md, As the reference code runs them)
    ``delivery="global"``: every robot reads the exact shared idleness (``view.idleness()``) and
    the announced goals, as above.  ``delivery="tables"``: every robot keeps the reference's
    private tables (``last_seen`` = its ``last_visit``, ``inst`` = its
    ``instantaneous_idleness`` as of its last update, ``tab_intention``; CBLS also
    ``node_count`` and ``avg_idleness``), changed only by its own arrivals
    (``update_idleness``, PatrolAgent.cpp:465-476; CBLS_Agent.cpp:148-164; none at the first
    decision and none after an abandoned leg) and by the messages ``(vertex reached,
    intention)`` that each decision sends, applied as :mod:`baselines.delivery` models the
    reference's polling (after the sender's ``message_delay``; one per poll of
    ``poll_period`` = 1/30 s; a visit is recorded at the poll instant).  The decision then
    reads ``inst`` (the idleness of the robot's last table update, which at a decision is
    the decision instant), and the CBLS running mean folds a visit with the idleness of the
    previous update (CBLS_Agent.cpp:158, 231).  A robot's own start vertex starts with
    last_visit 0.1 (PatrolAgent.cpp:180).  ``delivery=None`` (default): "tables" when the
    config models the reference agent's loop (``baselines.delivery.reference_agent_loop``:
    the ``ros`` and ``fork`` presets), else "global".

All three are neighbour-to-neighbour policies (``action_mode = "neighbors"``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines.base import ScriptedPolicy
from baselines.delivery import POLL_PERIOD, Mailbox, resolve_delivery

#: the reference's per-map GBS constants (G2 per team size, edge_min in pixels)
#: a robot's own start vertex starts with last_visit 0.1 s (PatrolAgent.cpp:180, CBLS_Agent.cpp:137)
START_LAST_VISIT = 0.1
#: the message-delivery parameters every Bayesian policy takes (module docstring, "Delivery")
DELIVERY_DEFAULTS: dict[str, Any] = {"delivery": None, "poll_period": POLL_PERIOD}

CUMBERLAND_TABLE: dict[str, Any] = {
    "edge_min": 50.0,
    "G2": {1: 152.0, 2: 100.4, 4: 80.74, 6: 77.0, 8: 63.5, 12: 63.5},
}


def gbs_probability(g: np.ndarray | float, G1: float, G2: float) -> np.ndarray:
    """GBS's P for normalised idleness g: ``G1 ** (1 - g / G2)`` when ``g < G2``, else 1."""
    g = np.asarray(g, dtype=np.float64)
    return np.where(g < G2, np.power(G1, 1.0 - np.minimum(g, G2) / G2), 1.0)


def sebs_factor(n: int, k: int, base: float = 2.0) -> float:
    """SEBS's likelihood factor for a vertex intended by k >= 1 other robots of a team of n."""
    if k <= 0:
        return 1.0
    return base ** (n - k) / (base**n - 1.0)


def resolve_gbs_constants(
    graph_name: str,
    n: int,
    G2: float | None,
    edge_min: float | None,
    map_tables: Mapping[str, Mapping[str, Any]],
    base_G2: float,
    base_edge_min: float,
    table_fallback: str = "default",
) -> tuple[float, float]:
    """(G2, edge_min) for a map and team size n (the precedence rules of the module docstring)."""
    if table_fallback not in ("default", "nearest"):
        raise ValueError(f"table_fallback must be 'default' or 'nearest', got {table_fallback!r}")
    table = map_tables.get(graph_name, {})
    g2_table = {int(k): float(v) for k, v in dict(table.get("G2", {})).items()}
    if G2 is None:
        if n in g2_table:
            G2 = g2_table[n]
        elif g2_table and table_fallback == "nearest":
            G2 = g2_table[min(g2_table, key=lambda s: (abs(s - n), s))]
        else:
            G2 = base_G2
    if edge_min is None:
        edge_min = float(table.get("edge_min", base_edge_min))
    if not (G2 > 0 and math.isfinite(G2)):
        raise ValueError(f"G2 must be positive and finite, got {G2}")
    return float(G2), float(edge_min)


def file_neighbour_order(graph) -> list[tuple[int, ...]]:
    """Each vertex's neighbours in the ``.graph`` file's order (``meta["file_neighbors"]``, a
    repeated neighbour kept once), or in id order for graphs without a file."""
    rows = graph.meta.get("file_neighbors")
    if rows is None:
        return [tuple(int(u) for u in nb) for nb in graph.neighbors]
    return [tuple(dict.fromkeys(int(u) for u in row)) for row in rows]


class _NeighbourPolicy(ScriptedPolicy):
    """Shared helpers: neighbour lists and native edge costs per vertex, precomputed per episode,
    and the intentions the other robots have announced."""

    def _setup_arcs(self) -> None:
        cost = self.graph.native_cost
        self._nb = [tuple(int(u) for u in nb) for nb in self.graph.neighbors]
        self._nb_arr = [np.asarray(nb, dtype=np.intp) for nb in self._nb]
        self._nb_cost = [cost[c, self._nb_arr[c]].astype(np.float64) for c in range(self.m)]
        # robots that have not announced an intention yet: all of them at t = 0
        self._silent = set(range(self.n)) if self.view.time == 0.0 else set()

    def _setup_delivery(self) -> None:
        """``delivery`` resolved against the env's config; the private tables when "tables"."""
        comm = self.view.world.comm
        self.delivery_used = resolve_delivery(self.delivery, self.view.world)
        self._tables = self.delivery_used == "tables"
        self.mailbox = None
        if not self._tables:
            return
        n, m = self.n, self.m
        lossy = self.view.message_loss_on  # docs/baselines.md, "Under message loss"
        self.mailbox = Mailbox(
            n, comm.message_delay, self.poll_period, self.view.delivered if lossy else None
        )
        self.last_seen = np.zeros((n, m))  # robot k's last_visit table
        for k, v in enumerate(self.view.start_vertex):
            self.last_seen[k, v] = START_LAST_VISIT
        self.inst = np.zeros((n, m))  # robot k's instantaneous_idleness (as of its last update)
        self.tab_intention = np.full((n, n), -1, dtype=np.intp)
        self._decided = [False] * n

    def idleness_of(self, i: int) -> np.ndarray:
        """The idleness robot i decides with: its own table, or the exact shared idleness."""
        return self.inst[i] if self._tables else self.view.idleness()

    def _on_message(self, k: int, t: float, sender: int, payload: tuple[int, int]) -> None:
        """Robot k's poll at t applies ``(vertex, intention)`` from ``sender``."""
        v, goal = payload
        self.last_seen[k, v] = t
        np.subtract(t, self.last_seen[k], out=self.inst[k])
        self.tab_intention[k, sender] = goal

    def _own_visit(self, k: int, t: float) -> None:
        """``update_idleness`` at robot k's arrival (PatrolAgent.cpp:465-476)."""
        self.last_seen[k, self.view.vertex[k]] = t
        np.subtract(t, self.last_seen[k], out=self.inst[k])

    def decide(self, i: int) -> int:
        if not self._tables:
            return self.choose(i)
        t = self.view.time
        for p, sender, payload in self.mailbox.collect(i, t):
            self._on_message(i, p, sender, payload)
        abandoned = self.view.leg_abandoned(i)
        if self._decided[i] and not abandoned:  # the first decision (t = 0) updates nothing
            self._own_visit(i, t)
        goal = int(self.choose(i))
        sends = 0 if abandoned else self.messages_per_decision
        if sends:
            self.mailbox.send(t, i, (int(self.view.vertex[i]), goal))
        self.mailbox.restart(i, t, self.view.world.comm.message_delay * sends)
        self._decided[i] = True
        return goal

    def choose(self, i: int) -> int:  # pragma: no cover - abstract
        """The algorithm's choice for robot i (with the tables already updated)."""
        raise NotImplementedError

    def act(self, observations, infos):
        actions = super().act(observations, infos)
        self._silent.difference_update(self._chosen)  # their decisions are announced now
        return actions

    def _others_intend(self, i: int) -> list[int]:
        """The goals other robots announced (one entry per robot); a robot that has not decided
        since t = 0 announces nothing (the reference's ``tab_intention`` starts at -1).  With
        private tables: robot i's ``tab_intention`` (the last intention applied per robot)."""
        if self._tables:
            return [int(g) for j, g in enumerate(self.tab_intention[i]) if j != i and g >= 0]
        chosen = self._chosen
        return [
            g
            for j, g in enumerate(self.intentions())
            if j != i and (j not in self._silent or j in chosen)
        ]


class GreedyBayesian(_NeighbourPolicy):
    """GBS (docs/baselines.md): the neighbour with the largest ``P = G1 ** (1 - g/G2)``, g = I / max(c, edge_min).

    Parameters (``defaults``): ``G1`` (0.1); ``G2`` and ``edge_min`` (None: from ``map_tables``
    for ``graph.name`` and the team size, else ``base_G2`` = 100 / ``base_edge_min`` = 1; a
    number overrides the table); ``map_tables`` ({"cumberland": CUMBERLAND_TABLE}; add "grid",
    "example"... as ``{"edge_min": px, "G2": {team size: value}}``); ``table_fallback``
    ("default": a team size missing from the table gets ``base_G2``; "nearest": the nearest
    listed size, ties to the smaller).  The resolved values are ``self.G2_used`` and
    ``self.edge_min_used`` after ``reset``.
    """

    name = "GBS"
    messages_per_decision = 1  # GBS_Agent::send_results, one do_send_message (GBS_Agent.cpp:155)
    defaults: dict[str, Any] = {
        "G1": 0.1,
        "G2": None,
        "edge_min": None,
        "base_G2": 100.0,
        "base_edge_min": 1.0,
        "map_tables": {"cumberland": CUMBERLAND_TABLE},
        "table_fallback": "default",
        **DELIVERY_DEFAULTS,
        "abandon": None,  # docs/baselines.md, "Abandoned legs as the reference handles them"
    }

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        if "map_tables" in self.params:  # private copy: never mutate the class default
            self.map_tables = copy.deepcopy(self.params["map_tables"])
            self.params["map_tables"] = self.map_tables

    def _constants(self) -> tuple[float, float]:
        return resolve_gbs_constants(
            self.graph.name,
            self.n,
            self.G2,
            self.edge_min,
            self.map_tables,
            self.base_G2,
            self.base_edge_min,
            self.table_fallback,
        )

    def on_reset(self) -> None:
        self.G2_used, self.edge_min_used = self._constants()
        self._setup_arcs()
        self._setup_delivery()
        self._den = [np.maximum(c, self.edge_min_used) for c in self._nb_cost]

    def probabilities(self, i: int) -> tuple[tuple[int, ...], np.ndarray]:
        """(neighbours of robot i's vertex, their GBS P) with robot i's idleness (shared or
        its own table, :meth:`idleness_of`)."""
        c = self.view.vertex[i]
        idle = self.idleness_of(i)[self._nb_arr[c]]
        return self._nb[c], gbs_probability(idle / self._den[c], self.G1, self.G2_used)

    def choose(self, i: int) -> int:
        nb, p = self.probabilities(i)
        return self.argmax_random(p, list(nb))


class StateExchangeBayesian(GreedyBayesian):
    """SEBS (docs/baselines.md): GBS's P (G2 = 100, edge_min = 1 on every map) times the intention factor.

    Parameters: ``G1`` (0.1), ``G2`` (100), ``edge_min`` (1, native units), ``factor_base`` (2:
    a vertex intended by k >= 1 other robots is weighted ``2**(N-k) / (2**N - 1)``).
    """

    name = "SEBS"
    messages_per_decision = 1  # SEBS_Agent::send_results (SEBS_Agent.cpp:181)
    defaults: dict[str, Any] = {
        "G1": 0.1,
        "G2": 100.0,
        "edge_min": 1.0,
        "factor_base": 2.0,
        **DELIVERY_DEFAULTS,
        "abandon": None,  # docs/baselines.md, "Abandoned legs as the reference handles them"
    }

    def _constants(self) -> tuple[float, float]:
        return resolve_gbs_constants(
            self.graph.name, self.n, self.G2, self.edge_min, {}, 100.0, 1.0
        )

    def probabilities(self, i: int) -> tuple[tuple[int, ...], np.ndarray]:
        """(neighbours, GBS P times the SEBS factor for the vertices other robots intend)."""
        nb, p = super().probabilities(i)
        others = self._others_intend(i)
        p = p.copy()
        for k, v in enumerate(nb):
            cnt = others.count(v)
            if cnt:
                p[k] *= sebs_factor(self.n, cnt, self.factor_base)
        return nb, p


class ConcurrentBayesianLearning(_NeighbourPolicy):
    """CBLS (docs/baselines.md): Bayesian choice over arc weights learnt from the idleness after each move.

    Parameters (``defaults``): ``prior_self`` / ``prior_neighbor`` (0.75 / 0.25, the mix of
    A(v) and m(v)), ``m_threshold`` (0.001: m(v) at or below it leaves p(v) = A(v)),
    ``prior_sum_threshold`` (0.001: a prior summing to at most this is replaced by the uniform
    one), ``w_init`` (1.0), ``w_min`` / ``w_max`` (0.5 / 2.0, the clamp).  The state is
    inspectable: :meth:`arc_weight`, ``self.n_visits`` (n_v), ``self.mean_idleness`` (a_v).
    """

    name = "CBLS"
    messages_per_decision = 1  # CBLS_Agent::send_results (CBLS_Agent.cpp:268)
    defaults: dict[str, Any] = {
        "prior_self": 0.75,
        "prior_neighbor": 0.25,
        "m_threshold": 0.001,
        "prior_sum_threshold": 0.001,
        "w_init": 1.0,
        "w_min": 0.5,
        "w_max": 2.0,
        **DELIVERY_DEFAULTS,
        "abandon": None,  # docs/baselines.md, "Abandoned legs as the reference handles them"
    }

    def on_reset(self) -> None:
        self._setup_arcs()
        self._setup_delivery()
        if self._tables:  # node_count, avg_idleness per robot (CBLS_Agent.cpp:127-139)
            self.node_count = np.zeros((self.n, self.m))
            for k, v in enumerate(self.view.start_vertex):
                self.node_count[k, v] = 1.0
            self.avg_idleness = np.zeros((self.n, self.m))
        self._deg = [len(nb) for nb in self._nb]
        self.n_visits = np.zeros(self.m)  # n_v
        self.mean_idleness = np.zeros(self.m)  # a_v
        self._last = np.zeros(self.m)  # last visit time as folded in from the log
        self._k = 0  # visit_log entries folded in so far
        self._w: list[dict[tuple[int, int], float]] = [{} for _ in range(self.n)]
        self._pending: list[tuple[int, tuple[int, ...], float] | None] = [None] * self.n
        self.learn_log: list[tuple[int, int, float]] = []  # (robot, decision vertex, delta)
        self._order = file_neighbour_order(self.graph)
        self._sync()

    # -- shared state --------------------------------------------------------------------------
    def _sync(self) -> None:
        """Fold the visit_log entries not seen yet into n_v and a_v."""
        if self.view.n_visits == self._k:
            return
        new = self.view.visit_log_since(self._k)
        n, a, last = self.n_visits, self.mean_idleness, self._last
        for t, _, v in new:
            a[v] = (a[v] * n[v] + (t - last[v])) / (n[v] + 1.0)
            n[v] += 1.0
            last[v] = t
        self._k += len(new)

    def _fold(self, k: int, v: int, t: float) -> None:
        """Robot k's table counts a visit of v at t: the running mean takes the idleness of
        k's previous update (CBLS_Agent.cpp:153-164, 224-235)."""
        n = self.node_count[k]
        n[v] += 1.0
        self.avg_idleness[k, v] = (self.avg_idleness[k, v] * (n[v] - 1.0) + self.inst[k, v]) / n[v]
        self.last_seen[k, v] = t
        np.subtract(t, self.last_seen[k], out=self.inst[k])

    def _on_message(self, k: int, t: float, sender: int, payload: tuple[int, int]) -> None:
        v, goal = payload
        self._fold(k, v, t)
        self.tab_intention[k, sender] = goal

    def _own_visit(self, k: int, t: float) -> None:
        self._fold(k, int(self.view.vertex[k]), t)

    def visit_counts(self, i: int | None = None) -> np.ndarray:
        """n_v as robot i knows it: the start visit (t = 0) of a robot that has not announced
        yet is unknown to the others (the reference counts only its own start vertex at init);
        ``i=None``: every registered visit.  With private tables: robot i's own counts."""
        if self._tables and i is not None:
            return self.node_count[i]
        self._sync()
        n = self.n_visits
        silent = [j for j in self._silent if j != i and j not in self._chosen]
        if i is None or not silent:
            return n
        n = n.copy()
        starts = self.view.start_vertex
        for j in silent:
            n[starts[j]] -= 1.0
        return n

    def expected_idleness(self, i: int | None = None) -> np.ndarray:
        """A(v) = (a_v n_v + I(v)) / (n_v + 1) for every vertex, with the current idleness and
        robot i's counts (:meth:`visit_counts`)."""
        if self._tables and i is not None:
            n = self.node_count[i]
            return (self.avg_idleness[i] * n + self.inst[i]) / (n + 1.0)
        n = self.visit_counts(i)
        return (self.mean_idleness * n + self.view.idleness()) / (n + 1.0)

    def arc_weight(self, i: int, u: int, v: int) -> float:
        """Robot i's weight of the directed arc u -> v."""
        return self._w[i].get((u, v), self.w_init)

    # -- learning ------------------------------------------------------------------------------
    def _learn(self, i: int) -> None:
        rec = self._pending[i]
        self._pending[i] = None
        if rec is None:
            return
        c, cand, h = rec
        delta = 1.0 - h
        idle = self.idleness_of(i)
        vals = [float(idle[v]) for v in cand]
        hi, lo = max(vals), min(vals)
        w = self._w[i]
        for v, x in zip(cand, vals, strict=True):
            if x == lo:
                nw = w.get((c, v), self.w_init) - delta
            elif x == hi:
                nw = w.get((c, v), self.w_init) + delta
            else:
                continue
            w[(c, v)] = min(self.w_max, max(self.w_min, nw))
        self.learn_log.append((i, c, delta))

    # -- decision ------------------------------------------------------------------------------
    def posterior(self, i: int) -> tuple[tuple[int, ...], np.ndarray]:
        """(candidates C, posterior over C) for robot i at its current vertex (|C| >= 1)."""
        c = self.view.vertex[i]
        others = set(self._others_intend(i))
        nb = self._order[c]
        cand = tuple(v for v in nb if v not in others)
        occupied = not cand  # every neighbour intended by others: all are candidates
        cand = cand or nb
        if len(cand) == 1:
            return cand, np.ones(1)
        A = self.expected_idleness(i)
        prior = np.empty(len(cand))
        for k, v in enumerate(cand):
            if self._deg[v] == 1:
                prior[k] = A[v]
                continue
            free = [] if occupied else [A[u] for u in self._nb[v] if u not in others]
            mv = max(free) if free else 0.0
            prior[k] = (
                A[v]
                if mv <= self.m_threshold
                else (self.prior_self * A[v] + self.prior_neighbor * mv)
            )
        s = prior.sum()
        prior = np.full(len(cand), 1.0 / len(cand)) if s <= self.prior_sum_threshold else prior / s
        post = prior * np.array([self.arc_weight(i, c, v) for v in cand])
        return cand, post / post.sum()

    def choose(self, i: int) -> int:
        self._learn(i)
        cand, post = self.posterior(i)
        if len(cand) == 1:
            return int(cand[0])
        c = self.view.vertex[i]
        q = post[post > 0.0]
        h = min(1.0, float(-(q * np.log2(q)).sum()) / math.log2(len(cand)))
        self._pending[i] = (c, cand, h)
        top = post.max()
        best = [k for k in range(len(cand)) if post[k] >= top - 1e-12 * top]
        cost = self.graph.native_cost[c]
        cmin = min(cost[cand[k]] for k in best)
        return int(cand[[k for k in best if cost[cand[k]] <= cmin * (1 + 1e-12)][-1]])
