"""Tests for baselines.cyclic: the CGG route construction (docs/baselines.md) and the CGG policy."""

from __future__ import annotations

import time
from types import SimpleNamespace

import networkx as nx
import numpy as np
import pytest

import baselines
import patrol_env
from baselines.cyclic import (
    CyclicGenericGraph,
    build_route,
    plan_route,
    reference_plan,
    route_cost,
    validate_route,
)
from patrol_env.maps import BUILTIN_MAPS, from_networkx, load_graph
from tests.helpers import GRAPH_FILES, MAPS_DIR

CUMBERLAND = MAPS_DIR / "cumberland.graph"
CUMBERLAND_STARTS = [30, 0, 12, 22, 33, 4, 26, 6]
REFERENCE_ROUTE = [
    int(v)
    for v in (
        "0 2 1 2 4 3 4 6 7 5 7 8 7 6 13 11 13 15 14 15 17 18 22 18 21 18 17 27 34 38 34 33 36 33 32 "
        "33 34 27 28 33 28 24 20 24 32 31 32 37 35 37 39 37 32 24 21 20 19 16 9 16 10 16 12 16 19 23 "
        "26 23 29 30 29 26 25 26 29 30 29 23 26 23 19 16 12 16 10 16 9 16 19 20 21 24 32 37 39 37 35 "
        "37 32 31 32 24 20 24 28 33 28 27 34 33 32 33 36 33 34 38 34 27 17 18 21 18 22 18 17 15 14 15 "
        "13 11 13 6 7 8 7 5 7 6 4 3 4 2 1 2 0"
    ).split()
]


def _graph(edges: list[tuple[int, int, float]], name: str = "hand"):
    """PatrolGraph from (u, v, length) edges; positions on a line (lengths are explicit)."""
    G = nx.Graph()
    for u, v, c in edges:
        G.add_edge(u, v, length=c)
    for u in G.nodes:
        G.nodes[u]["pos"] = (float(u), 0.0)
    return from_networkx(G, name)


def _ring(m: int):
    return _graph([(i, (i + 1) % m, 1.0) for i in range(m)], "ring")


def _corridor(m: int):
    return _graph([(i, i + 1, 1.0) for i in range(m - 1)], "corridor")


def _cumberland():
    return load_graph(CUMBERLAND)


def _rot(seq: list[int], k: int) -> list[int]:
    return seq[k:] + seq[:k]


def _episode(graph, starts, duration: float, seed: int = 0, **params):
    env = patrol_env.make(
        graph, n_robots=len(starts), start_vertices=list(starts), duration=duration
    )
    pol = CyclicGenericGraph(**params)
    summary = patrol_env.rollout(env, pol, seed=seed)
    return env, pol, summary


# -- route construction on hand-made graphs ----------------------------------------------------


def test_ring_route_is_the_hamiltonian_cycle():
    """On a 6-ring the route is the ring itself, once around, in one of the two directions."""
    plan = plan_route(_ring(6), [0], np.random.default_rng(0))
    assert plan.kind == "hamiltonian_cycle" and plan.k == 0
    r = plan.route
    assert len(r) == 7 and r[0] == r[-1]
    cyc = r[:-1]
    k = cyc.index(0)
    assert _rot(cyc, k) in ([0, 1, 2, 3, 4, 5], [0, 5, 4, 3, 2, 1])


def test_corridor_route_is_out_and_back():
    """On a 5-vertex corridor the route walks end to end and back: 0..4..0 or 4..0..4."""
    plan = plan_route(_corridor(5), [0], np.random.default_rng(0))
    assert plan.kind == "hamiltonian_path"
    assert plan.route in ([0, 1, 2, 3, 4, 3, 2, 1, 0], [4, 3, 2, 1, 0, 1, 2, 3, 4])


def test_hamilton_sources_robots_falls_back_to_the_longest_leaf_path():
    """Walks only from start vertex 2 of a corridor cannot be Hamiltonian: the leaf path 0-4 wins."""
    plan = plan_route(_corridor(5), [2], np.random.default_rng(0), hamilton_sources="robots")
    assert plan.kind == "path"
    assert plan.route in ([0, 1, 2, 3, 4, 3, 2, 1, 0], [4, 3, 2, 1, 0, 1, 2, 3, 4])


