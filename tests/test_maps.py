"""Tests for patrol_env.maps: loading, validation, shortest paths, round trips, built-in maps."""

from __future__ import annotations

import math
import pickle
import re
import warnings
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrol_env.maps import (
    BUILTIN_MAPS,
    DEFAULT_MAP,
    MapError,
    MapWarning,
    PatrolGraph,
    builtin_map,
    from_networkx,
    load_graph,
    nearest_vertex,
    read_initial_poses,
    resolve_map,
    save_graph,
    start_vertices_from_poses,
    to_networkx,
)
from tests.helpers import GRAPH_FILES, MAPS_DIR


def _maps_dir() -> Path:
    return MAPS_DIR


def _load_quiet(path: Path) -> PatrolGraph:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapWarning)
        return load_graph(path)


def _graph(pos, edges, name="hand") -> PatrolGraph:
    """PatrolGraph from positions and (u, v, cost) edges, through the raw constructor."""
    m = len(pos)
    cost = np.full((m, m), np.inf)
    np.fill_diagonal(cost, 0.0)
    nbrs: list[list[int]] = [[] for _ in range(m)]
    for u, v, c in edges:
        cost[u, v] = cost[v, u] = c
        nbrs[u].append(v)
        nbrs[v].append(u)
    return PatrolGraph(name, np.array(pos, float), tuple(tuple(r) for r in nbrs), cost)


# ---------------------------------------------------------------------------------------------
# real patrolling_sim maps
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("path", GRAPH_FILES, ids=lambda p: p.name)
def test_every_reference_graph_loads(path):
    """Every packaged .graph file loads into a connected, validated graph."""
    g = _load_quiet(path)
    assert g.name == path.stem
    assert g.n_vertices == int(path.read_text().split()[0])
    assert np.isfinite(g.dist).all()
    assert g.units_per_metre == pytest.approx(1.0 / g.meta["resolution"])


def test_cumberland_counts():
    """Cumberland has 40 vertices and 44 edges."""
    g = load_graph(_maps_dir() / "cumberland.graph")
    assert (g.n_vertices, g.n_edges) == (40, 44)


def test_cumberland_units():
    """Cumberland positions and costs are pixels times the 0.075 m/px resolution."""
    g = load_graph(_maps_dir() / "cumberland.graph")
    assert g.pos[0] == pytest.approx((31 * 0.075, 289 * 0.075))
    assert g.cost[0, 2] == pytest.approx(177 * 0.075)
    assert g.native_cost[0, 2] == pytest.approx(177)
    assert g.meta["directions"][(0, 2)] == "S"


def test_cumberland_8_start_vertices():
    """The cumberland_8 initial poses map to start vertices (30, 0, 12, 22, 33, 4, 26, 6)."""
    d = _maps_dir()
    g = load_graph(d / "cumberland.graph")
    poses = read_initial_poses(d / "params" / "initial_poses.txt", "cumberland_8")
    assert start_vertices_from_poses(g, poses) == (30, 0, 12, 22, 33, 4, 26, 6)


def test_move_base_arena_warns_and_uses_min_cost():
    """move_base_arena's asymmetric edge 3-12 (83 vs 49 px) warns and uses the minimum."""
    path = _maps_dir() / "move_base_arena.graph"
    with pytest.warns(MapWarning, match=r"move_base_arena.*3-12"):
        g = load_graph(path)
    assert g.native_cost[3, 12] == pytest.approx(49)
    assert g.native_cost[12, 3] == pytest.approx(49)


def test_example_parallel_edges_merge_with_warning():
    """example.graph's doubly listed neighbours (8-12, 14-16) become single edges with a warning."""
    with pytest.warns(MapWarning, match="merged"):
        g = load_graph(_maps_dir() / "example.graph")
    assert g.neighbors[8].count(12) == 1
    assert g.meta["file_neighbors"][8] == (12, 11, 12)
    assert g.meta["parallel_edges"][(8, 12)] == (65.0, 65.0)


# ---------------------------------------------------------------------------------------------
# malformed .graph files
# ---------------------------------------------------------------------------------------------

GOOD = """3 100 100 0.1 0 0
0 10 10 2 1 E 10 2 N 10
1 20 10 2 0 W 10 2 NW 14
2 10 20 2 0 S 10 1 SE 14
"""

