"""Global plans through the inflated costmap: hand-computed costs, searches and a doorway."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from patrol_env.maps import PACKAGED_MAP_DIR, load_graph
from patrol_env.maps import plans as P


def test_inflation_costs_by_hand():
    occ = np.zeros((1, 9), dtype=bool)
    occ[0, 0] = True
    cost, dist = P.inflated_costs(occ, 0.1)
    assert dist[0].tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    # 254 on the wall, 253 up to the inscribed 0.33 m, 252 exp(-10 (d - 0.33)) to 0.66 m:
    # d = 0.4: 252 * 0.4966 = 125.1; 0.5: 252 * 0.1827 = 46.0; 0.6: 252 * 0.0672 = 16.9
    assert cost[0].tolist() == [254, 253, 253, 253, 125, 46, 16, 0, 0]


def test_open_grid_search_by_hand():
    planner = P.GridPlanner(np.zeros((4, 4), dtype=np.uint8))
    dist, pred = planner.search((0, 0))
    d = dist.reshape(4, 4)
    assert d[0, 3] == pytest.approx(3 * 50.0)  # three straight steps at COST_NEUTRAL
    assert d[2, 2] == pytest.approx(2 * math.sqrt(2) * 50.0)  # two diagonal steps
    assert d[3, 1] == pytest.approx((2 + math.sqrt(2)) * 50.0)
    assert planner.path(pred, (0, 0), (2, 2)) == [(0, 0), (1, 1), (2, 2)]


def test_search_goes_round_the_obstacle_cells():
    cost = np.zeros((3, 5), dtype=np.uint8)
    cost[0:2, 2] = P.INSCRIBED  # a wall from the top, open in the bottom row
    planner = P.GridPlanner(cost)
    dist, pred = planner.search((0, 0))
    path = planner.path(pred, (0, 0), (0, 4))
    assert (2, 2) in path and all(cost[r, c] < P.INSCRIBED for r, c in path)
    # (0,0) -> (1,1) diagonal, (2,2) diagonal, (1,3) diagonal, (0,4) diagonal: 4 sqrt(2) cells
    assert dist.reshape(3, 5)[0, 4] == pytest.approx(4 * math.sqrt(2) * 50.0)
    cost[2, 2] = P.LETHAL  # closed: no path
    planner = P.GridPlanner(cost)
    _, pred = planner.search((0, 0))
    assert planner.path(pred, (0, 0), (0, 4)) is None
    # a start on an obstacle cell moves to the nearest free one
    assert planner.nearest_free(0, 2) == (0, 1)


def _doorway_map(tmp: Path) -> Path:
    # 20 x 30 px at 0.1 m/px; pixel column 15 is a wall except rows 5..14 (a 1 m doorway)
    occ = np.zeros((20, 30), dtype=bool)
    occ[:, 15] = True
    occ[5:15, 15] = False
    (tmp / "occupancy").mkdir()
    pix = np.where(occ, 0, 254).astype(np.uint8)
    (tmp / "occupancy" / "door.pgm").write_bytes(b"P5\n30 20\n255\n" + pix.tobytes())
    (tmp / "door.yaml").write_text(
        "image: door.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.19\n"
    )
    # vertex 0 at px (5, 9) = (0.5, 0.9) m, vertex 1 at px (25, 9) = (2.5, 0.9) m, cost 20 px
    gp = tmp / "door.graph"
    gp.write_text("2\n30\n20\n0.1\n0\n0\n\n0\n5\n9\n1\n1\nE\n20\n\n1\n25\n9\n1\n0\nW\n20\n")
    return gp


def test_plan_through_a_doorway(tmp_path):
    g = load_graph(_doorway_map(tmp_path))
    plans = P.edge_plans(g)
    assert set(plans) == {(0, 1), (1, 0)}
    p = plans[(0, 1)]
    assert p["points"][0] == [0.5, 0.9] and p["points"][-1] == [2.5, 0.9]
    # vertex cells (row 10): the doorway's middle rows 9 and 10 are 5 px = 0.5 m from the wall
    # pixels at rows 4 and 15, the straight row is the cheapest: about 2 m long
    assert p["length"] == pytest.approx(2.0, abs=0.15)
    # the width is twice the distance at the doorway: 2 * 0.5 m
    assert p["width"] == pytest.approx(1.0)
    assert plans[(1, 0)]["width"] == pytest.approx(1.0)
    # every waypoint segment stays off the wall column (x 1.5 .. 1.6) except inside the door
    for (x0, y0), (x1, y1) in zip(p["points"], p["points"][1:]):
        for f in np.linspace(0, 1, 50):
            x, y = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            if 1.5 <= x <= 1.6:
                assert 0.5 <= y <= 1.5


def test_shipped_plans_cover_every_directed_edge():
    table = json.loads(P.TABLE.read_text())
    assert "BSD" in table["provenance"]
    g = load_graph(PACKAGED_MAP_DIR / "cumberland.graph")
    plans = P.edge_plans(g)
    want = {(u, int(v)) for u in range(g.n_vertices) for v in g.neighbors[u]}
    assert set(plans) == want
    for (u, v), p in plans.items():
        assert p["points"][0] == pytest.approx(list(g.pos[u]), abs=1e-4)
        assert p["points"][-1] == pytest.approx(list(g.pos[v]), abs=1e-4)
        # a path is at least the straight distance between its ends
        assert p["length"] >= math.dist(g.pos[u], g.pos[v]) - 1e-3
