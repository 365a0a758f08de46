"""Walls from occupancy images: hand-computed conversions on tiny images, the sources."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from patrol_env.maps import PACKAGED_MAP_DIR, MapError, load_graph
from patrol_env.maps import walls as W
from patrol_env.maps.derived import sha256

SHARED = Path(__file__).resolve().parents[1] / ".." / ".." / "shared" / "maps" / "patrolling_sim"
if not SHARED.is_dir():
    SHARED = Path("/work/shared/maps/patrolling_sim")


def _norm(segs):
    """Segments as undirected, rounded tuples (the conversion's direction is not part of it)."""
    out = set()
    for x0, y0, x1, y1 in segs:
        a, b = (round(x0, 9), round(y0, 9)), (round(x1, 9), round(y1, 9))
        out.add((a, b) if a <= b else (b, a))
    return out


def test_block_in_a_free_room_by_hand():
    # 4 x 4 free image with the centre 2 x 2 occupied; 0.5 m/px, bottom-left corner at (10, 20).
    occ = np.zeros((4, 4), dtype=bool)
    occ[1:3, 1:3] = True
    segs = W.walls_from_mask(occ, 0.5, (10.0, 20.0))
    # the image border (outside counts as occupied): x 10..12, y 20..22
    border = {
        ((10, 20), (12, 20)),
        ((12, 20), (12, 22)),
        ((10, 22), (12, 22)),
        ((10, 20), (10, 22)),
    }
    # the block: pixel rows 1..2 (corner rows 1..3 -> y = 20 + (4 - r) * 0.5 = 21.5 .. 20.5)
    block = {
        ((10.5, 20.5), (11.5, 20.5)),
        ((11.5, 20.5), (11.5, 21.5)),
        ((10.5, 21.5), (11.5, 21.5)),
        ((10.5, 20.5), (10.5, 21.5)),
    }
    want = {(tuple(map(float, a)), tuple(map(float, b))) for a, b in border | block}
    assert _norm(segs) == want
    assert len(segs) == 8


def test_staircase_merges_within_one_pixel():
    # a wall below the diagonal: pixel (r, c) occupied when c < r (a staircase of 1 px steps).
    n = 6
    occ = np.fromfunction(lambda r, c: c < r, (n, n), dtype=int)
    segs = W.walls_from_mask(occ, 1.0, (0.0, 0.0))
    # the free triangle (c >= r) is bounded by the top border y = 6, the right border x = 6 and
    # the staircase from corner (row 6, col 6) to (row 0, col 0), i.e. from (6, 0) to (0, 6) in
    # metres; every inner corner of it is 1/sqrt(2) = 0.707 px from that chord, within the
    # 1 px tolerance, so it becomes one diagonal segment
    assert _norm(segs) == {
        ((0.0, 6.0), (6.0, 0.0)),
        ((0.0, 6.0), (6.0, 6.0)),
        ((6.0, 0.0), (6.0, 6.0)),
    }
    # with no tolerance the staircase stays: 6 risers and 6 treads, plus the two borders
    assert len(W.walls_from_mask(occ, 1.0, (0.0, 0.0), tol_px=0.0)) == 14


def test_straight_run_is_one_segment():
    # 5 x 7 image, the middle row occupied, 0.1 m/px: two rooms of 0.7 x 0.2 m
    occ = np.zeros((5, 7), dtype=bool)
    occ[2, :] = True
    segs = W.walls_from_mask(occ, 0.1, (0.0, 0.0))
    # corner row r sits at y = (5 - r) * 0.1: the top room spans corner rows 0..2 (y 0.5..0.3),
    # the bottom room rows 3..5 (y 0.2..0); each straight side is one segment
    assert _norm(segs) == {
        ((0.0, 0.3), (0.7, 0.3)),
        ((0.0, 0.5), (0.7, 0.5)),
        ((0.0, 0.3), (0.0, 0.5)),
        ((0.7, 0.3), (0.7, 0.5)),
        ((0.0, 0.0), (0.7, 0.0)),
        ((0.0, 0.2), (0.7, 0.2)),
        ((0.0, 0.0), (0.0, 0.2)),
        ((0.7, 0.0), (0.7, 0.2)),
    }


def test_diagonal_touch_keeps_both_rooms_closed():
    # 2 x 2 px occupied blocks touching at one corner: the free 2 x 2 px rooms (bottom-left and
    # top-right, 1 m/px) meet at corner (2, 2), shared by four sides; each stays a closed square
    occ = np.zeros((4, 4), dtype=bool)
    occ[:2, :2] = True
    occ[2:, 2:] = True
    segs = W.walls_from_mask(occ, 1.0, (0.0, 0.0))
    assert _norm(segs) == {
        ((0.0, 0.0), (0.0, 2.0)),
        ((0.0, 0.0), (2.0, 0.0)),
        ((0.0, 2.0), (2.0, 2.0)),
        ((2.0, 0.0), (2.0, 2.0)),
        ((2.0, 2.0), (2.0, 4.0)),
        ((2.0, 2.0), (4.0, 2.0)),
        ((2.0, 4.0), (4.0, 4.0)),
        ((4.0, 2.0), (4.0, 4.0)),
    }


def _write_map(tmp: Path, occ: np.ndarray, res: float, origin=(0.0, 0.0)) -> Path:
    occ_dir = tmp / "occupancy"
    occ_dir.mkdir()
    h, w = occ.shape
    pix = np.where(occ, 0, 254).astype(np.uint8)
    (occ_dir / "room.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + pix.tobytes())
    (tmp / "room.yaml").write_text(
        f"image: room.pgm\nresolution: {res}\norigin: [{origin[0]}, {origin[1]}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.19\n"
    )
    gp = tmp / "room.graph"
    # two vertices 10 px apart (cost 10 px), metres = px * res + origin
    gp.write_text(
        f"2\n{w}\n{h}\n{res}\n{origin[0]}\n{origin[1]}\n\n0\n2\n2\n1\n1\nE\n10\n\n1\n12\n2\n1\n0\nW\n10\n"
    )
    return gp


def test_user_map_with_image_and_yaml(tmp_path):
    occ = np.zeros((5, 14), dtype=bool)
    occ[:, 7] = True  # a wall splitting the room, pixel column 7: x = 0.7 .. 0.8
    gp = _write_map(tmp_path, occ, 0.1)
    g = load_graph(gp)
    segs = W.walls_of(g)
    assert ((0.7, 0.0), (0.7, 0.5)) in _norm(segs)
    assert ((0.8, 0.0), (0.8, 0.5)) in _norm(segs)


def test_user_map_with_walls_file(tmp_path):
    gp = _write_map(tmp_path, np.zeros((5, 14), dtype=bool), 0.1)
    (tmp_path / "room.walls").write_text("# x0 y0 x1 y1\n0 0 1.4 0\n0.5 0.1 0.5 0.4  # a pillar\n")
    assert W.walls_of(load_graph(gp)) == [(0.0, 0.0, 1.4, 0.0), (0.5, 0.1, 0.5, 0.4)]
    (tmp_path / "room.walls").write_text("0 0 1\n")
    with pytest.raises(MapError, match=r"room.walls:1: a wall is four finite numbers"):
        W.walls_of(load_graph(gp))


def test_graph_without_floor_plan_is_a_clear_error():
    from patrol_env.maps import builtin_map

    with pytest.raises(MapError, match="has no floor plan: the navground backend needs walls"):
        W.walls_of(builtin_map("ring"))


def test_shipped_table_matches_the_bundled_graphs():
    table = json.loads(W.TABLE.read_text())
    assert "BSD" in table["provenance"]
    for name in ("cumberland", "grid", "broughton"):
        g = load_graph(PACKAGED_MAP_DIR / f"{name}.graph")
        segs = W.walls_of(g)
        assert segs == [tuple(s) for s in table["maps"][name]["segments"]]
        # every vertex of the graph lies in free space, away from every wall
        p = np.array(segs)
        for x, y in g.pos:
            a, b = p[:, :2], p[:, 2:]
            d = b - a
            f = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / (d**2).sum(1), 0, 1)
            dist = np.hypot(a[:, 0] + f * d[:, 0] - x, a[:, 1] + f * d[:, 1] - y)
            assert dist.min() > 0.1, (name, x, y)


@pytest.mark.skipif(not (SHARED / "occupancy").is_dir(), reason="patrolling_sim images absent")
def test_shipped_table_is_what_the_images_give():
    table = json.loads(W.TABLE.read_text())
    gp = SHARED / "cumberland.graph"
    segs = W.walls_from_image(SHARED / "occupancy" / "cumberland.pgm", SHARED / "cumberland.yaml")
    assert [[round(x, 6) for x in s] for s in segs] == table["maps"]["cumberland"]["segments"]
    assert table["maps"]["cumberland"]["graph_sha256"] == sha256(gp)