BAD_FILES = {
    "truncated": (GOOD.rstrip()[:-2], 2, "truncated"),
    "bad_number": (GOOD.replace("1 20 10", "1 2O 10"), 1, "not a number"),
    "nan": (GOOD.replace("2 NW 14", "2 NW nan"), 1, "not finite"),
    "negative_cost": (GOOD.replace("0 S 10", "0 S -10"), 2, "must be positive"),
    "neighbour_out_of_range": (GOOD.replace("2 NW 14", "7 NW 14"), 1, "out of range"),
    "missing_back_edge": (
        GOOD.replace("2 10 20 2 0 S 10 1 SE 14", "2 10 20 1 0 S 10"),
        1,
        "back-edge",
    ),
    "disconnected": (
        "4 100 100 0.1 0 0\n0 0 0 1 1 E 10\n1 10 0 1 0 W 10\n2 0 50 1 3 E 10\n3 10 50 1 2 W 10\n",
        2,
        "not reachable",
    ),
    "degree_0": ("3 100 100 0.1 0 0\n0 0 0 1 1 E 10\n1 10 0 1 0 W 10\n2 5 5 0\n", 2, "degree 0"),
    "self_loop": (GOOD.replace("2 NW 14", "1 NW 14"), 1, "self-loop"),
    "ids_out_of_order": (
        GOOD.replace("\n1 20 10", "\nX 20 10")
        .replace("\n2 10 20", "\n1 10 20")
        .replace("\nX", "\n2"),
        1,
        "out of order",
    ),
    "trailing_junk": (GOOD + "junk 42\n", 2, "trailing"),
}


def test_good_fixture_loads(tmp_path):
    """The unmodified fixture used for the malformed variants is itself valid."""
    p = tmp_path / "good.graph"
    p.write_text(GOOD)
    g = load_graph(p)
    assert g.n_edges == 3 and g.cost[1, 2] == pytest.approx(1.4)


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_malformed_graph_rejected(tmp_path, case):
    """Each malformed variant raises a MapError naming the file, the vertex and the problem."""
    text, vertex, problem = BAD_FILES[case]
    p = tmp_path / f"{case}.graph"
    p.write_text(text)
    with pytest.raises(MapError) as info:
        load_graph(p)
    msg = str(info.value)
    assert p.name in msg
    assert re.search(rf"vertex {vertex}\b", msg), msg
    assert problem in msg


@pytest.mark.parametrize(
    "header, problem",
    [
        ("3 100 100 0 0 0", "resolution"),
        ("three 100 100 0.1 0 0", "vertex count"),
        ("3 100", "truncated"),
    ],
)
def test_malformed_header_rejected(tmp_path, header, problem):
    """A bad or truncated header raises a MapError naming the file and the header field."""
    p = tmp_path / "hdr.graph"
    p.write_text(header + GOOD[GOOD.index("\n") :] if len(header.split()) == 6 else header)
    with pytest.raises(MapError, match=problem) as info:
        load_graph(p)
    assert p.name in str(info.value) and "header" in str(info.value)


def test_constructor_rejects_asymmetric_cost():
    """PatrolGraph itself rejects a cost matrix that is not symmetric."""
    cost = np.array([[0.0, 1.0], [2.0, 0.0]])
    with pytest.raises(MapError, match="cost"):
        PatrolGraph("x", np.zeros((2, 2)), ((1,), (0,)), cost)


def test_constructor_rejects_disconnected():
    """PatrolGraph itself rejects a disconnected graph and names the unreachable vertices."""
    with pytest.raises(MapError, match=r"not reachable.*2, 3"):
        _graph([(0, 0)] * 4, [(0, 1, 1.0), (2, 3, 1.0)])


def test_constructor_rejects_inconsistent_neighbours():
    """PatrolGraph rejects neighbour lists that disagree with the finite costs."""
    cost = np.array([[0.0, 1.0, np.inf], [1.0, 0.0, 1.0], [np.inf, 1.0, 0.0]])
    with pytest.raises(MapError, match="vertex 0"):
        PatrolGraph("x", np.zeros((3, 2)), ((1, 2), (0, 2), (1,)), cost)


# ---------------------------------------------------------------------------------------------
# shortest paths
# ---------------------------------------------------------------------------------------------

# 0-1 direct costs 10 but 0-2-1 costs 6; 0->3 ties 0-2-1-3 = 0-2-4-3 = 10 (3 hops each);
# 0->5 ties direct 11 (1 hop) with 0-2-1-3-5 = 11 (4 hops).
HAND_EDGES = [
    (0, 1, 10),
    (0, 2, 3),
    (2, 1, 3),
    (1, 3, 4),
    (2, 4, 5),
    (4, 3, 2),
    (3, 5, 1),
    (0, 5, 11),
]


