"""The conscientious family (docs/baselines.md): CR, HCR and HPCC, driven by each robot's OWN idleness.

These three patrolling_sim algorithms use no communication: a robot's idleness table holds only
its own visits.  Here that table is ``view.last_visit_by[i]`` (registered visits of robot i), read
through :meth:`ConscientiousBase.own_idleness` with the reference's initialisation:

* every entry starts at last_visit = 0, except the robot's start vertex, which starts at
  ``start_last_visit`` (0.1 s in patrolling_sim, "avoids getting back at the initial vertex":
  a never-visited neighbour beats the start vertex on a tie of whole seconds);
* idleness is ``max(0, t - last_visit)``, so the first decision (t = 0) sees I = 0 everywhere;
* the vertex just reached has I = 0 (its visit is registered before the robot decides).

Costs inside the formulas are the reference simulator's native units (pixels for ``.graph``
maps, :attr:`PatrolGraph.native_cost`); every formula used is scale-free, so this only fixes the
floating-point values that ties are judged on.  Ties are judged with a relative tolerance
``tie_rtol`` on the best value and broken by ``tie_break``: ``"random"`` (uniform, from the
policy's seeded ``self.rng``; the reference's ``rand() % hits``) or ``"lowest"`` (lowest id).
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np

from baselines.base import ScriptedPolicy

TIE_BREAKS = ("random", "lowest")

_COMMON_DEFAULTS: dict[str, Any] = {
    # "random": ties broken uniformly with self.rng (reference); "lowest": lowest vertex id
    "tie_break": "random",
    # values within tie_rtol * max(1, |best|) of the best value count as tied
    "tie_rtol": 1e-12,
    # own last-visit time of the start vertex before the robot revisits it (patrolling_sim: 0.1)
    "start_last_visit": 0.1,
}


class ConscientiousBase(ScriptedPolicy):
    """Shared machinery: own idleness, native-unit cost tables, tie-breaking (not registered)."""

    name = "CONSCIENTIOUS"
    defaults: dict[str, Any] = dict(_COMMON_DEFAULTS)

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        if self.tie_break not in TIE_BREAKS:
            raise ValueError(
                f"{self.name}: tie_break={self.tie_break!r}; must be one of {TIE_BREAKS}"
            )
        for key in ("tie_rtol", "start_last_visit"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{self.name}: {key}={v!r}; must be a finite number >= 0")
        self._tables_for: object = None

    def on_reset(self) -> None:
        """Build the per-graph cost tables once (kept while the graph stays the same)."""
        if self._tables_for is not self.graph:
            self._build_tables()
            self._tables_for = self.graph
        self._updated = [0.0] * self.n  # when each robot's idleness table was last updated

    def table_time(self, i: int) -> float:
        """The time robot i's idleness table holds.  The reference updates
        ``instantaneous_idleness`` only when a goal is reached (``update_idleness``,
        PatrolAgent.cpp:339-345, 402-414), so after an abandoned leg (``abandon="reference"``)
        the robot decides with the table of its last goal; otherwise the table is now."""
        if self.reference_abandon and self.view.leg_abandoned(i):
            return self._updated[i]
        t = self.view.time
        self._updated[i] = t
        return t

    def _build_tables(self) -> None:
        g = self.graph
        ncost = np.array(g.native_cost)
        self._nbr = [list(nb) for nb in g.neighbors]
        self._nbr_cost = [[float(ncost[v, w]) for w in nb] for v, nb in enumerate(self._nbr)]
        self._all = list(range(self.m))

    # -- helpers -------------------------------------------------------------------------------
    def own_idleness(self, i: int, t: float | None = None) -> np.ndarray:
        """Robot i's own idleness (s) of every vertex at time t (default now), a new (m,) array."""
        if t is None:
            t = self.view.time
        lv = self.view.last_visit_by[i]
        idle = t - lv
        s = self.view.start_vertex[i]
        idle[s] = t - max(float(lv[s]), self.start_last_visit)
        np.maximum(idle, 0.0, out=idle)
        return idle

    def _own_idleness_at(self, i: int, verts: list[int], t: float) -> list[float]:
        """:meth:`own_idleness` at t of the few vertices ``verts`` only (a list, same values)."""
        lv = self.view.last_visit_by[i]
        s = self.view.start_vertex[i]
        out = []
        for v in verts:
            x = t - (max(float(lv[s]), self.start_last_visit) if v == s else float(lv[v]))
            out.append(x if x > 0.0 else 0.0)
        return out

    def pick(self, values: np.ndarray | list[float], candidates: list[int]) -> int:
        """The candidate with the largest value; ties per ``tie_break`` / ``tie_rtol``."""
        vals = values.tolist() if isinstance(values, np.ndarray) else values
        top = max(vals)
        thr = top - self.tie_rtol * max(1.0, abs(top))
        best = [k for k, x in enumerate(vals) if x >= thr]
        if len(best) == 1:
            return int(candidates[best[0]])
        if self.tie_break == "lowest":
            return int(min(candidates[k] for k in best))
        return int(candidates[best[int(self.rng.integers(len(best)))]])


