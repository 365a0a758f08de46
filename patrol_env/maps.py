"""Patrol graphs: the immutable :class:`PatrolGraph`, readers/writers, start vertices, map specs.

Built-in maps are generated in :mod:`patrol_env.builtin_maps` and re-exported here.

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
import re
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from patrol_env.builtin_maps import BUILTIN_MAPS, DEFAULT_MAP, builtin_map

__all__ = [
    "BUILTIN_MAPS",
    "DEFAULT_MAP",
    "MapError",
    "MapWarning",
    "PatrolGraph",
    "builtin_map",
    "from_networkx",
    "load_graph",
    "nearest_vertex",
    "read_initial_poses",
    "resolve_map",
    "save_graph",
    "start_vertices_from_poses",
    "to_networkx",
]

_TIE_RTOL = 1e-9


class MapError(ValueError):
    """Malformed or unusable map input; the message names the source, the vertex and the problem."""


class MapWarning(UserWarning):
    """Suspicious but usable map input (e.g. an edge whose two listed costs differ)."""


def _listing(items: Sequence[object], limit: int = 10) -> str:
    shown = ", ".join(str(x) for x in items[:limit])
    return shown + (f", ... ({len(items)} in total)" if len(items) > limit else "")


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
        bad_c = off & ~((cost > 0) & (cost < np.inf) | (cost == np.inf))
        if bad_c.any():
            u, v = map(int, np.argwhere(bad_c)[0])
            raise fail(
                f"vertex {u}: edge {u}-{v} cost {cost[u, v]} is not a positive finite number"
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
            if best is None:  # pragma: no cover - cannot happen for positive costs
                raise RuntimeError(f"shortest-path reconstruction failed at {u}->{t}")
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
# patrolling_sim .graph files
# ----------------------------------------------------------------------------------------------


class _Tokens:
    """Whitespace token stream with error messages that name the file and the field."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.toks = path.read_text().split()
        except (OSError, UnicodeDecodeError) as exc:
            raise MapError(f"{path}: cannot read map file: {exc}") from exc
        self.i = 0

    def err(self, where: str, msg: str) -> MapError:
        return MapError(f"{self.path}: {where}: {msg}")

    def take(self, where: str, what: str) -> str:
        if self.i >= len(self.toks):
            raise self.err(
                where, f"file is truncated: it ends before {what} ({len(self.toks)} tokens)"
            )
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def num(self, where: str, what: str, positive: bool = False) -> float:
        tok = self.take(where, what)
        try:
            x = float(tok)
        except ValueError:
            raise self.err(where, f"{what} is not a number: {tok!r}") from None
        if not math.isfinite(x):
            raise self.err(where, f"{what} is not finite: {tok!r}")
        if positive and x <= 0:
            raise self.err(where, f"{what} must be positive, got {tok!r}")
        return x

    def integer(self, where: str, what: str, minimum: int | None = None) -> int:
        tok = self.take(where, what)
        if not re.fullmatch(r"[+-]?\d+(\.0*)?", tok):
            raise self.err(where, f"{what} is not an integer: {tok!r}")
        x = float(tok)
        if minimum is not None and x < minimum:
            raise self.err(where, f"{what} must be >= {minimum}, got {tok!r}")
        return int(x)