def test_square_with_pendants_uses_cycle_and_one_edge_detours():
    """Square 0-1-2-3 with leaves 4, 5, 6 on 0, 1, 2: main = the square, K = 1, 11 entries."""
    g = _graph(
        [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (3, 0, 1.0), (0, 4, 1.0), (1, 5, 1.0), (2, 6, 1.0)]
    )
    plan = plan_route(g, [0], np.random.default_rng(0))
    assert plan.kind == "cycle" and plan.k == 1
    assert sorted(plan.main[:-1]) == [0, 1, 2, 3]
    r = plan.route
    assert len(r) == 5 + 2 * 3
    for hub, leaf in ((0, 4), (1, 5), (2, 6)):
        i = r.index(leaf)
        assert r[i - 1] == hub and r[i + 1] == hub
    validate_route(g, r)


def test_short_cycle_loses_to_the_path_and_detours_close_the_triangle():
    """Triangle 0-1-2 (3 < floor(10/2) vertices) with tail 2..7 and leaves 8, 9 -> the path."""
    edges = [(0, 1, 1.0), (1, 2, 1.0), (0, 2, 1.0), (0, 8, 3.0), (1, 9, 1.0)]
    edges += [(i, i + 1, 1.0) for i in range(2, 7)]
    g = _graph(edges)
    plan = plan_route(g, [0], np.random.default_rng(0))
    assert plan.kind == "path" and plan.k == 1
    # costliest leaf-to-leaf path: 7 6 5 4 3 2 1 0 8 (10 m) beats ... 2 0 1 9 (8 m)
    assert plan.main in ([7, 6, 5, 4, 3, 2, 1, 0, 8], [8, 0, 1, 2, 3, 4, 5, 6, 7])
    validate_route(g, plan.route)
    assert plan.route == plan.route[::-1]  # out-and-back is a palindrome


def test_detour_bound_is_the_smallest_k_covering_every_edge():
    """Corridor 0-4 (2 m edges) with branch 2-5-6 (1 m): detour 2 5 6 5 2 needs K = 2."""
    g = _graph([(0, 1, 2.0), (1, 2, 2.0), (2, 3, 2.0), (3, 4, 2.0), (2, 5, 1.0), (5, 6, 1.0)])
    plan = plan_route(g, [0], np.random.default_rng(0))
    assert plan.kind == "path" and plan.k == 2
    fwd = [0, 1, 2, 5, 6, 5, 2, 3, 4]
    assert plan.route in (fwd + fwd[-2::-1], fwd[::-1] + fwd[1:])
    assert route_cost(g, plan.route) == pytest.approx(2 * (8.0 + 4.0))


def test_two_vertex_graph_route_is_there_and_back():
    """A single edge 0-1 gives the closed route 0 1 0."""
    assert build_route(_corridor(2), [0], np.random.default_rng(0)) == [0, 1, 0]


def test_fallback_to_detours_from_one_vertex_when_search_finds_nothing():
    """K(2,4) has no Hamiltonian path and no leaves; with budget 1 no cycle is found either."""
    g = _graph([(a, b, 1.0) for a in (0, 1) for b in (2, 3, 4, 5)])
    plan = plan_route(g, [0], np.random.default_rng(0), search_budget=1)
    assert plan.kind == "vertex" and plan.main == [0]
    assert plan.route[0] == plan.route[-1] == 0
    validate_route(g, plan.route)


def test_validate_route_rejects_bad_routes():
    """The validator rejects an open walk, a non-edge step and a route missing an edge."""
    g = _ring(4)
    validate_route(g, [0, 1, 2, 3, 0])
    with pytest.raises(ValueError, match="not closed"):
        validate_route(g, [0, 1, 2, 3])
    with pytest.raises(ValueError, match="not an edge"):
        validate_route(g, [0, 1, 1, 2, 3, 0])
    with pytest.raises(ValueError, match="misses edges"):
        validate_route(g, [0, 1, 2, 3, 2, 1, 0])


