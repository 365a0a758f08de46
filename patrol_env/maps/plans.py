"""Global plans: the path of every directed edge through the inflated costmap, as navfn plans it.

move_base's global planner (navfn) searches the global costmap, the static map inflated by
costmap_2d's inflation (costmap_common_params.yaml and global_costmap_params.yaml of
patrolling_sim's ``params/move_base``):

- a cell's cost from its distance ``d`` to the nearest occupied cell (:func:`inflated_costs`):
  ``LETHAL`` (254) on an occupied cell, ``INSCRIBED`` (253) within the inscribed radius
  (``robot_radius`` 0.33 m), ``252 exp(-cost_scaling_factor (d - inscribed))`` up to the
  ``inflation_radius`` (the global costmap's 0.66 m; ``cost_scaling_factor`` 10, costmap_2d's
  default) and 0 beyond;
- navfn treats the inscribed and lethal cells as obstacles and walks any other cell at
  ``COST_NEUTRAL + COST_FACTOR * cost`` = ``50 + 0.8 cost`` per cell.

Here the potential is Dijkstra's on the 8-connected grid of the non-obstacle cells (a step costs
its length in cells times the mean of its two cells' navfn costs), where navfn propagates a
4-connected wavefront with a quadratic interpolation: both approximate the same cost-weighted
geodesic; the 8-connected one is at most 8 % longer on a bare diagonal.  A vertex on an obstacle
cell (navfn clears the robot's own cell) starts from the nearest free cell.  The cell path is
simplified to waypoints by Douglas-Peucker at ``TOLERANCE_PX`` cells (:func:`plan_edges`).

The *passage width* along a plan is twice the distance from its cells to the nearest occupied
pixel, minimum along the path with ``passages.END_EXCLUSION`` metres left out at each end, the
rule of :mod:`patrol_env.maps.passages` applied along the path instead of the straight chord.

``python -m patrol_env.maps.plans`` writes the plans and widths of the bundled maps
(``patrol_env/maps/data/edge_plans.json``) and prints which edges change class against the
event simulator's single-lane threshold; :func:`edge_plans` reads them (or plans a map with an
occupancy image on the fly).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from patrol_env.maps.derived import DerivedTable, build_entries
from patrol_env.maps.graph import MapError
from patrol_env.maps.passages import END_EXCLUSION, image_of
from patrol_env.maps.walls import _simplify, occupancy_mask, write_json

#: costmap_2d cell costs
LETHAL, INSCRIBED = 254, 253
#: navfn's cost of a free cell and its weight of the costmap cost
COST_NEUTRAL, COST_FACTOR = 50.0, 0.8
#: patrolling_sim's move_base: costmap robot_radius, the global costmap's inflation_radius
#: (global_costmap_params.yaml overrides costmap_common_params.yaml's 0.33), costmap_2d's
#: default cost_scaling_factor (the parameter file leaves it commented out)
INSCRIBED_RADIUS, INFLATION_RADIUS, COST_SCALING = 0.33, 0.66, 10.0
#: Douglas-Peucker tolerance of the waypoints, in cells
TOLERANCE_PX = 1.0
TABLE = Path(__file__).with_name("data") / "edge_plans.json"
SHIPPED = DerivedTable(TABLE)


def inflated_costs(
    occ: np.ndarray,
    res: float,
    inscribed: float = INSCRIBED_RADIUS,
    inflation: float = INFLATION_RADIUS,
    scaling: float = COST_SCALING,
) -> tuple[np.ndarray, np.ndarray]:
    """(costmap cost per cell (uint8), distance m to the nearest occupied cell) of a mask."""
    from scipy.ndimage import distance_transform_edt

    dist = distance_transform_edt(~occ) * res if occ.any() else np.full(occ.shape, np.inf)
    cost = np.zeros(occ.shape, dtype=np.uint8)
    band = (dist > inscribed) & (dist <= inflation)
    cost[band] = np.floor(252.0 * np.exp(-scaling * (dist[band] - inscribed))).astype(np.uint8)
    cost[dist <= inscribed] = INSCRIBED
    cost[occ] = LETHAL
    return cost, dist


def mask_from_walls(
    segments, res: float, margin: float = 1.0
) -> tuple[np.ndarray, float, tuple[float, float]]:
    """An occupied mask of the cells (``res`` m) that wall segments cross, framed with
    ``margin`` metres round them: (mask, res, origin of its bottom-left corner), the frame of
    :func:`plan_edges` (row 0 the top).  Each segment is sampled every ``res / 4`` metres."""
    w = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    x0, y0 = w[:, 0::2].min() - margin, w[:, 1::2].min() - margin
    x1, y1 = w[:, 0::2].max() + margin, w[:, 1::2].max() + margin
    cols, rows = int(math.ceil((x1 - x0) / res)), int(math.ceil((y1 - y0) / res))
    occ = np.zeros((rows, cols), dtype=bool)
    for ax, ay, bx, by in w:
        k = max(2, int(math.ceil(math.hypot(bx - ax, by - ay) / (res / 4.0))) + 1)
        f = np.linspace(0.0, 1.0, k)
        c = np.floor((ax + f * (bx - ax) - x0) / res).astype(int)
        r = rows - 1 - np.floor((ay + f * (by - ay) - y0) / res).astype(int)
        ok = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        occ[r[ok], c[ok]] = True
    return occ, res, (x0, y0)


class GridPlanner:
    """Dijkstra over the navfn costs of one costmap; one search per start cell."""

    def __init__(self, cost: np.ndarray) -> None:
        from scipy.sparse import coo_matrix

        self.shape = rows, cols = cost.shape
        self.free = cost < INSCRIBED
        w = COST_NEUTRAL + COST_FACTOR * cost.astype(np.float64)
        idx = np.arange(rows * cols).reshape(rows, cols)
        src, dst, wt = [], [], []
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r0, r1 = max(0, -dr), rows - max(0, dr)
            c0, c1 = max(0, -dc), cols - max(0, dc)
            a = (slice(r0, r1), slice(c0, c1))
            b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
            ok = self.free[a] & self.free[b]
            step = math.hypot(dr, dc)
            src.append(idx[a][ok])
            dst.append(idx[b][ok])
            wt.append(step * 0.5 * (w[a][ok] + w[b][ok]))
        s, d, x = np.concatenate(src), np.concatenate(dst), np.concatenate(wt)
        n = rows * cols
        self.graph = coo_matrix(
            (np.concatenate([x, x]), (np.concatenate([s, d]), np.concatenate([d, s]))), (n, n)
        ).tocsr()

    def nearest_free(self, r: int, c: int) -> tuple[int, int]:
        """The cell itself if it is free, else the nearest free cell (ties: lowest index)."""
        rows, cols = self.shape
        r, c = min(max(r, 0), rows - 1), min(max(c, 0), cols - 1)
        if self.free[r, c]:
            return r, c
        fr, fc = np.nonzero(self.free)
        if fr.size == 0:
            raise MapError("the costmap has no free cell")
        k = int(np.argmin((fr - r) ** 2 + (fc - c) ** 2))
        return int(fr[k]), int(fc[k])

    def search(self, start: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(cost to every cell, predecessors) of the search from the free cell ``start``."""
        from scipy.sparse.csgraph import dijkstra

        k = start[0] * self.shape[1] + start[1]
        dist, pred = dijkstra(self.graph, directed=False, indices=k, return_predecessors=True)
        return dist, pred

    def path(self, pred: np.ndarray, start: tuple[int, int], goal: tuple[int, int]):
        """The cells (row, col) from ``start`` to ``goal`` on a search's predecessors, or None."""
        cols = self.shape[1]
        k, s = goal[0] * cols + goal[1], start[0] * cols + start[1]
        out = [k]
        while k != s:
            k = int(pred[k])
            if k < 0:
                return None
            out.append(k)
        out.reverse()
        return [(q // cols, q % cols) for q in out]


def plan_edges(graph, occ: np.ndarray, res: float, origin: tuple[float, float]) -> dict:
    """Per directed edge ``(u, v)``: its waypoints (metres), path length and passage width.

    Returns ``{(u, v): {"points": [[x, y], ...], "length": m, "width": m}}``; an edge with no
    path through the costmap is listed with ``points`` None."""
    h, w = occ.shape
    ox, oy = origin
    cost, dist = inflated_costs(occ, res)
    planner = GridPlanner(cost)

    def cell(x, y):
        return h - 1 - int(math.floor((y - oy) / res)), int(math.floor((x - ox) / res))

    def centre(r, c):
        return ox + (c + 0.5) * res, oy + (h - 1 - r + 0.5) * res

    cells = [planner.nearest_free(*cell(float(x), float(y))) for x, y in graph.pos]
    out = {}
    for u in range(graph.n_vertices):
        nbrs = sorted(int(v) for v in graph.neighbors[u])
        if not nbrs:
            continue
        _, pred = planner.search(cells[u])
        for v in nbrs:
            route = planner.path(pred, cells[u], cells[v])
            if route is None:
                out[(u, v)] = {"points": None, "length": math.inf, "width": 0.0}
                continue
            pts = [tuple(graph.pos[u])] + [centre(r, c) for r, c in route] + [tuple(graph.pos[v])]
            pts = np.array(pts, dtype=np.float64)
            seg = np.hypot(*np.diff(pts, axis=0).T)
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            length = float(cum[-1])
            inner = (cum[1:-1] >= END_EXCLUSION) & (cum[1:-1] <= length - END_EXCLUSION)
            rr = np.array([r for r, _ in route])
            cc = np.array([c for _, c in route])
            width = float(2.0 * dist[rr[inner], cc[inner]].min()) if inner.any() else math.inf
            keep = _simplify(pts / res, TOLERANCE_PX)
            way = pts[keep]
            out[(u, v)] = {
                "points": [[round(float(x), 4), round(float(y), 4)] for x, y in way],
                "length": round(float(np.hypot(*np.diff(way, axis=0).T).sum()), 4),
                "width": round(width, 4) if math.isfinite(width) else math.inf,
            }
    return out


def _decode(entry: dict) -> dict:
    out = {}
    for u, v, pts, length, width in entry["edges"]:
        out[(u, v)] = {
            "points": pts,
            "length": math.inf if length is None else length,
            "width": math.inf if width is None else width,
        }
    return out


def edge_plans(graph) -> dict:
    """The plans of ``graph``'s directed edges (:func:`plan_edges`): the shipped table entry of
    the same map (name and ``.graph`` hash), else planned on its occupancy image.

    Raises :class:`MapError` for a graph without an occupancy image (a map with only a walls
    file has no costmap here: its legs follow the straight edges)."""
    src = graph.meta.get("source")
    if src is not None:
        path = Path(src)
        entry = SHIPPED.entry(path)
        if entry is not None:
            return _decode(entry)
        found = image_of(path)
        if found is not None:
            return plan_edges(graph, *occupancy_mask(*found))
    raise MapError(f"map {graph.name!r} has no occupancy image to plan its edges on")


def build_table(map_dir: Path, names: list[str] | None = None) -> dict:
    """The plans of every map in ``map_dir`` with an occupancy image (or those in ``names``)."""
    from patrol_env.maps.patrolling_sim import load_graph

    def make(gp: Path, found: tuple[Path, Path]) -> dict:
        plans = plan_edges(load_graph(gp), *occupancy_mask(*found))
        return {
            "edges": [
                [u, v, p["points"], _num(p["length"]), _num(p["width"])]
                for (u, v), p in sorted(plans.items())
            ]
        }

    maps = build_entries(map_dir, image_of, make, names)
    return {
        "provenance": (
            "per directed edge u -> v: waypoints (metres, the map frame), path length and passage "
            "width of the cheapest 8-connected grid path through patrolling_sim's global costmap "
            f"(occupancy image maps/<map>/<map>.pgm and .yaml, inscribed radius {INSCRIBED_RADIUS}"
            f" m lethal, inflation to {INFLATION_RADIUS} m with cost_scaling_factor "
            f"{COST_SCALING}, navfn's cell cost {COST_NEUTRAL} + {COST_FACTOR} cost), simplified "
            f"by Douglas-Peucker at {TOLERANCE_PX} cell; width = twice the distance to the nearest "
            f"occupied pixel, minimum along the path, {END_EXCLUSION} m at each end excluded; "
            "generated by python -m patrol_env.maps.plans; BSD licence and copyright of "
            "patrolling_sim in patrolling_sim/LICENSE beside this file"
        ),
        "maps": maps,
    }


def _num(x: float):
    return None if not math.isfinite(x) else x


def plan_widths(graph) -> dict[tuple[int, int], float]:
    """Per edge (u < v), the passage width (m) along its global plan, the narrower of its two
    directions (:func:`edge_plans`; :class:`MapError` for a map without an occupancy image)."""
    plans = edge_plans(graph)
    out = {}
    for u, v in plans:
        if u < v:
            out[(u, v)] = min(plans[(u, v)]["width"], plans[(v, u)]["width"])
    return out


def class_changes(graph, plans: dict, lane: float) -> list[tuple[int, int, float, float]]:
    """(u, v, chord width, path width) of the edges (u < v) whose single-lane class (width below
    ``lane``) differs between the straight-chord width table and the planned paths (the
    narrower of the two directions)."""
    from patrol_env.maps.passages import edge_widths

    chord = edge_widths(graph)
    out = []
    for u, v in sorted(chord):
        pw = min(plans[(u, v)]["width"], plans[(v, u)]["width"])
        if (chord[(u, v)] < lane) != (pw < lane):
            out.append((u, v, chord[(u, v)], pw))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="plan every edge of the patrolling_sim maps")
    ap.add_argument("--maps", default="../shared/maps/patrolling_sim")
    ap.add_argument("--out", default=str(TABLE))
    ap.add_argument("--only", nargs="*", help="map names (default: every map with an image)")
    args = ap.parse_args(argv)
    maps = Path(args.maps)
    if not maps.is_dir():
        ap.error(f"{maps}: no such folder (the patrolling_sim maps with occupancy/)")
    table = build_table(maps, args.only)
    write_json(table, Path(args.out))
    from patrol_env.maps.patrolling_sim import load_graph

    # the event simulator's single-lane threshold with the reference radii (sim/blocking.py)
    lane = 3.0 * INSCRIBED_RADIUS + 0.225
    for name, e in table["maps"].items():
        g = load_graph(maps / f"{name}.graph")
        plans = _decode(e)
        changes = class_changes(g, plans, lane)
        print(f"{name}: {len(e['edges'])} directed edges; class changes at {lane:.3f} m:")
        for u, v, cw, pw in changes:
            print(f"  {u}-{v}: chord {cw:.3f} m, planned path {pw:.3f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