def load_graph(path: str | Path) -> PatrolGraph:
    """Read a patrolling_sim ``.graph`` file (token by token) into a :class:`PatrolGraph`.

    Positions: ``px * resolution + offset`` metres; edge cost: ``cost_px * resolution`` metres;
    ``units_per_metre = 1 / resolution``. Malformed input raises :class:`MapError` naming the file,
    the vertex and the problem. An edge listed from both ends with two different costs is accepted
    with a :class:`MapWarning` and gets the MINIMUM of the two costs. A neighbour listed twice by
    the same vertex (a parallel edge; real data: example.graph 8-12 and 14-16) is merged into one
    edge with the minimum cost, also with a :class:`MapWarning`. ``meta`` keeps the raw per-vertex
    neighbour lists in file order (``file_neighbors``, duplicates included) and the merged
    duplicates (``parallel_edges``: ``(u, v) -> costs px``).
    """
    path = Path(path)
    tk = _Tokens(path)
    h = "header"
    n = tk.integer(h, "the vertex count N", minimum=1)
    width = tk.num(h, "the image width (px)")
    height = tk.num(h, "the image height (px)")
    res = tk.num(h, "the resolution (m/px)", positive=True)
    ox = tk.num(h, "offset_x (m)")
    oy = tk.num(h, "offset_y (m)")
    px = np.zeros((n, 2))
    listed: list[dict[int, float]] = []
    directions: dict[tuple[int, int], str] = {}
    dup: dict[tuple[int, int], list[float]] = {}
    file_nbrs: list[tuple[int, ...]] = []
    for b in range(n):
        where = f"vertex {b}"
        vid = tk.integer(f"vertex block {b}", f"the id of vertex block {b}")
        if vid != b:
            msg = f"block {b} has id {vid} (expected ids 0..{n - 1} in file order)"
            raise tk.err(where, f"vertex ids out of order: {msg}")
        px[b, 0] = tk.num(where, "x_px")
        px[b, 1] = tk.num(where, "y_px")
        k = tk.integer(where, "the neighbour count k", minimum=0)
        if k == 0:
            raise tk.err(where, "degree 0: the vertex has no neighbours (k = 0)")
        row: dict[int, float] = {}
        order: list[int] = []
        for j in range(k):
            what = f"neighbour {j + 1} of {k}"
            w = tk.integer(where, f"the id of {what}")
            if not 0 <= w < n:
                raise tk.err(where, f"neighbour id {w} out of range 0..{n - 1}")
            if w == b:
                raise tk.err(where, "self-loop: the vertex lists itself as a neighbour")
            d = tk.take(where, f"the direction of {what} (vertex {w})")
            c = tk.num(where, f"the cost (px) to neighbour {w}", positive=True)
            order.append(w)
            if w in row:  # parallel edge (real data: example.graph 8-12, 14-16): merge, keep min
                dup.setdefault((b, w), [row[w]]).append(c)
                row[w] = min(row[w], c)
            else:
                row[w] = c
                directions[(b, w)] = d
        listed.append(row)
        file_nbrs.append(tuple(order))
    if tk.i < len(tk.toks):
        extra = tk.toks[tk.i : tk.i + 5]
        raise tk.err(
            f"after vertex {n - 1}",
            f"{len(tk.toks) - tk.i} extra trailing token(s) after the last vertex block: {extra}",
        )
    for (u, w), cs in dup.items():
        if (w, u) in dup and w < u:
            continue  # one warning per undirected edge
        warnings.warn(
            f"{path}: vertex {u} lists neighbour {w} {len(cs)} times (costs "
            f"{', '.join(f'{c:g}' for c in cs)} px); merged into one edge with the minimum cost",
            MapWarning,
            stacklevel=2,
        )
    edges: list[tuple[int, int, float]] = []
    for u in range(n):
        for w, c in listed[u].items():
            if u not in listed[w]:
                raise tk.err(
                    f"vertex {u}",
                    f"missing back-edge: vertex {u} lists {w} but vertex {w} does not list {u}",
                )
            if u < w:
                cw = listed[w][u]
                if cw != c:
                    warnings.warn(
                        f"{path}: edge {u}-{w} has asymmetric cost: {u}->{w} = {c:g} px but "
                        f"{w}->{u} = {cw:g} px; using the minimum {min(c, cw):g} px",
                        MapWarning,
                        stacklevel=2,
                    )
                edges.append((u, w, min(c, cw) * res))
    meta = {
        "source": str(path),
        "width_px": int(width) if width.is_integer() else width,
        "height_px": int(height) if height.is_integer() else height,
        "resolution": res,
        "offset": (ox, oy),
        "pos_px": _readonly(px.copy()),
        "directions": directions,
        "file_neighbors": tuple(file_nbrs),
        "parallel_edges": {e: tuple(cs) for e, cs in dup.items()},
    }
    pos = px * res + np.array([ox, oy])
    return _from_edges(path.stem, pos, edges, 1.0 / res, meta)


def _fmt(x: float) -> str:
    r = round(x)
    return str(int(r)) if abs(x - r) <= 1e-9 * max(1.0, abs(x)) else repr(float(x))


_COMPASS = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")


def _compass(dx: float, dy: float) -> str:
    return _COMPASS[round(math.atan2(dy, dx) / (math.pi / 4)) % 8]