@pytest.fixture
def hand():
    return _graph([(0, 0), (6, 0), (3, 1), (8, 3), (5, 4), (9, 4)], HAND_EDGES)


def test_shortest_beats_fewest_hops(hand):
    """0->1 goes 0-2-1 (6 m, 2 hops) rather than along the direct 10 m edge."""
    assert hand.dist[0, 1] == 6 and hand.hops[0, 1] == 2 and hand.next_hop[0, 1] == 2
    assert hand.path(0, 1) == [0, 2, 1]


def test_equal_length_tie_goes_to_lower_id(hand):
    """Equal-length, equal-hop paths 0-2-1-3 and 0-2-4-3 resolve to the lower-id vertex 1."""
    assert hand.dist[0, 3] == 10 and hand.hops[0, 3] == 3
    assert hand.path(0, 3) == [0, 2, 1, 3]
    assert hand.next_hop[3, 2] == 1 and hand.path(5, 2) == [5, 3, 1, 2]


def test_equal_length_tie_prefers_fewer_hops(hand):
    """Between equal-length paths the one with fewer edges wins (0-5 direct over 0-2-1-3-5)."""
    assert hand.dist[0, 5] == 11 and hand.hops[0, 5] == 1 and hand.next_hop[0, 5] == 5
    assert hand.hops[5, 0] == 1


def test_hand_distance_table(hand):
    """The full distance row of vertex 0 and a few others match hand computation."""
    assert hand.dist[0].tolist() == [0, 6, 3, 10, 8, 11]
    assert hand.hops[0].tolist() == [0, 2, 1, 3, 2, 1]
    assert hand.next_hop[0].tolist() == [0, 2, 2, 2, 2, 5]
    assert (hand.dist[1, 4], hand.next_hop[1, 4], hand.hops[1, 4]) == (6, 3, 2)
    assert np.diag(hand.next_hop).tolist() == list(range(6))


def test_arrays_are_read_only(hand):
    """pos, cost, dist, hops and next_hop cannot be modified in place."""
    for arr in (hand.pos, hand.cost, hand.dist, hand.hops, hand.next_hop, hand.degree):
        with pytest.raises(ValueError):
            arr[0] = 1


def test_pickle_round_trip_keeps_read_only(hand):
    """A pickled and restored graph has the same tables and read-only arrays."""
    g = pickle.loads(pickle.dumps(hand))
    assert np.array_equal(g.next_hop, hand.next_hop) and not g.dist.flags.writeable


@st.composite
def connected_graphs(draw):
    m = draw(st.integers(2, 9))
    edges = {(draw(st.integers(0, i - 1)), i) for i in range(1, m)}
    for u, v in draw(
        st.lists(st.tuples(st.integers(0, m - 1), st.integers(0, m - 1)), max_size=14)
    ):
        if u != v:
            edges.add((min(u, v), max(u, v)))
    G = nx.Graph()
    G.add_nodes_from((i, {"pos": (float(i), float(i * i % 7))}) for i in range(m))
    for u, v in sorted(edges):
        G.add_edge(u, v, length=draw(st.integers(1, 4)))  # small integers: many exact ties
    return G


@settings(max_examples=80, deadline=None)
@given(connected_graphs())
@pytest.mark.slow
def test_shortest_paths_property(G):
    """dist matches networkx; next_hop paths have length dist, hops edges and obey the tie rule."""
    g = from_networkx(G)
    m = g.n_vertices
    ref = nx.floyd_warshall_numpy(G, nodelist=range(m), weight="length")
    np.testing.assert_allclose(g.dist, ref)
    assert np.array_equal(g.dist, g.dist.T) and np.array_equal(g.hops, g.hops.T)
    d = g.dist
    assert (d[:, None, :] <= d[:, :, None] + d[None, :, :] + 1e-9).all()
    for u in range(m):
        for v in range(m):
            p = g.path(u, v)
            assert p[0] == u and p[-1] == v and len(p) - 1 == g.hops[u, v]
            assert sum(g.cost[a, b] for a, b in zip(p, p[1:])) == pytest.approx(d[u, v])
            if u != v:
                alls = [tuple(q) for q in nx.all_shortest_paths(G, u, v, weight="length")]
                fewest = min(len(q) for q in alls)
                assert tuple(p) == min(q for q in alls if len(q) == fewest)