class ConscientiousReactive(ConscientiousBase):
    """CR (docs/baselines.md): go to the neighbour with the largest own idleness (ties per ``tie_break``).

    Parameters: ``tie_break`` ("random"), ``tie_rtol`` (1e-12), ``start_last_visit`` (0.1 s);
    see the module docstring.  ``abandon`` (None: "reference" under the reference agent's
    loop, else "decide"): after an abandoned leg the reference decides again from the vertex
    left with the idleness table of its last goal (:meth:`ConscientiousBase.table_time`),
    which gives the abandoned goal again unless idleness ties, and then draws random
    neighbours (:meth:`~baselines.base.ScriptedPolicy.not_the_abandoned_goal`).
    """

    name = "CR"
    defaults: dict[str, Any] = {**_COMMON_DEFAULTS, "abandon": None}

    def decide(self, i: int) -> int:
        """The stalest neighbour of robot i's vertex by its own visits."""
        nb = self._nbr[self.view.vertex[i]]
        return self.pick(self._own_idleness_at(i, nb, self.table_time(i)), nb)


class HeuristicConscientiousReactive(ConscientiousBase):
    """HCR (docs/baselines.md): trade edge cost against own idleness over the current vertex's neighbours.

    Score of neighbour v of the current vertex c::

        (dmax - c(c, v)) / dmax + I(v) / Imax

    dmax = the largest edge cost (native units) from c to a neighbour, Imax = the largest own
    idleness among the neighbours; the idleness term is 0 when Imax = 0 (at t = 0 the robot thus
    takes its nearest neighbour).  dmax > 0 always (edge costs are positive).  Argmax, ties per
    ``tie_break``.  Parameters as :class:`ConscientiousReactive`.
    """

    name = "HCR"
    defaults: dict[str, Any] = {**_COMMON_DEFAULTS, "abandon": None}

    def _build_tables(self) -> None:
        super()._build_tables()
        self._dterm = []  # (dmax - c) / dmax per neighbour of each vertex
        for costs in self._nbr_cost:
            dmax = max(costs)
            self._dterm.append([(dmax - c) / dmax for c in costs])

    def scores(self, cur: int, idleness: np.ndarray | list[float]) -> list[float]:
        """HCR scores of ``cur``'s neighbours (sorted ids) given their idleness ``idleness``."""
        dterm = self._dterm[cur]
        imax = float(max(idleness))
        if imax > 0.0:
            return [d + float(x) / imax for d, x in zip(dterm, idleness)]
        return list(dterm)

    def decide(self, i: int) -> int:
        """The neighbour with the best distance + idleness score."""
        cur = self.view.vertex[i]
        nb = self._nbr[cur]
        return self.pick(self.scores(cur, self._own_idleness_at(i, nb, self.table_time(i))), nb)