def test_bad_parameter_is_rejected():
    """An unknown walk rule and a zero search budget raise ValueError naming the parameter."""
    with pytest.raises(ValueError, match="walk_rule"):
        plan_route(_ring(5), [0], np.random.default_rng(0), walk_rule="dfs")
    with pytest.raises(ValueError, match="search_budget"):
        plan_route(_ring(5), [0], np.random.default_rng(0), search_budget=0)


# -- every map ---------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::patrol_env.maps.MapWarning")
@pytest.mark.parametrize("path", GRAPH_FILES, ids=lambda p: p.stem)
def test_route_is_valid_on_every_patrolling_sim_map(path):
    """On each patrolling_sim map the route is closed, on graph edges, and covers everything."""
    g = load_graph(path)
    for seed in (0, 1):
        validate_route(g, build_route(g, [0], np.random.default_rng(seed)))


@pytest.mark.parametrize("name", sorted(BUILTIN_MAPS))
@pytest.mark.parametrize("rule", ["random", "warnsdorff"])
def test_route_is_valid_on_every_builtin_map(name, rule):
    """On each built-in map, with both walk rules, the route is valid and covers everything."""
    g = BUILTIN_MAPS[name]()
    for seed in (0, 1):
        validate_route(g, build_route(g, [0], np.random.default_rng(seed), walk_rule=rule))


def test_cumberland_route_versus_the_reference_route():
    """The reference route (docs/baselines.md, CGG's reference route) passes the validator; ours is also an out-and-back leaf path."""
    g = _cumberland()
    validate_route(g, REFERENCE_ROUTE)
    t0 = time.perf_counter()
    plan = plan_route(g, CUMBERLAND_STARTS, np.random.default_rng(0))
    build_s = time.perf_counter() - t0
    validate_route(g, plan.route)
    ref_m, our_m = route_cost(g, REFERENCE_ROUTE), route_cost(g, plan.route)
    print(
        f"\ncumberland CGG route: ours {len(plan.route)} entries {our_m:.1f} m (K={plan.k}, "
        f"built in {build_s * 1e3:.1f} ms); reference {len(REFERENCE_ROUTE)} entries "
        f"{ref_m:.1f} m"
    )
    assert plan.kind == "path"  # no cycle of >= 20 vertices on cumberland
    assert REFERENCE_ROUTE == REFERENCE_ROUTE[::-1] and plan.route == plan.route[::-1]
    assert g.degree[plan.main[0]] == 1 and g.degree[plan.main[-1]] == 1
    # the costliest leaf path (30 ... 0, 117.4 m) is longer than the reference's 0 ... 25 one
    assert route_cost(g, plan.main) >= route_cost(g, REFERENCE_ROUTE[:17]) - 1e-9
    assert our_m <= ref_m  # yet its detours make the whole route shorter (768.7 m vs 807.0 m)


# -- the policy --------------------------------------------------------------------------------


def test_registry_builds_cgg():
    """baselines.make("CGG") gives a CyclicGenericGraph named "CGG"."""
    pol = baselines.make("CGG")
    assert isinstance(pol, CyclicGenericGraph) and pol.name == "CGG"


def _visits(env, i: int) -> list[int]:
    """Robot i's registered visits in time order (its start vertex first)."""
    return [v for _, r, v in env.unwrapped.view.visit_log if r == i]


def test_each_robot_starts_at_its_own_vertex_and_all_go_one_way():
    """On a 6-ring, robots at 0, 2, 4 start at their own vertex and step the same way round."""
    env, pol, _ = _episode(_ring(6), [0, 2, 4], duration=10.0)
    cyc = pol.plan.route[:-1]
    step = {(cyc[(k + 1) % 6] - cyc[k]) % 6 for k in range(6)}
    assert len(step) == 1 and step <= {1, 5}  # one direction round the ring
    for i, s in enumerate((0, 2, 4)):
        assert cyc[pol.start_index(i)] == s
        seen = _visits(env, i)
        assert seen[0] == s and len(seen) >= 3
        assert {(b - a) % 6 for a, b in zip(seen, seen[1:], strict=False)} == step