def test_summary_hand_values():
    """summary() of a hand-made 4-vertex graph matches hand-computed numbers."""
    g = _graph([(0, 0), (3, 0), (0, 4), (3, 4)], [(0, 1, 3), (0, 2, 4), (1, 2, 5), (2, 3, 3)])
    assert g.summary() == {
        "vertices": 4,
        "edges": 4,
        "average_degree": 2.0,
        "total_edge_length_m": 15.0,
        "diameter_m": 8.0,
        "diameter_hops": 2,
        "bbox": (0.0, 0.0, 3.0, 4.0),
    }
    assert g.edges == [(0, 1), (0, 2), (1, 2), (2, 3)] and g.degree.tolist() == [2, 2, 3, 1]


# ---------------------------------------------------------------------------------------------
# round trips
# ---------------------------------------------------------------------------------------------


def _assert_same(a: PatrolGraph, b: PatrolGraph) -> None:
    assert a.neighbors == b.neighbors
    np.testing.assert_allclose(a.pos, b.pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-12)
    assert a.units_per_metre == pytest.approx(b.units_per_metre)


@pytest.mark.parametrize("name", ["cumberland", "move_base_arena", "ctcv"])
def test_save_load_round_trip_file_map(tmp_path, name):
    """Saving a loaded reference map and loading it again gives the same graph."""
    g = _load_quiet(_maps_dir() / f"{name}.graph")
    p = tmp_path / f"{name}.graph"
    save_graph(g, p)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MapWarning)  # the asymmetric cost was resolved on save
        h = load_graph(p)
    _assert_same(g, h)
    assert h.meta["directions"] == {k: v for k, v in g.meta["directions"].items()}


def test_save_reproduces_cumberland_file(tmp_path):
    """Saving the loaded cumberland map reproduces the original file byte for byte."""
    src = _maps_dir() / "cumberland.graph"
    save_graph(load_graph(src), tmp_path / "c.graph")
    assert (tmp_path / "c.graph").read_text() == src.read_text()


@pytest.mark.parametrize("name", sorted(BUILTIN_MAPS))
def test_save_load_round_trip_builtin(tmp_path, name):
    """Saving a built-in map (non-integral metres) and loading it again gives the same graph."""
    g = builtin_map(name)
    p = tmp_path / f"{name}.graph"
    save_graph(g, p)
    _assert_same(g, load_graph(p))


def test_networkx_round_trip():
    """to_networkx then from_networkx reproduces positions, neighbours and costs."""
    g = builtin_map("office")
    G = to_networkx(g)
    assert G.edges[0, 1]["length"] == G.edges[0, 1]["weight"] == g.cost[0, 1]
    _assert_same(g, from_networkx(G, name="office"))


def test_from_networkx_relabels_and_defaults():
    """Non-integer nodes are relabelled in sorted order; weight and Euclidean lengths are used."""
    G = nx.Graph()
    G.add_node("b", pos=(3.0, 0.0))
    G.add_node("a", pos=(0.0, 0.0))
    G.add_node("c", pos=(3.0, 4.0))
    G.add_edge("a", "b", weight=7.0)
    G.add_edge("b", "c")
    g = from_networkx(G, name="abc")
    assert g.meta["node_labels"] == ["a", "b", "c"]
    assert g.cost[0, 1] == 7.0 and g.cost[1, 2] == 4.0 and g.name == "abc"


def test_from_networkx_missing_pos():
    """A node without a pos attribute raises a MapError naming the node."""
    G = nx.Graph()
    G.add_node(0, pos=(0, 0))
    G.add_node(1)
    G.add_edge(0, 1, length=1.0)
    with pytest.raises(MapError, match="node 1"):
        from_networkx(G)


# ---------------------------------------------------------------------------------------------
# initial poses and start vertices
# ---------------------------------------------------------------------------------------------


def _poses_file(tmp_path, body: str) -> Path:
    p = tmp_path / "initial_poses.txt"
    p.write_text("[InitialPoses]\n" + body)
    return p


def test_read_initial_poses_parses_pairs(tmp_path):
    """An entry is read as (x, y) pairs, skipping the [InitialPoses] header."""
    p = _poses_file(tmp_path, "m_2: [1.5, 2, -3.0, 4.25 ]\nm_1: [0, 0]\n")
    assert read_initial_poses(p, "m_2") == [(1.5, 2.0), (-3.0, 4.25)]


def test_read_initial_poses_missing_key_lists_keys(tmp_path):
    """A missing key raises a MapError listing the keys available for that map."""
    p = _poses_file(
        tmp_path, "cumberland_1: [0, 0]\ncumberland_4_a: [0, 0, 1, 1, 2, 2, 3, 3]\ngrid_1: [1, 1]\n"
    )
    with pytest.raises(MapError, match=r"cumberland_9.*cumberland_1, cumberland_4_a") as info:
        read_initial_poses(p, "cumberland_9")
    assert "grid_1" not in str(info.value)


