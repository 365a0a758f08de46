"""patrolling_sim map files: the ``.graph`` reader and writer, and ``initial_poses.txt``.

The ``.graph`` format (whitespace separated, read token by token): a header N, image width px,
image height px, resolution m/px, offset_x m, offset_y m; then N vertex blocks: id, x_px, y_px, k,
and k triples (neighbour id, compass direction, cost px).  Metres are ``px * resolution +
offset`` (y axis up); every edge is listed from both ends; direction strings are unused.  Start
vertices come from an ``initial_poses.txt`` entry (``<map>_<team size>: [x0, y0, x1, y1, ...]``
in metres) by nearest vertex (L1 distance, ties to the lowest id).  The patrolling_sim maps ship
in ``patrol_env/maps/data/patrolling_sim/``.
"""

from __future__ import annotations

import math
import re
import sys
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from patrol_env.maps.graph import MapError, MapWarning, PatrolGraph, _from_edges, _readonly

# ----------------------------------------------------------------------------------------------
# patrolling_sim .graph files
# ----------------------------------------------------------------------------------------------


#: Bounds of the ``.graph`` reader (see docs/robustness.md).  The reference C++ reader
#: (patrolling_sim src/getgraph.cpp, GetGraphDimension / GetGraphInfo) reads the counts, ids,
#: image size and costs with ``%u`` (unsigned 32-bit) and coordinates with ``%f`` (float).
MAX_UINT = 2**32 - 1
#: an edge cost lies in [MIN_COST_PX, MAX_UINT] px (the writer may write fractional costs)
MIN_COST_PX = 1e-3
#: the resolution lies in [MIN_RESOLUTION, MAX_RESOLUTION] m/px
MIN_RESOLUTION, MAX_RESOLUTION = 1e-9, 1e6
#: |x_px|, |y_px| and |offset| (m) are at most MAX_COORD
MAX_COORD = 1e9
#: tokens of the smallest vertex block (id, x, y, k): N is checked against the file size
#: before anything is allocated
_MIN_BLOCK = 4
_WS = re.compile(r"[ \t\n\v\f\r]+")  # C isspace() in the "C" locale: ASCII only
_UINT = re.compile(r"[0-9]{1,10}")
_REAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?")


class _Tokens:
    """ASCII-whitespace token stream with error messages that name the file, line and field."""

    def __init__(self, path: Path):
        self.path = path
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise MapError(f"{path}: cannot read map file: {exc}") from exc
        self.toks: list[str] = []
        self.lines: list[int] = []
        for ln, line in enumerate(text.split("\n"), start=1):
            for tok in _WS.split(line):
                if tok:
                    self.toks.append(tok)
                    self.lines.append(ln)
        self.i = 0

    def err(self, where: str, msg: str, at: int | None = None) -> MapError:
        k = self.i - 1 if at is None else at
        line = f"line {self.lines[k]}: " if 0 <= k < len(self.lines) else ""
        return MapError(f"{self.path}: {line}{where}: {msg}")

    def left(self) -> int:
        return len(self.toks) - self.i

    def take(self, where: str, what: str) -> str:
        if self.i >= len(self.toks):
            raise self.err(
                where,
                f"file is truncated: it ends before {what} ({len(self.toks)} tokens)",
                at=len(self.toks) - 1,
            )
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def num(self, where: str, what: str, lo: float, hi: float, lo_open: bool = False) -> float:
        """A decimal number (ASCII digits, optional sign, fraction and exponent) in [lo, hi]."""
        tok = self.take(where, what)
        left = "(" if lo_open else "["
        valid = f"a decimal number in {left}{lo:g}, {hi:g}]"
        if tok.lstrip("+-").lower() in ("nan", "inf", "infinity"):
            raise self.err(where, f"{what} is not finite: {tok!r} (expected {valid})")
        if not _REAL.fullmatch(tok):
            raise self.err(where, f"{what} is not a number: {tok[:40]!r} (expected {valid})")
        x = float(tok)
        if x != 0 and abs(x) < sys.float_info.min:
            raise self.err(where, f"{what} {tok[:40]!r} is subnormal (expected {valid})")
        if lo > 0 and x <= 0:
            raise self.err(where, f"{what} must be positive, got {tok[:40]!r} (expected {valid})")
        if not ((x > lo if lo_open else x >= lo) and x <= hi):
            raise self.err(where, f"{what} {tok[:40]!r} is out of range (expected {valid})")
        return x

    def integer(self, where: str, what: str, lo: int = 0, hi: int = MAX_UINT) -> int:
        """An unsigned decimal integer (ASCII digits only, as C ``%u``) in [lo, hi]."""
        tok = self.take(where, what)
        if not _UINT.fullmatch(tok):
            raise self.err(
                where,
                f"{what} is not an unsigned integer: {tok[:40]!r} (expected digits 0-9, "
                f"a whole number in [{lo}, {hi}])",
            )
        x = int(tok)
        if not lo <= x <= hi:
            raise self.err(where, f"{what} must be in [{lo}, {hi}], got {tok!r}")
        return x