def test_robots_visit_route_vertices_in_route_order():
    """In a 600 s cumberland episode each robot's visits are its rotation of the route."""
    g = _cumberland()
    env, pol, _ = _episode(g, CUMBERLAND_STARTS, duration=600.0)
    cyc = pol.plan.route[:-1]
    for i, s in enumerate(CUMBERLAND_STARTS):
        p = pol.start_index(i)
        assert p == cyc.index(s)  # first occurrence of the start vertex
        seen = _visits(env, i)
        assert len(seen) > 50
        assert seen == [cyc[(p + k) % len(cyc)] for k in range(len(seen))]


def test_shared_start_rule():
    """Two robots at vertex 2 of a corridor leave together ("same") or apart ("spread")."""
    g = _corridor(5)
    env, same, _ = _episode(g, [2, 2], duration=4.0, shared_start="same")
    assert same.start_index(0) == same.start_index(1)
    assert _visits(env, 0)[:2] == _visits(env, 1)[:2]
    env, spread, _ = _episode(g, [2, 2], duration=4.0, shared_start="spread")
    assert spread.start_index(0) != spread.start_index(1)
    assert sorted([_visits(env, 0)[1], _visits(env, 1)[1]]) == [1, 3]  # one to each end


def test_decide_resyncs_when_a_robot_is_off_its_route_position():
    """A robot found at another vertex continues after that vertex's next occurrence."""
    pol = CyclicGenericGraph()
    env = patrol_env.make(_corridor(5), n_robots=1, start_vertices=[0], duration=10.0)
    env.reset(seed=0)
    pol.reset(env, seed=0)
    cyc = pol.plan.route[:-1]  # [4, 3, 2, 1, 0, 1, 2, 3] or [0, 1, 2, 3, 4, 3, 2, 1]
    pol.view = SimpleNamespace(vertex=(cyc[3],))  # robot 0 appears at the route's 4th entry
    pol._ptr[0] = 1
    assert pol.decide(0) == cyc[4]


def test_same_seed_same_route_and_metrics():
    """Two cumberland episodes with seed 3 give identical routes and summaries."""
    g = _cumberland()
    _, a, sa = _episode(g, CUMBERLAND_STARTS, duration=300.0, seed=3)
    _, b, sb = _episode(g, CUMBERLAND_STARTS, duration=300.0, seed=3)
    assert a.plan == b.plan
    for key in ("avg_idleness", "worst_idleness", "decisions", "f_score", "distance"):
        assert sa[key] == sb[key]


def test_route_is_the_same_in_every_run():
    """The route search uses its own fixed seed (route_seed = 1000, the reference's srand(1000)):
    every episode seed gives the same route; route_seed=None draws it from the episode seed."""
    g = _cumberland()
    routes = set()
    for seed in (0, 1, 2, 3):
        pol = CyclicGenericGraph(route="search")
        env = patrol_env.make(g, n_robots=8, start_vertices=list(CUMBERLAND_STARTS))
        env.reset(seed=seed)
        pol.reset(env, seed=seed)
        routes.add(tuple(pol.plan.route))
    assert len(routes) == 1
    assert list(routes.pop()) == build_route(g, CUMBERLAND_STARTS, np.random.default_rng(1000))
    per_seed = set()
    for seed in (0, 1, 2, 3):
        env.reset(seed=seed)
        pol = CyclicGenericGraph(route="search", route_seed=None)
        pol.reset(env, seed=seed)
        per_seed.add(tuple(pol.plan.route))
    assert len(per_seed) > 1


def test_full_cumberland_episode_visits_every_vertex():
    """A 3600 s cumberland episode with 8 robots revisits every vertex."""
    g = _cumberland()
    env, _, summary = _episode(g, CUMBERLAND_STARTS, duration=3600.0)
    assert (env.unwrapped.view.visit_count >= 2).all()
    assert summary["vertices_not_revisited"] == 0
    print(f"\ncumberland CGG 8 robots 3600 s seed 0: avg_idleness {summary['avg_idleness']:.2f} s")


# -- the reference's route (baselines.cgg_reference) --------------------------------------------