@pytest.mark.parametrize(
    "body, problem", [("m_1: [1, 2, 3]", "even"), ("m_1: [1, x]", "bad number")]
)
def test_read_initial_poses_bad_entry(tmp_path, body, problem):
    """An odd number count or a non-numeric value raises a MapError naming the entry."""
    with pytest.raises(MapError, match=problem):
        read_initial_poses(_poses_file(tmp_path, body + "\n"), "m_1")


def test_nearest_vertex_l1_ties_to_lowest_id():
    """nearest_vertex uses L1 distance and breaks ties toward the lowest id."""
    g = _graph([(0, 0), (2, 0), (1, 1), (0.9, -0.1)], [(0, 1, 2), (1, 2, 1.5), (2, 3, 1.2)])
    assert nearest_vertex(g, (1.0, 0.0)) == 3  # L1: 1, 1, 1, 0.2
    assert nearest_vertex(g, (1.0, 2.0)) == 2
    g2 = _graph([(1, 0), (0, 1)], [(0, 1, 1.5)])
    assert nearest_vertex(g2, (0, 0)) == 0
    assert start_vertices_from_poses(g2, [(0, 0), (0, 0.9)]) == (0, 1)


# ---------------------------------------------------------------------------------------------
# built-in maps and resolve_map
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(BUILTIN_MAPS))
def test_builtin_builds_connected(name):
    """Every registered built-in map builds and is connected."""
    g = builtin_map(name)
    assert g.name == name and g.n_vertices >= 2 and np.isfinite(g.dist).all()


def test_office_shape():
    """The default office map has 40 vertices, average degree in [2.0, 2.4] and a ~50 x 35 m extent."""
    assert DEFAULT_MAP == "office"
    g = builtin_map(DEFAULT_MAP)
    s = g.summary()
    assert s["vertices"] == 40 and 2.0 <= s["average_degree"] <= 2.4
    x0, y0, x1, y1 = s["bbox"]
    assert 40 <= x1 - x0 <= 60 and 25 <= y1 - y0 <= 40
    assert (g.cost[np.isfinite(g.cost)] >= 0).all()
    euclid = np.hypot(*(g.pos[:, None, :] - g.pos[None, :, :]).transpose(2, 0, 1))
    assert all(g.cost[u, v] >= euclid[u, v] - 1e-9 for u, v in g.edges)


def test_builtin_parameters():
    """Generator keyword arguments change the built-in maps as documented."""
    assert builtin_map("grid", rows=3, cols=4, spacing=2.0).summary()["edges"] == 17
    r = builtin_map("ring", n=8, spacing=3.0)
    assert (
        r.n_edges == 8
        and r.cost[0, 1] == 3.0
        and math.dist(r.pos[0], r.pos[1]) == pytest.approx(3.0)
    )
    c = builtin_map("corridor", n=4, spacing=2.5)
    assert c.dist[0, 3] == 7.5 and c.hops[0, 3] == 3


def test_random_geometric_deterministic():
    """random_geometric is reproducible for a seed and differs between seeds."""
    a, b = builtin_map("random_geometric", seed=3), builtin_map("random_geometric", seed=3)
    assert np.array_equal(a.pos, b.pos) and a.neighbors == b.neighbors
    assert not np.array_equal(a.pos, builtin_map("random_geometric", seed=4).pos)
    assert builtin_map("random_geometric", n=15, radius=9.0, size=30.0).n_vertices == 15


def test_unknown_builtin_lists_names():
    """An unknown built-in name raises a MapError listing the known names."""
    with pytest.raises(MapError) as info:
        builtin_map("nope")
    assert all(n in str(info.value) for n in BUILTIN_MAPS)


def test_resolve_map_accepts_all_specs(tmp_path):
    """resolve_map takes a PatrolGraph, a networkx graph, a built-in name and a .graph path."""
    g = builtin_map("corridor")
    assert resolve_map(g) is g
    assert resolve_map(to_networkx(g)).n_edges == g.n_edges
    assert resolve_map("grid").n_vertices == 25
    save_graph(g, tmp_path / "c.graph")
    assert resolve_map(tmp_path / "c.graph").n_vertices == 10
    assert resolve_map(str(tmp_path / "c.graph")).name == "c"


def test_resolve_map_unknown_string():
    """A string that is neither a built-in name nor a file raises a MapError saying both."""
    with pytest.raises(MapError, match=r"built-in.*office.*file"):
        resolve_map("no_such_map_or_file")
