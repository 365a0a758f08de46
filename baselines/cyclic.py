"""CGG (Cyclic, Generic Graphs): one shared closed route, every robot on its own rotation.

docs/baselines.md, after the Cyclic algorithm of ROS patrolling_sim.  No communication: every robot follows
the same closed route in the same direction, starting from the first occurrence of its own start
vertex (spacing comes only from the start vertices).  :func:`plan_route` builds the route:

1. Hamiltonian walks: from each source vertex ``s`` (``hamilton_sources``: every graph vertex in
   id order, or the robots' start vertices in robot order) ``hamilton_walks`` randomized greedy
   walks that never revisit a vertex and never backtrack (next vertex: a uniformly random
   unvisited neighbour, or with ``walk_rule="warnsdorff"`` one with the fewest unvisited
   neighbours, ties random).  A walk through all N = m vertices that ends next to ``s`` is a
   Hamiltonian cycle (the search stops); one that ends elsewhere is a Hamiltonian path (the last
   found is kept).  Graphs with 2 vertices count as a cycle ``0 1 0``.
2. Without a Hamiltonian path: from each vertex of degree > 1 a randomized depth-first search of
   simple paths (neighbours in a random order drawn per source, at most ``search_budget`` path
   extensions per source) records the costliest cycle through the source; from each degree-1
   vertex the same search records the costliest path to another degree-1 vertex (cost = summed
   edge length in metres; ties within a relative 1e-9 keep the first found).  The cycle is the
   main route when it has >= floor(m/2) vertices, else the path (the cycle when there is no
   path; vertex 0 alone, all edges then coming from detours, when neither was found -- possible
   only when the budget runs out on a graph with fewer than two leaves).
3. Detours: the main route's edges are used; walking along it, at each main-route vertex every
   unused incident edge (random order) starts an excursion: a depth-first walk over unused edges
   that takes at most K new edges and returns to the vertex by retracing itself.  K is the
   smallest value in 1, 2, ... for which the walk traverses every edge (``detour_tries`` random
   orders per K).  K = number of edges always suffices, so the search is bounded.
4. A main path becomes out-and-back: the walk, then the walk reversed.

Route convention: a closed vertex list, ``route[0] == route[-1]``; consecutive entries are
graph neighbours (so no vertex repeats consecutively, and the wrap-around ``route[-2] ->
route[0]`` is an edge too).

Route source (``route``): "reference" (default) is the reference's own ``cyclic()`` route,
ported with glibc's ``rand()`` after ``srand(1000)`` (:mod:`baselines.cgg_reference`): the
same route entry for entry, on every run (on cumberland 145 entries, 807.0 m).  Where the
reference's result is undefined (its loops do not end, or read memory they never wrote: only
on some user graphs) CGG falls back to the search above, and ``plan.source`` says "search".
On a graph with a Hamiltonian cycle or path the reference's route is that cycle (or the path
out and back) and need not traverse every edge.  ``route="search"``: the randomized search
above, drawing from ``numpy.random.default_rng(route_seed)`` (``route_seed = 1000``), never
from the episode seed.

Rotation rule: robot i starts at the first occurrence of its start vertex in ``route[:-1]`` and
moves to the next entry at every decision.  Robots sharing a start vertex share that occurrence
(they leave together, as in the reference), unless ``shared_start="spread"``: then the k-th of
them (robot id order) takes the k-th occurrence of the vertex (cyclically over its occurrences).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from baselines.base import ScriptedPolicy
from baselines.cgg_reference import ReferenceRouteUndefined
from baselines.cgg_reference import reference_plan as _reference_plan

__all__ = [
    "CyclicGenericGraph",
    "RoutePlan",
    "build_route",
    "plan_route",
    "reference_plan",
    "route_cost",
    "validate_route",
]

ROUTES = ("reference", "search")
HAMILTON_SOURCES = ("vertices", "robots")
WALK_RULES = ("random", "warnsdorff")
SHARED_START = ("same", "spread")
_TIE_RTOL = 1e-9  # relative tolerance under which two route costs count as equal


@dataclass(frozen=True)
class RoutePlan:
    """A CGG route and how it was built.

    ``route``: closed walk (``route[0] == route[-1]``); ``kind``: "hamiltonian_cycle",
    "hamiltonian_path", "cycle", "path" or "vertex" (the main route's type); ``main``: the main
    route before detours (closed for cycles); ``k``: the detour bound K (0 when none needed);
    ``source``: "search" (:func:`plan_route`) or "reference" (:func:`reference_plan`).
    """

    route: list[int]
    kind: str
    main: list[int]
    k: int
    source: str = "search"


def reference_plan(graph) -> RoutePlan:
    """The reference's route (:func:`baselines.cgg_reference.reference_plan`) as a RoutePlan;
    raises :class:`baselines.cgg_reference.ReferenceRouteUndefined` where it is undefined."""
    route, kind, main, k = _reference_plan(graph)
    return RoutePlan(route=route, kind=kind, main=main, k=k, source="reference")


def _greedy_walk(
    nbrs: Sequence[Sequence[int]], s: int, rng: np.random.Generator, rule: str
) -> list[int]:
    """A walk from s that never revisits a vertex and stops when stuck (step 1)."""
    seen = [False] * len(nbrs)
    seen[s] = True
    walk = [s]
    u = s
    while True:
        cand = [w for w in nbrs[u] if not seen[w]]
        if not cand:
            return walk
        if rule == "warnsdorff" and len(cand) > 1:
            free = [sum(not seen[x] for x in nbrs[w]) for w in cand]
            low = min(free)
            cand = [w for w, f in zip(cand, free, strict=True) if f == low]
        u = cand[int(rng.integers(len(cand)))] if len(cand) > 1 else cand[0]
        seen[u] = True
        walk.append(u)


def _better(c: float, best: tuple[float, list[int]] | None) -> bool:
    """Whether cost c beats ``best`` (ties within a relative 1e-9 keep the earlier one)."""
    return best is None or c > best[0] * (1.0 + _TIE_RTOL)


def _search(
    nbrs: Sequence[Sequence[int]],
    cost: np.ndarray,
    src: int,
    rng: np.random.Generator,
    budget: int,
    want: str,
) -> tuple[float, list[int]] | None:
    """Randomized, budgeted DFS of simple paths from ``src`` (step 2).

    ``want="cycle"``: the costliest cycle through src, as a closed list; ``want="leaf"``: the
    costliest path from src to another degree-1 vertex.  None when nothing was found.
    """
    key = rng.random(len(nbrs))
    order = [sorted(row, key=key.__getitem__) for row in nbrs]
    on = [False] * len(nbrs)
    on[src] = True
    path, acc = [src], [0.0]
    stack = [iter(order[src])]
    best: tuple[float, list[int]] | None = None
    steps = 0
    while stack and steps < budget:
        w = next(stack[-1], None)
        if w is None:
            stack.pop()
            on[path.pop()] = False
            acc.pop()
            continue
        if on[w]:
            continue
        u = path[-1]
        path.append(w)
        acc.append(acc[-1] + float(cost[u, w]))
        on[w] = True
        steps += 1
        if want == "cycle":
            if len(path) >= 3 and src in nbrs[w]:
                c = acc[-1] + float(cost[w, src])
                if _better(c, best):
                    best = (c, [*path, src])
        elif len(nbrs[w]) == 1 and _better(acc[-1], best):
            best = (acc[-1], list(path))
        stack.append(iter(order[w]))
    return best


def _with_detours(
    nbrs: Sequence[Sequence[int]], main: list[int], k: int, rng: np.random.Generator
) -> tuple[list[int], bool]:
    """Main route plus detours of at most k new edges each; and whether every edge is covered."""
    m = len(nbrs)
    key = iter(rng.random(sum(len(row) for row in nbrs)).tolist())  # one key per arc
    order = [[w for _, w in sorted((next(key), w) for w in row)] for row in nbrs]
    used = [set() for _ in range(m)]
    for a, b in zip(main, main[1:], strict=False):
        used[a].add(b)
        used[b].add(a)
    out: list[int] = []
    for v in main:
        out.append(v)
        for w in order[v]:
            if w in used[v]:
                continue
            # excursion v -> w -> ... -> v over new edges, retracing itself
            used[v].add(w)
            used[w].add(v)
            out.append(w)
            left = k - 1
            frames = [(v, w, iter(order[w]))]
            while frames:
                parent, x, it = frames[-1]
                y = None
                if left > 0:
                    y = next((c for c in it if c not in used[x]), None)
                if y is None:
                    frames.pop()
                    out.append(parent)
                    continue
                used[x].add(y)
                used[y].add(x)
                left -= 1
                out.append(y)
                frames.append((x, y, iter(order[y])))
    covered = all(len(used[u]) == len(nbrs[u]) for u in range(m))
    return out, covered


def plan_route(
    graph,
    start_vertices: Sequence[int],
    rng: np.random.Generator,
    *,
    hamilton_sources: str = "vertices",
    hamilton_walks: int = 1,
    walk_rule: str = "random",
    search_budget: int = 2000,
    detour_tries: int = 1,
) -> RoutePlan:
    """Build the CGG route of ``graph`` (a PatrolGraph) with the module docstring's steps 1-4.

    Draws only from ``rng``.  Work is bounded: at most ``sources * hamilton_walks`` walks of at
    most m steps, ``m * search_budget`` DFS extensions, and ``E * detour_tries`` detour passes.
    """
    if hamilton_sources not in HAMILTON_SOURCES:
        raise ValueError(f"CGG: hamilton_sources={hamilton_sources!r}; one of {HAMILTON_SOURCES}")
    if walk_rule not in WALK_RULES:
        raise ValueError(f"CGG: walk_rule={walk_rule!r}; one of {WALK_RULES}")
    for pname, val in (
        ("hamilton_walks", hamilton_walks),
        ("search_budget", search_budget),
        ("detour_tries", detour_tries),
    ):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
            raise ValueError(f"CGG: {pname} must be an integer >= 1, got {val!r}")
    nbrs, cost = graph.neighbors, graph.cost
    m = len(nbrs)
    if hamilton_sources == "vertices":
        sources = list(range(m))
    else:
        sources = list(dict.fromkeys(int(s) for s in start_vertices))
    main: list[int] | None = None
    kind = ""
    ham_path: list[int] | None = None
    for s in sources:
        for _ in range(hamilton_walks):
            walk = _greedy_walk(nbrs, s, rng, walk_rule)
            if len(walk) < m:
                continue
            if s in nbrs[walk[-1]]:
                main, kind = [*walk, s], "hamiltonian_cycle"
                break
            ham_path = walk
        if main is not None:
            break
    if main is None and ham_path is not None:
        main, kind = ham_path, "hamiltonian_path"
    if main is None:
        cyc: tuple[float, list[int]] | None = None
        leaf: tuple[float, list[int]] | None = None
        for v in range(m):
            want = "leaf" if len(nbrs[v]) == 1 else "cycle"
            found = _search(nbrs, cost, v, rng, search_budget, want)
            if found is None:
                continue
            if want == "cycle" and _better(found[0], cyc):
                cyc = found
            if want == "leaf" and _better(found[0], leaf):
                leaf = found
        if cyc is not None and (len(cyc[1]) - 1 >= m // 2 or leaf is None):
            main, kind = cyc[1], "cycle"
        elif leaf is not None:
            main, kind = leaf[1], "path"
        else:
            main, kind = [0], "vertex"
    n_edges = sum(len(r) for r in nbrs) // 2
    walk, k = main, 0
    if len(main) - 1 < n_edges or kind == "vertex":
        for k in range(1, n_edges + 1):
            for _ in range(detour_tries):
                walk, covered = _with_detours(nbrs, main, k, rng)
                if covered:
                    break
            if covered:
                break
    if kind in ("hamiltonian_path", "path"):
        walk = walk + walk[-2::-1]
    return RoutePlan(route=[int(v) for v in walk], kind=kind, main=list(main), k=k)


def build_route(
    graph, start_vertices: Sequence[int], rng: np.random.Generator, **params
) -> list[int]:
    """The CGG route as a closed vertex list (``route[0] == route[-1]``); see :func:`plan_route`."""
    return plan_route(graph, start_vertices, rng, **params).route


def validate_route(graph, route: Sequence[int], *, edges: bool = True) -> None:
    """Raise ValueError unless ``route`` is a closed walk over graph edges covering every vertex
    and (``edges``) every edge (consecutive entries must be neighbours, hence never equal)."""
    r = [int(v) for v in route]
    m = graph.n_vertices
    if len(r) < 3:
        raise ValueError(f"route {r} is too short: a closed walk needs at least one edge")
    bad = [v for v in r if not 0 <= v < m]
    if bad:
        raise ValueError(f"route vertex {bad[0]} out of range 0..{m - 1}")
    if r[0] != r[-1]:
        raise ValueError(f"route is not closed: starts at {r[0]}, ends at {r[-1]}")
    seen: set[tuple[int, int]] = set()
    for i, (a, b) in enumerate(zip(r, r[1:], strict=False)):
        if b not in graph.neighbors[a]:
            raise ValueError(f"route step {i}: {a} -> {b} is not an edge of {graph.name}")
        seen.add((min(a, b), max(a, b)))
    missing_v = sorted(set(range(m)) - set(r))
    if missing_v:
        raise ValueError(f"route misses vertices {missing_v}")
    missing_e = [e for e in graph.edges if e not in seen] if edges else []
    if missing_e:
        raise ValueError(f"route misses edges {missing_e}")


def route_cost(graph, route: Sequence[int]) -> float:
    """Summed edge length of ``route`` in metres."""
    return float(sum(graph.cost[a, b] for a, b in zip(route, route[1:], strict=False)))


class CyclicGenericGraph(ScriptedPolicy):
    """CGG (docs/baselines.md): every robot walks the shared closed route from its own start vertex.

    Parameters (see the module docstring): ``route`` ("reference": the reference's route,
    falling back to the search where it is undefined; "search"), and for the search
    ``hamilton_sources`` ("vertices" | "robots"),
    ``hamilton_walks`` (walks per source, 1), ``walk_rule`` ("random" | "warnsdorff"),
    ``search_budget`` (DFS path extensions per source vertex in step 2, 2000),
    ``detour_tries`` (random detour orders tried per K, 1), ``shared_start`` ("same" |
    "spread": rotation of robots sharing a start vertex), ``route_seed`` (1000: the route
    search draws from its own generator ``default_rng(route_seed)``, so every run on a map and
    team gets the same route, as the reference's ``srand(1000)`` does; None: from the episode's
    ``self.rng``, a route per seed).  The route is built at every reset, kept in ``self.plan``.
    ``abandon`` (None: "reference" under the reference agent's loop, else "decide"): after an
    abandoned leg the reference skips the abandoned goal and heads for the route's entry after
    it (reached by the shortest path; ``action_mode="any"``); "decide" resumes the route at the
    next occurrence of the vertex left.
    """

    name = "CGG"
    #: goals anywhere: after an abandoned leg the route's next entry need not be a neighbour
    action_mode = "any"
    any_for_abandons = True
    defaults = {
        "abandon": None,
        "route": "reference",
        "hamilton_sources": "vertices",
        "hamilton_walks": 1,
        "walk_rule": "random",
        "search_budget": 2000,
        "detour_tries": 1,
        "shared_start": "same",
        "route_seed": 1000,
    }
    nullable = frozenset({"route_seed"})  # None: the route drawn from the episode's rng

    def on_reset(self) -> None:
        if self.shared_start not in SHARED_START:
            raise ValueError(f"CGG: shared_start={self.shared_start!r}; one of {SHARED_START}")
        if self.route not in ROUTES:
            raise ValueError(f"CGG: route={self.route!r}; one of {ROUTES}")
        self.plan = None
        if self.route == "reference":
            cached = getattr(self, "_reference", None)  # a graph's route is fixed: build it once
            if cached is not None and cached[0] is self.graph:
                self.plan = cached[1]
            else:
                try:
                    self.plan = reference_plan(self.graph)
                except ReferenceRouteUndefined:
                    self.plan = None
                self._reference = (self.graph, self.plan)
        if self.plan is None:
            build = {
                k: v
                for k, v in self.params.items()
                if k not in ("shared_start", "route_seed", "route", "abandon")
            }
            rng = self.rng if self.route_seed is None else np.random.default_rng(self.route_seed)
            self.plan = plan_route(self.graph, self.view.start_vertex, rng, **build)
        self._cycle = self.plan.route[:-1]
        occ: dict[int, list[int]] = {}
        for idx, v in enumerate(self._cycle):
            occ.setdefault(v, []).append(idx)
        taken: dict[int, int] = {}
        self._ptr = []
        for s in self.view.start_vertex:
            k = taken.get(s, 0) if self.shared_start == "spread" else 0
            taken[s] = k + 1
            self._ptr.append(occ[s][k % len(occ[s])])
        self._start = tuple(self._ptr)
        #: abandons after which the entry after the abandoned goal was the vertex left (the
        #: robot heads for the entry after that one instead)
        self.skipped = 0

    def start_index(self, i: int) -> int:
        """Index in ``self.plan.route`` where robot i's rotation starts (valid after reset)."""
        return self._start[i]

    def decide(self, i: int) -> int:
        cyc = self._cycle
        p = self._ptr[i]
        v = self.view.vertex[i]
        if self.reference_abandon and self.view.leg_abandoned(i):
            # Cyclic_Agent::compute_next_vertex (Cyclic_Agent.cpp:84-88) from
            # PatrolAgent::onGoalNotComplete: the entry after the abandoned goal
            p = (p + 1) % len(cyc)
            if cyc[p] == v:  # a goal must be another vertex: the entry after it
                p = (p + 1) % len(cyc)
                self.skipped += 1
            self._ptr[i] = p
            return cyc[p]
        if cyc[p] != v:  # not where the route put it (cannot happen with valid goals): resync
            n = len(cyc)
            p = next(q % n for q in range(p, p + n) if cyc[q % n] == v)
        p = (p + 1) % len(cyc)
        self._ptr[i] = p
        return cyc[p]