def save_graph(graph: PatrolGraph, path: str | Path) -> None:
    """Write ``graph`` in the patrolling_sim ``.graph`` format (round-trips with :func:`load_graph`).

    resolution = ``1 / units_per_metre``. Graphs loaded from a file keep their offset, image size,
    pixel positions and direction strings. Other graphs use offset = the bbox min corner, pixel
    positions ``(pos - offset) * units_per_metre``, image size = ceil of the bbox in px + 1, and
    compass directions from the geometry. Numbers are written as integers when integral, else in
    full precision (the original C++ reader expects integer pixels; built-in maps may need floats).
    """
    upm = graph.units_per_metre
    meta = graph.meta
    from_file = "offset" in meta and math.isclose(meta.get("resolution", 0.0) * upm, 1.0)
    res = float(meta["resolution"]) if from_file else 1.0 / upm
    if from_file:
        off = np.asarray(meta["offset"], dtype=np.float64)
    else:
        off = graph.pos.min(axis=0)
    px = (graph.pos - off) * upm
    if from_file and "pos_px" in meta and np.allclose(meta["pos_px"] * res + off, graph.pos):
        px = np.asarray(meta["pos_px"], dtype=np.float64)
    if from_file and "width_px" in meta and "height_px" in meta:
        width, height = meta["width_px"], meta["height_px"]
    else:
        width, height = (int(math.ceil(x)) + 1 for x in px.max(axis=0))
    dirs = meta.get("directions", {}) if from_file else {}
    w, h, ox, oy = (_fmt(x) for x in (width, height, off[0], off[1]))
    lines = [str(graph.n_vertices), w, h, repr(res), ox, oy, ""]  # one token a line, as upstream
    file_order = meta.get("file_neighbors") if from_file else None
    for u, row in enumerate(graph.neighbors):
        if file_order and set(file_order[u]) == set(row):
            row = tuple(dict.fromkeys(file_order[u]))  # keep the file's neighbour order
        lines += [str(u), _fmt(px[u, 0]), _fmt(px[u, 1]), str(len(row))]
        for w in row:
            d = dirs.get((u, w)) or _compass(*(graph.pos[w] - graph.pos[u]))
            lines += [str(w), d, _fmt(graph.cost[u, w] * upm)]
        lines.append("")
    Path(path).write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------------
# networkx
# ----------------------------------------------------------------------------------------------