def load_graph(path: str | Path) -> PatrolGraph:
    """Read a patrolling_sim ``.graph`` file (token by token) into a :class:`PatrolGraph`.

    Positions: ``px * resolution + offset`` metres; edge cost: ``cost_px * resolution`` metres;
    ``units_per_metre = 1 / resolution``. Malformed input raises :class:`MapError` naming the file,
    the line, the vertex and the problem: tokens follow the reference reader (ASCII whitespace;
    counts, ids and the image size are unsigned 32-bit integers; coordinates and costs are ASCII
    decimal numbers within the bounds above). An edge listed from both ends with two different
    costs is accepted with a :class:`MapWarning` and gets the MINIMUM of the two costs. A
    neighbour listed twice by the same vertex (a parallel edge; real data: example.graph 8-12 and
    14-16) is merged into one edge with the minimum cost, also with a :class:`MapWarning`.
    ``meta`` keeps the raw per-vertex neighbour lists in file order (``file_neighbors``,
    duplicates included) and the merged duplicates (``parallel_edges``: ``(u, v) -> costs px``).
    """
    path = Path(path)
    tk = _Tokens(path)
    h = "header"
    n = tk.integer(h, "the vertex count N", lo=2)
    fit = max(0, (len(tk.toks) - 6) // _MIN_BLOCK)
    if n > fit:
        raise tk.err(
            h,
            f"file is truncated or N is wrong: vertex count N = {n} but the file has only {len(tk.toks)} tokens: at "
            f"most {fit} vertex blocks fit (each needs >= {_MIN_BLOCK} tokens)",
        )
    width = tk.integer(h, "the image width (px)")
    height = tk.integer(h, "the image height (px)")
    res = tk.num(h, "the resolution (m/px)", MIN_RESOLUTION, MAX_RESOLUTION)
    ox = tk.num(h, "offset_x (m)", -MAX_COORD, MAX_COORD)
    oy = tk.num(h, "offset_y (m)", -MAX_COORD, MAX_COORD)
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
        px[b, 0] = tk.num(where, "x_px", -MAX_COORD, MAX_COORD)
        px[b, 1] = tk.num(where, "y_px", -MAX_COORD, MAX_COORD)
        k = tk.integer(where, "the neighbour count k")
        if k == 0:
            raise tk.err(where, "degree 0: the vertex has no neighbours (k = 0)")
        if 3 * k > tk.left():
            raise tk.err(
                where,
                f"neighbour count k = {k} needs {3 * k} more tokens but the "
                f"file has only {tk.left()} left (file truncated or k wrong)",
            )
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
            c = tk.num(where, f"the cost (px) to neighbour {w}", MIN_COST_PX, MAX_UINT)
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
        extra = [t[:20] for t in tk.toks[tk.i : tk.i + 5]]
        raise tk.err(
            f"after vertex {n - 1}",
            f"{len(tk.toks) - tk.i} extra trailing token(s) after the last vertex block: {extra}",
            at=tk.i,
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
        "width_px": width,
        "height_px": height,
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
        x = float(t) if _REAL.fullmatch(t) else math.nan  # ASCII decimals only, as the header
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