class HeuristicPathfinderCC(ConscientiousBase):
    """HPCC (docs/baselines.md): pick a goal anywhere by distance + own idleness, walk an idleness-aware path.

    On a re-plan at vertex c, with I the robot's own idleness of every vertex:

    1. Goal.  D(v) = the edge cost c(c, v) for a neighbour v (even when a detour is shorter), the
       shortest-path cost for any other vertex, D(c) = 0 (native units).  Over ALL vertices
       ``score(v) = (Dmax - D(v)) / Dmax + I(v) / Imax`` with Dmax = max_v D(v) and
       Imax = max_v I(v) (both over every vertex of the graph, c included: D(c) = I(c) = 0 do not
       change the maxima).  Dmax > 0 always (m >= 2, positive costs); when Imax = 0 (t = 0) the
       idleness term is 0, so the first goal is the nearest vertex.  score(c) = 0 and c is
       never the goal (it is excluded from the argmax, which matters only when every other
       vertex also scores 0, e.g. a 2-vertex graph at t = 0).  Argmax, ties per ``tie_break``.
    2. Path.  Dijkstra from c to the goal over arcs i -> j with weight
       ``(Imax - I(j)) / Imax + (c_ij - cmin) / (cmax - cmin)``: Imax as in step 1, cmin / cmax the
       smallest / largest edge cost of the whole graph; a term is 0 when its denominator is 0.
       The heap is keyed (distance, vertex), so among equal distances the lowest vertex id is
       expanded first; neighbours are relaxed in increasing id order and only on a strict
       improvement (the first predecessor reaching the best distance is kept).
    3. Walk.  Every vertex of the path is a goal in turn (a stop and a registered visit, so each
       is a neighbour of the previous one); the robot re-plans only when the path is used up
       (or, with ``abandon="decide"``, when it finds itself somewhere other than where its
       path had sent it: after an abandoned leg).  With ``abandon="reference"`` an abandoned
       leg is handled as the reference does (:meth:`_decide_reference`), which can send the
       robot to a vertex that is not a neighbour: ``action_mode="any"``.

    Parameters as :class:`ConscientiousReactive`.  ``plans`` counts the re-plans per robot.
    """

    name = "HPCC"
    #: goals anywhere: after an abandoned leg the reference's goal need not be a neighbour
    action_mode = "any"
    any_for_abandons = True
    defaults: dict[str, Any] = {**_COMMON_DEFAULTS, "abandon": None}

    def _build_tables(self) -> None:
        super()._build_tables()
        g, m = self.graph, self.m
        ncost = np.array(g.native_cost)
        D = np.array(g.native_dist)
        for u, nb in enumerate(self._nbr):
            D[u, nb] = ncost[u, nb]
        np.fill_diagonal(D, 0.0)
        self._D = D
        cmin = min(min(c) for c in self._nbr_cost)
        cmax = max(max(c) for c in self._nbr_cost)
        span = cmax - cmin
        self._arcs = [
            [
                (j, (c - cmin) / span if span > 0 else 0.0)
                for j, c in zip(self._nbr[u], self._nbr_cost[u])
            ]
            for u in range(m)
        ]

    def on_reset(self) -> None:
        """Clear the planned paths (and build the graph tables when the graph changed)."""
        super().on_reset()
        self._todo: list[list[int]] = [[] for _ in range(self.n)]  # remaining path, reversed
        self._expect: list[int] = [-1] * self.n
        self.plans = [0] * self.n
        # the reference's path state (abandon="reference"): the path array ``path``, its
        # length ``elem_s_path`` and the index ``i_path`` (Conscientious_Cognitive_Agent.cpp)
        self._path = [[0] * self.m for _ in range(self.n)]
        self._elems = [0] * self.n
        self._at = [0] * self.n
        #: abandons after which the robot was sent to the vertex numbered by the new path's
        #: length; abandons where that number is no other vertex (the new path walked instead)
        self.length_goals = 0
        self.abandon_fallbacks = 0
        #: path entries skipped because the robot stands on them (a zero-length leg)
        self.skipped = 0

    # -- the two steps of a plan ---------------------------------------------------------------
    def goal_scores(self, cur: int, idleness: np.ndarray) -> np.ndarray:
        """Step 1 scores of every vertex from ``cur`` given the (m,) ``idleness``; score(cur) = 0."""
        d = self._D[cur]
        dmax = float(d.max())
        s = (dmax - d) / dmax
        imax = float(idleness.max())
        if imax > 0.0:
            s += idleness / imax
        s[cur] = 0.0
        return s

    def plan_path(self, cur: int, goal: int, idleness: np.ndarray) -> list[int]:
        """Step 2: the Dijkstra path ``[cur, ..., goal]`` under the idleness-aware arc weights."""
        imax = float(idleness.max())
        head = ((imax - idleness) / imax).tolist() if imax > 0.0 else [0.0] * self.m
        dist = [math.inf] * self.m
        prev = [-1] * self.m
        done = [False] * self.m
        dist[cur] = 0.0
        heap = [(0.0, cur)]
        while heap:
            d, u = heapq.heappop(heap)
            if done[u]:
                continue
            done[u] = True
            if u == goal:
                break
            for j, cterm in self._arcs[u]:
                nd = d + (head[j] + cterm)  # distance + arc weight
                if nd < dist[j]:
                    dist[j] = nd
                    prev[j] = u
                    heapq.heappush(heap, (nd, j))
        path = [goal]
        while path[-1] != cur:
            path.append(prev[path[-1]])
        path.reverse()
        return path

    def new_path(self, i: int, cur: int, idle: np.ndarray) -> list[int]:
        """Steps 1 and 2 from ``cur`` with robot i's idleness ``idle``: ``[cur, ..., goal]``."""
        s = self.goal_scores(cur, idle)
        s[cur] = -math.inf
        goal = self.pick(s, self._all)
        self.plans[i] += 1
        return self.plan_path(cur, goal, idle)

    def decide(self, i: int) -> int:
        """The next vertex of robot i's planned path, re-planning when the path is used up."""
        cur = self.view.vertex[i]
        if self.reference_abandon:
            return self._decide_reference(i, cur)
        todo = self._todo[i]
        if not todo or self._expect[i] != cur:
            path = self.new_path(i, cur, self.own_idleness(i))
            todo[:] = path[:0:-1]
        nxt = todo.pop()
        self._expect[i] = nxt
        return nxt

    def _decide_reference(self, i: int, cur: int) -> int:
        """HPCC as the reference agent runs it, abandoned legs included (docs/baselines.md,
        "Abandoned legs as the reference handles them").

        A goal reached (``onGoalComplete``, Conscientious_Cognitive_Agent.cpp:77-132): the next
        entry of the path array while ``i_path < elem_s_path``, else a new path.  A leg
        abandoned (``PatrolAgent::onGoalNotComplete``, PatrolAgent.cpp:363-395):
        ``next_vertex = compute_next_vertex()``, which for this agent writes a new path from
        the vertex left into the path array and returns its LENGTH
        (``heuristic_pathfinder_conscientious_cognitive``, algorithms.cpp); ``elem_s_path`` and
        ``i_path`` stay, so the robot heads for the vertex whose id is that length and, on
        reaching it, goes on with the entry after the abandoned one of the overwritten array.
        Here a goal must be another vertex of the map: a length that is the vertex left or no
        vertex id (the reference reads past its vertex table) walks the new path instead
        (``abandon_fallbacks``); an entry the robot stands on is skipped (``skipped``: the
        reference reaches it at once)."""
        path, t = self._path[i], self.table_time(i)
        if self.view.leg_abandoned(i) and self._elems[i]:
            new = self.new_path(i, cur, self.own_idleness(i, t))
            path[: len(new)] = new
            if len(new) < self.m and len(new) != cur:
                self.length_goals += 1
                return len(new)
            self.abandon_fallbacks += 1
            self._elems[i], self._at[i] = len(new), 1
            return new[1]
        elems = self._elems[i]
        if elems:
            k = self._at[i] + 1
            while k < elems and path[k] == cur:
                k += 1
                self.skipped += 1
            if k < elems:
                self._at[i] = k
                return path[k]
        new = self.new_path(i, cur, self.own_idleness(i, t))
        path[: len(new)] = new
        self._elems[i], self._at[i] = len(new), 1
        return new[1]


__all__ = [
    "ConscientiousBase",
    "ConscientiousReactive",
    "HeuristicConscientiousReactive",
    "HeuristicPathfinderCC",
]