def from_networkx(G: nx.Graph, name: str = "graph") -> PatrolGraph:
    """Build a :class:`PatrolGraph` from an undirected networkx graph.

    Nodes are relabelled 0..m-1 in sorted order unless they already are 0..m-1
    (``meta["node_labels"][i]`` is the original label of vertex i). Node attribute ``pos``
    (x, y) in metres is required; edge length is the ``length`` attribute, else ``weight``, else
    the Euclidean distance. ``G.graph["units_per_metre"]`` is used when present (default 1).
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
            pos[i] = [float(x) for x in p]  # ValueError unless exactly two numbers
        except (TypeError, ValueError):
            msg = f"missing or invalid 'pos' attribute (x, y) in metres: {p!r}"
            raise MapError(f"{src}: node {lab!r}: {msg}") from None
    edges = []
    for a, b, data in G.edges(data=True):
        u, v = index[a], index[b]
        if u == v:
            raise MapError(f"{src}: node {a!r}: self-loop")
        c = data.get("length", data.get("weight"))
        try:
            c = float(np.hypot(*(pos[u] - pos[v])) if c is None else c)
        except (TypeError, ValueError):
            c = math.nan
        if not (math.isfinite(c) and c > 0):
            msg = f"edge {a!r}-{b!r} length must be positive and finite, got {c}"
            raise MapError(f"{src}: node {a!r}: {msg}")
        edges.append((u, v, c))
    meta: dict = {"origin": "networkx"}  # no "source": that key is a file path when present
    if labels != list(range(len(labels))):
        meta["node_labels"] = labels
    return _from_edges(name, pos, edges, float(G.graph.get("units_per_metre", 1.0)), meta)


def to_networkx(graph: PatrolGraph) -> nx.Graph:
    """Convert to ``nx.Graph`` with node ``pos`` and edge ``length`` = ``weight`` (metres)."""
    G = nx.Graph(name=graph.name, units_per_metre=graph.units_per_metre)
    for u in range(graph.n_vertices):
        G.add_node(u, pos=(float(graph.pos[u, 0]), float(graph.pos[u, 1])))
    for u, v in graph.edges:
        c = float(graph.cost[u, v])
        G.add_edge(u, v, length=c, weight=c)
    return G


# ----------------------------------------------------------------------------------------------
# start vertices
# ----------------------------------------------------------------------------------------------

_POSE_LINE = re.compile(r"^\s*([^:\s]+)\s*:\s*\[(.*)\]\s*$")


def _map_of_key(key: str) -> str:
    m = re.match(r"^(.*?)_\d+(?:_.*)?$", key)
    return m.group(1) if m else key


def read_initial_poses(path: str | Path, key: str) -> list[tuple[float, float]]:
    """Read entry ``key`` (e.g. ``"cumberland_8"``) of a patrolling_sim ``initial_poses.txt``.

    Lines are ``<map>_<N>: [x0, y0, x1, y1, ...]`` (metres); blank lines, ``#`` comments and a
    ``[InitialPoses]`` header are skipped. Returns one ``(x, y)`` per robot.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{path}: cannot read initial poses: {exc}") from exc
    found: dict[str, tuple[int, str]] = {}
    for ln, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#") or re.fullmatch(r"\[[^\]]*\]", s):
            continue
        mt = _POSE_LINE.match(s)
        if not mt:
            raise MapError(f"{path}: line {ln}: expected '<map>_<N>: [x0, y0, ...]', got {s!r}")
        if mt.group(1) == key and key in found:
            raise MapError(
                f"{path}: line {ln}: duplicate entry {key!r} (first on line {found[key][0]})"
            )
        found.setdefault(mt.group(1), (ln, mt.group(2)))
    if key not in found:
        mp = _map_of_key(key)
        same = [k for k in found if _map_of_key(k) == mp]
        if same:
            hint = f"entries for map {mp!r}: {', '.join(same)}"
        else:
            maps = ", ".join(dict.fromkeys(_map_of_key(k) for k in found))
            hint = f"no entries for map {mp!r}; maps in the file: {maps}"
        raise MapError(f"{path}: no entry {key!r}; {hint}")
    ln, body = found[key]
    toks = [t.strip() for t in body.split(",")]
    if toks and toks[-1] == "":
        toks.pop()
    vals = []
    for t in toks:
        try:
            x = float(t)
        except ValueError:
            x = math.nan
        if not math.isfinite(x):
            raise MapError(f"{path}: line {ln}: entry {key!r}: bad number {t!r}")
        vals.append(x)
    if not vals or len(vals) % 2:
        msg = f"needs an even, non-zero count of numbers (x, y pairs), got {len(vals)}"
        raise MapError(f"{path}: line {ln}: entry {key!r} {msg}")
    return [(vals[i], vals[i + 1]) for i in range(0, len(vals), 2)]


def nearest_vertex(graph: PatrolGraph, xy: Sequence[float]) -> int:
    """Vertex with minimum L1 distance ``|dx| + |dy|`` to ``xy`` (metres); ties to the lowest id."""
    p = np.asarray(xy, dtype=np.float64)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise ValueError(f"xy must be a finite (x, y) pair, got {xy!r}")
    return int(np.argmin(np.abs(graph.pos - p).sum(axis=1)))


def start_vertices_from_poses(
    graph: PatrolGraph, poses: Iterable[Sequence[float]]
) -> tuple[int, ...]:
    """Start vertex of every robot: :func:`nearest_vertex` of each pose, in robot order."""
    return tuple(nearest_vertex(graph, p) for p in poses)


# ----------------------------------------------------------------------------------------------
# resolution of a map spec
# ----------------------------------------------------------------------------------------------


def resolve_map(spec: PatrolGraph | nx.Graph | str | Path) -> PatrolGraph:
    """Return a PatrolGraph for a PatrolGraph (as is), networkx graph, built-in name or path."""
    if isinstance(spec, PatrolGraph):
        return spec
    if isinstance(spec, nx.Graph):
        return from_networkx(spec, name=str(spec.graph.get("name") or "graph"))
    if isinstance(spec, str) and spec in BUILTIN_MAPS:
        return builtin_map(spec)
    if isinstance(spec, (str, Path)):
        if Path(spec).is_file():
            return load_graph(spec)
        known = ", ".join(sorted(BUILTIN_MAPS))
        msg = f"is neither a built-in map name (known: {known}) nor an existing .graph file"
        raise MapError(f"map {str(spec)!r} {msg}")
    raise MapError(f"cannot make a patrol graph from {type(spec).__name__}: {spec!r}")