def test_reference_route_on_cumberland_is_the_reference_route():
    """The ported cyclic() gives the reference's cumberland route (docs/baselines.md) entry for entry: 145 entries,
    807.0 m, the out-and-back of a leaf path with detours; the policy uses it by default."""
    g = _cumberland()
    plan = reference_plan(g)
    assert plan.route == REFERENCE_ROUTE
    assert len(plan.route) == 145
    assert route_cost(g, plan.route) == pytest.approx(807.0, abs=1e-6)
    assert plan.kind == "path" and plan.source == "reference"
    assert plan.route == plan.route[::-1]
    pol = CyclicGenericGraph()
    env = patrol_env.make(g, n_robots=8, start_vertices=list(CUMBERLAND_STARTS))
    env.reset(seed=0)
    pol.reset(env, seed=0)
    assert pol.plan.route == REFERENCE_ROUTE
    # robot 0 starts at vertex 30: the reference's shift_cyclic_path starts at its first
    # occurrence (index 69) and the first goal is the entry after it
    assert pol.start_index(0) == REFERENCE_ROUTE.index(30) == 69
    assert pol.decide(0) == REFERENCE_ROUTE[70] == 29


def test_reference_route_hand_cases():
    """Hand-traced on small graphs (file order = id order here).  Ring 0-1-2-3: UHC from 0 with
    srand(1000) takes neighbour rand() % 2 of (1, 3): 766020790 % 2 = 0 -> 1, then 2, 3 (one
    choice each); 3 neighbours 0, so the route is the Hamiltonian cycle 0 1 2 3 0.  Corridor
    0-1-2: the walks from 0 and from 2 have one choice per step and reach every vertex (paths,
    not cycles); from 1 the first draw 766020790 % 2 = 0 picks 0 and the walk is stuck.  The
    last path found, 2 1 0, goes out and back: 2 1 0 1 2."""
    ring = _ring(4)
    plan = reference_plan(ring)
    assert plan.route == [0, 1, 2, 3, 0] and plan.kind == "hamiltonian_cycle"
    plan = reference_plan(_corridor(3))
    assert plan.route == [2, 1, 0, 1, 2] and plan.kind == "hamiltonian_path"


def test_reference_route_skips_edges_on_a_hamiltonian_graph():
    """The reference stops at a Hamiltonian cycle, which on a ring with a chord leaves the chord
    out: the route covers every vertex, not every edge (validate_route(edges=False)).  By hand:
    from 0 (neighbours 1 2 3) 766020790 % 3 = 1 -> 2, then 1182770779 % 2 = 1 -> 3, stuck;
    from 1 (neighbours 0 2) 766020790 % 2 = 0 -> 0, then (2 3)[1] = 3, then 2, next to 1."""
    g = _graph([(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (3, 0, 1.0), (0, 2, 1.0)])
    plan = reference_plan(g)
    assert plan.kind == "hamiltonian_cycle" and plan.route == [1, 0, 3, 2, 1]
    validate_route(g, plan.route, edges=False)
    with pytest.raises(ValueError, match="misses edges"):
        validate_route(g, plan.route)


@pytest.mark.filterwarnings("ignore::patrol_env.maps.MapWarning")
@pytest.mark.parametrize("path", GRAPH_FILES, ids=lambda p: p.stem)
def test_reference_route_is_defined_and_valid_on_every_patrolling_sim_map(path):
    """On every patrolling_sim map the reference's route is defined, closed and on graph edges;
    it covers every edge unless it is a Hamiltonian cycle or path."""
    g = load_graph(path)
    plan = reference_plan(g)
    validate_route(g, plan.route, edges=not plan.kind.startswith("hamiltonian"))


def test_cgg_falls_back_to_the_search_where_the_reference_is_undefined(monkeypatch):
    """Where the reference's route is undefined the policy uses the search (plan.source)."""
    import baselines.cgg_reference as ref

    def undefined(graph):
        raise ref.ReferenceRouteUndefined("no route")

    monkeypatch.setattr("baselines.cyclic._reference_plan", undefined)
    g = _ring(6)
    env = patrol_env.make(g, n_robots=2)
    env.reset(seed=0)
    pol = CyclicGenericGraph()
    pol.reset(env, seed=0)
    assert pol.plan.source == "search"
    validate_route(g, pol.plan.route)
    with pytest.raises(ValueError, match="route="):
        CyclicGenericGraph(route="spec").reset(env, seed=0)
