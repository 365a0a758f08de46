"""The patrol graph type :class:`PatrolGraph`, its shortest-path tables, and networkx conversion.

Units: positions and edge costs are in metres. ``units_per_metre`` records the native cost unit
of the source (pixels for patrolling_sim ``.graph`` files, ``1 / resolution``), so
``native_cost`` / ``native_dist`` give the numbers the reference simulator works with.

Shortest paths (``dist``, ``hops``, ``next_hop``) are precomputed once per graph. The chosen
u -> v path is defined by this deterministic rule: among all shortest paths (lengths equal within
a relative tolerance of 1e-9) take those with the fewest edges, and among them the
lexicographically smallest vertex sequence -- i.e. at every vertex go on to the lowest-id
neighbour that continues such a path. Hence ``dist`` and ``hops`` are symmetric,
``hops[u, v] == 1 + hops[next_hop[u, v], v]``, and following ``next_hop`` from u reaches v along
exactly the chosen path (``path(v, u)`` need not be ``path(u, v)`` reversed when there are ties).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # networkx and scipy are imported where used (import patrol_env stays fast)
    import networkx as nx

_TIE_RTOL = 1e-9
#: Largest |coordinate| and edge cost (metres) of a PatrolGraph: sums of up to millions of such
#: costs and squared distances stay far from float overflow.
MAX_MAGNITUDE = 1e18


class MapError(ValueError):
    """Malformed or unusable map input; the message names the source, the vertex and the problem."""


class MapWarning(UserWarning):
    """Suspicious but usable map input (e.g. an edge whose two listed costs differ)."""


def _listing(items: Sequence[object], limit: int = 10) -> str:
    shown = ", ".join(str(x) for x in items[:limit])
    return shown + (f", ... ({len(items)} in total)" if len(items) > limit else "")


def _is_real(x: object) -> bool:
    """A real number (Python or numpy int/float), not a bool or a string."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class PatrolGraph:
    """Undirected, connected patrol graph with positions and edge costs in metres.

    Construct it directly (``pos``, ``neighbors``, ``cost``) or through :func:`load_graph`,
    :func:`from_networkx`, :func:`builtin_map`, :func:`resolve_map`. ``__post_init__`` validates
    the input (raising :class:`MapError`), stores sorted neighbour tuples and read-only float64
    copies of the arrays, and computes ``dist`` (metres), ``hops`` and ``next_hop`` (see the module
    docstring for the tie rule). Equality is identity (``eq=False``). ``meta["source"]`` is the
    file path for graphs read from a file and absent otherwise (built-in maps have
    ``meta["builtin"]`` and ``meta["params"]``); errors name the source, else the graph name.
    """

    name: str
    pos: np.ndarray = field(repr=False)
    neighbors: tuple[tuple[int, ...], ...] = field(repr=False)
    cost: np.ndarray = field(repr=False)
    units_per_metre: float = 1.0
    meta: dict = field(default_factory=dict, repr=False)
    dist: np.ndarray = field(init=False, repr=False)
    hops: np.ndarray = field(init=False, repr=False)
    next_hop: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        meta = dict(self.meta) if self.meta is not None else {}
        put("meta", meta)
        src = str(meta.get("source", self.name))
        put("name", str(self.name))

        def fail(msg: str) -> MapError:
            return MapError(f"{src}: {msg}")

        pos = np.array(self.pos, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise fail(f"pos must have shape (m, 2), got {pos.shape}")
        m = pos.shape[0]
        if m < 2:
            raise fail(f"a patrol graph needs at least 2 vertices, got {m}")
        bad = np.flatnonzero(~np.isfinite(pos).all(axis=1))
        if bad.size:
            raise fail(f"vertex {bad[0]}: non-finite position {tuple(pos[bad[0]])}")
        bad = np.flatnonzero((np.abs(pos) > MAX_MAGNITUDE).any(axis=1))
        if bad.size:
            raise fail(
                f"vertex {bad[0]}: position {tuple(pos[bad[0]])} is absurd: coordinates "
                f"must be within +-{MAX_MAGNITUDE:g} m"
            )
        cost = np.array(self.cost, dtype=np.float64)
        if cost.shape != (m, m):
            raise fail(f"cost must have shape ({m}, {m}), got {cost.shape}")
        upm = float(self.units_per_metre)
        if not (math.isfinite(upm) and upm > 0):
            raise fail(f"units_per_metre must be positive and finite, got {self.units_per_metre}")
        put("units_per_metre", upm)
        diag = np.flatnonzero(np.diag(cost) != 0)
        if diag.size:
            raise fail(f"vertex {diag[0]}: cost[{diag[0]}, {diag[0]}] must be 0")
        off = ~np.eye(m, dtype=bool)
        tiny = np.finfo(np.float64).tiny  # subnormal costs are rejected too
        bad_c = off & ~((cost >= tiny) & (cost <= MAX_MAGNITUDE) | (cost == np.inf))
        if bad_c.any():
            u, v = map(int, np.argwhere(bad_c)[0])
            raise fail(
                f"vertex {u}: edge {u}-{v} cost {cost[u, v]} is not a positive finite number "
                f"in [{tiny:g}, {MAX_MAGNITUDE:g}] m"
            )
        asym = np.argwhere(cost != cost.T)
        if asym.size:
            u, v = map(int, asym[0])
            raise fail(
                f"vertex {u}: cost[{u}, {v}] = {cost[u, v]} != cost[{v}, {u}] = {cost[v, u]}"
            )
        if len(self.neighbors) != m:
            raise fail(f"neighbors has {len(self.neighbors)} entries for {m} vertices")
        nbrs: list[tuple[int, ...]] = []
        for u, row in enumerate(self.neighbors):
            try:
                ids = [int(w) for w in row]
            except (TypeError, ValueError):
                raise fail(f"vertex {u}: neighbour ids must be integers, got {row!r}") from None
            if len(set(ids)) != len(ids):
                raise fail(f"vertex {u}: duplicate neighbour in {sorted(ids)}")
            t = tuple(sorted(ids))
            expect = tuple(int(w) for w in np.flatnonzero(cost[u] < np.inf) if w != u)
            if t != expect:
                raise fail(
                    f"vertex {u}: neighbours {list(t)} disagree with the finite costs {list(expect)}"
                )
            if not t:
                raise fail(f"vertex {u} has degree 0 (no edges)")
            nbrs.append(t)
        seen = np.zeros(m, dtype=bool)
        seen[0] = True
        stack = [0]
        while stack:
            for w in nbrs[stack.pop()]:
                if not seen[w]:
                    seen[w] = True
                    stack.append(w)
        if not seen.all():
            lost = [int(x) for x in np.flatnonzero(~seen)]
            raise fail(
                f"vertex {lost[0]}: graph is disconnected: not reachable from vertex 0: "
                f"{_listing(lost)}"
            )
        put("pos", _readonly(pos))
        put("cost", _readonly(cost))
        put("neighbors", tuple(nbrs))
        dist, hops, nh = _all_pairs(cost, nbrs)
        put("dist", _readonly(dist))
        put("hops", _readonly(hops))
        put("next_hop", _readonly(nh))
        deg = np.array([len(t) for t in nbrs], dtype=np.int64)
        put("_degree", _readonly(deg))

    def __setstate__(self, state: dict) -> None:  # pickling keeps arrays read-only
        self.__dict__.update(state)
        for key in ("pos", "cost", "dist", "hops", "next_hop", "_degree"):
            arr = self.__dict__.get(key)
            if isinstance(arr, np.ndarray):
                arr.flags.writeable = False

    def __repr__(self) -> str:
        return f"PatrolGraph(name={self.name!r}, vertices={self.n_vertices}, edges={self.n_edges})"

    @property
    def n_vertices(self) -> int:
        """Number of vertices m."""
        return int(self.pos.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of undirected edges."""
        return int(self._degree.sum()) // 2  # type: ignore[attr-defined]

    @property
    def edges(self) -> list[tuple[int, int]]:
        """Undirected edges as ``(u, v)`` with ``u < v``, sorted."""
        return [(u, v) for u, row in enumerate(self.neighbors) for v in row if u < v]

    @property
    def degree(self) -> np.ndarray:
        """Read-only (m,) int64 array of vertex degrees."""
        return self._degree  # type: ignore[attr-defined]

    @functools.cached_property
    def native_cost(self) -> np.ndarray:
        """Edge costs in the source's native unit (pixels for ``.graph`` files); read-only,
        computed once."""
        return _readonly(self.cost * self.units_per_metre)

    @functools.cached_property
    def native_dist(self) -> np.ndarray:
        """Shortest-path lengths in the source's native unit; read-only, computed once."""
        return _readonly(self.dist * self.units_per_metre)

    def path(self, u: int, v: int) -> list[int]:
        """Vertices of the chosen shortest path from ``u`` to ``v``, both inclusive."""
        m = self.n_vertices
        for x in (u, v):
            if not (0 <= int(x) < m):
                raise IndexError(f"{self.name}: vertex {x} out of range 0..{m - 1}")
        u, v = int(u), int(v)
        out = [u]
        while u != v:
            u = int(self.next_hop[u, v])
            out.append(u)
        return out

    def summary(self) -> dict:
        """Key numbers: vertices, edges, average degree, total edge length, diameters, bbox."""
        m = self.n_vertices
        lo, hi = self.pos.min(axis=0), self.pos.max(axis=0)
        return {
            "vertices": m,
            "edges": self.n_edges,
            "average_degree": 2.0 * self.n_edges / m,
            "total_edge_length_m": float(sum(self.cost[u, v] for u, v in self.edges)),
            "diameter_m": float(self.dist.max()),
            "diameter_hops": int(self.hops.max()),
            "bbox": (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
        }


def _all_pairs(
    cost: np.ndarray, nbrs: list[tuple[int, ...]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All-pairs shortest paths with the documented deterministic tie rule."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    m = cost.shape[0]
    finite = np.where(np.isfinite(cost), cost, 0.0)
    dist = dijkstra(csr_matrix(finite), directed=True)
    dist = np.minimum(dist, dist.T)
    np.fill_diagonal(dist, 0.0)
    hops = np.zeros((m, m), dtype=np.int64)
    nh = np.zeros((m, m), dtype=np.int64)
    crow = [[(w, float(cost[u, w])) for w in nbrs[u]] for u in range(m)]
    for t in range(m):
        dcol = dist[:, t].tolist()
        hcol = [-1] * m
        ncol = [t] * m
        hcol[t] = 0
        for u in np.argsort(dist[:, t], kind="stable").tolist():
            if u == t:
                continue
            lim = dcol[u] * (1.0 + _TIE_RTOL) + _TIE_RTOL
            best: tuple[int, int] | None = None
            for w, c in crow[u]:
                if hcol[w] >= 0 and c + dcol[w] <= lim:
                    key = (hcol[w] + 1, w)
                    if best is None or key < best:
                        best = key
            if best is None:  # pragma: no cover - cannot happen within the cost bounds
                raise MapError(
                    f"shortest-path reconstruction failed at {u}->{t}: edge costs "
                    f"too far apart for float arithmetic"
                )
            hcol[u], ncol[u] = best
        hops[:, t] = hcol
        nh[:, t] = ncol
    return dist, hops, nh


def _from_edges(
    name: str,
    pos: np.ndarray,
    edges: Iterable[tuple[int, int, float]],
    units_per_metre: float = 1.0,
    meta: dict | None = None,
) -> PatrolGraph:
    pos = np.asarray(pos, dtype=np.float64)
    m = pos.shape[0]
    cost = np.full((m, m), np.inf)
    np.fill_diagonal(cost, 0.0)
    nb: list[set[int]] = [set() for _ in range(m)]
    for u, v, c in edges:
        cost[u, v] = cost[v, u] = c
        nb[u].add(v)
        nb[v].add(u)
    return PatrolGraph(
        name, pos, tuple(tuple(sorted(s)) for s in nb), cost, units_per_metre, meta or {}
    )


# ----------------------------------------------------------------------------------------------
# networkx
# ----------------------------------------------------------------------------------------------


def from_networkx(G: nx.Graph, name: str = "graph") -> PatrolGraph:
    """Build a :class:`PatrolGraph` from an undirected networkx graph.

    Nodes are relabelled 0..m-1 in sorted order unless they already are 0..m-1
    (``meta["node_labels"][i]`` is the original label of vertex i). Node attribute ``pos``
    (x, y) in metres is required; edge length is the ``length`` attribute, else ``weight``, else
    the Euclidean distance. ``G.graph["units_per_metre"]`` is used when present (default 1).
    An edge attribute ``width`` (metres, > 0) is the passage width of that edge
    (``meta["passage_widths"]``, :mod:`patrol_env.maps.passages`); edges without one are wide.
    """
    src = f"networkx graph {name!r}"
    if G.is_directed() or G.is_multigraph():
        raise MapError(
            f"{src}: only simple undirected graphs are supported (convert with nx.Graph(G))"
        )
    nodes = list(G.nodes)
    if set(nodes) == set(range(len(nodes))):
        labels: list[object] = list(range(len(nodes)))
    else:
        try:
            labels = sorted(nodes)
        except TypeError:
            labels = sorted(nodes, key=repr)
    index = {lab: i for i, lab in enumerate(labels)}
    pos = np.zeros((len(labels), 2))
    for i, lab in enumerate(labels):
        p = G.nodes[lab].get("pos")
        try:
            if isinstance(p, (str, bytes)) or not all(_is_real(x) for x in p):
                raise TypeError("not a pair of numbers")
            pos[i] = [float(x) for x in p]  # ValueError unless exactly two numbers
        except (TypeError, ValueError, OverflowError):
            msg = f"missing or invalid 'pos' attribute (x, y) in metres: {p!r}"
            raise MapError(f"{src}: node {lab!r}: {msg}") from None
    edges = []
    widths: dict[tuple[int, int], float] = {}
    for a, b, data in G.edges(data=True):
        u, v = index[a], index[b]
        if u == v:
            raise MapError(f"{src}: node {a!r}: self-loop")
        c = data.get("length", data.get("weight"))
        if c is None:
            c = float(np.hypot(*(pos[u] - pos[v])))
        try:
            c = float(c) if _is_real(c) else math.nan
        except OverflowError:  # an int beyond float range
            c = math.nan
        if not (math.isfinite(c) and c > 0):
            msg = f"edge {a!r}-{b!r} length must be positive and finite, got {c}"
            raise MapError(f"{src}: node {a!r}: {msg}")
        edges.append((u, v, c))
        w = data.get("width")
        if w is not None:
            w = float(w) if _is_real(w) else math.nan
            if not w > 0:
                raise MapError(
                    f"{src}: node {a!r}: edge {a!r}-{b!r} width must be a positive "
                    f"number of metres, got {data.get('width')!r}"
                )
            widths[(min(u, v), max(u, v))] = w
    meta: dict = {"origin": "networkx"}  # no "source": that key is a file path when present
    if widths:
        meta["passage_widths"] = widths
    if labels != list(range(len(labels))):
        meta["node_labels"] = labels
    return _from_edges(name, pos, edges, float(G.graph.get("units_per_metre", 1.0)), meta)


def to_networkx(graph: PatrolGraph) -> nx.Graph:
    """Convert to ``nx.Graph`` with node ``pos`` and edge ``length`` = ``weight`` (metres)."""
    import networkx as nx

    G = nx.Graph(name=graph.name, units_per_metre=graph.units_per_metre)
    for u in range(graph.n_vertices):
        G.add_node(u, pos=(float(graph.pos[u, 0]), float(graph.pos[u, 1])))
    for u, v in graph.edges:
        c = float(graph.cost[u, v])
        G.add_edge(u, v, length=c, weight=c)
    return G
