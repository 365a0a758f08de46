"""Tests for baselines.conscientious: CR, HCR and HPCC pinned on hand-made graphs (docs/baselines.md).

Hand-computed times use the default motion model: travel over L >= 2 m takes L + 2 s, every goal
adds the 0.2 s decision delay, a reversal costs pi s of turning and a straight pass none.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

import baselines
import patrol_env
from baselines.conscientious import (
    ConscientiousReactive,
    HeuristicConscientiousReactive,
    HeuristicPathfinderCC,
)
from tests.helpers import patrolling_sim_map

CUMBERLAND = patrolling_sim_map("cumberland")
FAMILY = sorted(
    k for k, v in baselines.ALGORITHMS.items() if v.startswith("baselines.conscientious:")
)
PI = math.pi


def graph(pos: dict[int, tuple[float, float]], edges: list[tuple]) -> nx.Graph:
    """A networkx graph with ``pos`` in metres; an edge (u, v, L) gets length L."""
    G = nx.Graph()
    for v, p in pos.items():
        G.add_node(v, pos=p)
    for e in edges:
        if len(e) == 3:
            G.add_edge(e[0], e[1], length=e[2])
        else:
            G.add_edge(*e)
    return G


def decisions(env, policy, seed: int = 0) -> list[tuple[float, int, int, int]]:
    """Run an episode; every decision as (time, robot, vertex, chosen goal)."""
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed=seed)
    out = []
    while env.agents:
        acts = policy.act(obs, infos)
        for a, info in infos.items():
            if info["decision"]:
                out.append(
                    (env.unwrapped.view.time, int(a.rsplit("_", 1)[1]), info["vertex"], acts[a])
                )
        obs, _, _, _, infos = env.step(acts)
    return out


def star(lengths: list[float], duration: float = 5.0, **kw):
    """Centre 0 with one leaf per length (leaf k + 1 in direction k * 90 degrees), robot at 0."""
    pos = {0: (0.0, 0.0)}
    for k, L in enumerate(lengths):
        a = k * PI / 2
        pos[k + 1] = (L * math.cos(a), L * math.sin(a))
    G = graph(pos, [(0, k + 1) for k in range(len(lengths))])
    return patrol_env.make(
        G,
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=[0],
        interference_mode="none",
        duration=duration,
        **kw,
    )


# ---- registry and parameters ----------------------------------------------------------------
@pytest.mark.parametrize("name", FAMILY)
def test_registered_class_has_its_name(name):
    """Each registry entry of this module builds a policy whose ``name`` is its registry key."""
    assert baselines.make(name).name == name


def test_registry_maps_to_the_three_classes():
    """The registry resolves CR, HCR and HPCC to this module's classes."""
    assert baselines.policy_class("CR") is ConscientiousReactive
    assert baselines.policy_class("HCR") is HeuristicConscientiousReactive
    assert baselines.policy_class("HPCC") is HeuristicPathfinderCC


@pytest.mark.parametrize(
    "bad", [{"tie_break": "first"}, {"start_last_visit": -1.0}, {"tie_rtol": math.nan}]
)
def test_bad_parameter_values_raise(bad):
    """An out-of-range parameter value raises ValueError naming it."""
    with pytest.raises(ValueError, match=next(iter(bad))):
        baselines.make("CR", **bad)


# ---- CR -------------------------------------------------------------------------------------
def test_cr_goes_to_neighbour_stalest_by_its_own_visits():
    """CR at vertex 2 picks 1 (never visited by itself) though robot 1 just visited it.

    Path 0 -(20)- 1 -(10)- 2 -(10)- 3 -(10)- 4; robot 0 starts at 4, robot 1 at 0.  Robot 1
    reaches 1 at 22.2 s; robot 0 reaches 3 at 12.2 s and 2 at 24.4 s.  Then robot 0's own
    idleness is I(1) = 24.4 > I(3) = 12.2, while the shared idleness is 2.2 at 1 and 12.2 at 3.
    """
    G = graph(
        {0: (-20.0, 0.0), 1: (0.0, 0.0), 2: (10.0, 0.0), 3: (20.0, 0.0), 4: (30.0, 0.0)},
        [(0, 1), (1, 2), (2, 3), (3, 4)],
    )
    env = patrol_env.make(
        G,
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=2,
        start_vertices=[4, 0],
        interference_mode="none",
        duration=30.0,
    )
    policy = baselines.make("CR")
    obs, infos = env.reset(seed=0)
    policy.reset(env, seed=0)
    view = env.unwrapped.view
    while not (infos["robot_0"]["decision"] and infos["robot_0"]["vertex"] == 2):
        obs, _, _, _, infos = env.step(policy.act(obs, infos))
    assert view.time == pytest.approx(24.4)
    assert (pytest.approx(22.2), 1, 1) in view.visit_log
    shared = view.idleness()
    assert shared[1] == pytest.approx(2.2) and shared[3] == pytest.approx(12.2)
    assert policy.act(obs, infos)["robot_0"] == 1


def test_cr_ties_are_random_but_reproducible():
    """At t = 0 all four leaves tie: the choice varies with the seed and repeats for a seed."""
    env = star([5.0, 5.0, 5.0, 5.0])
    first = {s: decisions(env, baselines.make("CR"), seed=s)[0][3] for s in range(12)}
    again = {s: decisions(env, baselines.make("CR"), seed=s)[0][3] for s in range(12)}
    assert first == again
    assert len(set(first.values())) > 1
    assert set(first.values()) <= {1, 2, 3, 4}


def test_cr_lowest_tie_break_takes_the_lowest_id():
    """With tie_break='lowest' the t = 0 tie goes to the lowest-id leaf for every seed."""
    env = star([5.0, 5.0, 5.0, 5.0])
    assert {
        decisions(env, baselines.make("CR", tie_break="lowest"), seed=s)[0][3] for s in range(5)
    } == {1}


def test_cr_prefers_unvisited_neighbour_over_its_start_vertex():
    """The start vertex's own last visit of 0.1 s makes CR at vertex 1 always go on to 2."""
    G = graph({0: (0.0, 0.0), 1: (5.0, 0.0), 2: (10.0, 0.0)}, [(0, 1), (1, 2)])
    env = patrol_env.make(
        G,
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=[0],
        interference_mode="none",
        duration=8.0,
    )
    goals = {decisions(env, baselines.make("CR"), seed=s)[1][3] for s in range(8)}
    assert goals == {2}
    no_offset = {
        decisions(env, baselines.make("CR", start_last_visit=0.0), seed=s)[1][3] for s in range(8)
    }
    assert no_offset == {0, 2}


# ---- HCR ------------------------------------------------------------------------------------
def test_hcr_first_move_is_to_the_nearest_neighbour():
    """At t = 0 (I = 0 everywhere) HCR takes the nearest leaf, whatever the seed."""
    env = star([5.0, 3.0, 8.0, 4.0])
    assert {decisions(env, baselines.make("HCR"), seed=s)[0][3] for s in range(5)} == {2}


def test_hcr_trades_distance_against_idleness():
    """Star with leaves 1..4 at 2, 4, 6, 12 m (E, N, W, S): HCR's choices at the centre are 1, 2, 1.

    t1 = 8.4 + pi (back from leaf 1, visited at 4.2): scores 1: 10/12 + (4.2+pi)/t1 = 1.469,
    2: 8/12 + 1 = 1.667, 3: 6/12 + 1 = 1.5, 4: 1 -> leaf 2 (not the nearest, the closest of the
    stalest).  Leaf 2 is reached at 14.6 + 1.5 pi (a pi/2 turn at the centre) and the centre again
    at t2 = 20.8 + 2.5 pi: 1: 10/12 + (16.6+2.5pi)/t2 = 1.687, 2: 8/12 + (6.2+pi)/t2 = 0.993,
    3: 1.5, 4: 1 -> leaf 1, though leaves 3 and 4 are staler.
    """
    env = star([2.0, 4.0, 6.0, 12.0], duration=30.0)
    policy = baselines.make("HCR")
    at_centre = [d for d in decisions(env, policy, seed=0) if d[2] == 0]
    t1, t2 = 8.4 + PI, 20.8 + 2.5 * PI
    assert [d[3] for d in at_centre[:3]] == [1, 2, 1]
    assert [d[0] for d in at_centre[:3]] == pytest.approx([0.0, t1, t2])
    idle1 = np.array([t1 - 4.2, t1, t1, t1])  # own idleness of leaves 1..4 at t1
    idle2 = np.array([t2 - 4.2, t2 - (14.6 + 1.5 * PI), t2, t2])
    hand1 = [10 / 12 + (4.2 + PI) / t1, 8 / 12 + 1, 6 / 12 + 1, 0 + 1]
    hand2 = [10 / 12 + (16.6 + 2.5 * PI) / t2, 8 / 12 + (6.2 + PI) / t2, 6 / 12 + 1, 0 + 1]
    assert policy.scores(0, idle1) == pytest.approx(hand1)
    assert policy.scores(0, idle2) == pytest.approx(hand2)
    assert hand1 == pytest.approx([1.469432, 5 / 3, 1.5, 1.0], abs=1e-6)
    assert hand2 == pytest.approx([1.686757, 0.992680, 1.5, 1.0], abs=1e-6)


# ---- HPCC -----------------------------------------------------------------------------------
def hpcc_graph() -> nx.Graph:
    """S=0 -(4)- F=1 -(2)- X=2 on a line; F -(2.5)- G=3 -(1)- U=4 -(5, curved)- X."""
    return graph(
        {0: (-4.0, 0.0), 1: (0.0, 0.0), 2: (2.0, 0.0), 3: (0.0, 2.5), 4: (1.0, 2.5)},
        [(0, 1), (1, 2), (1, 3), (3, 4), (2, 4, 5.0)],
    )


def test_hpcc_goal_and_path_match_the_hand_computation():
    """At X (t = 10.4) HPCC's goal is the non-neighbour G and its path detours via the stale U.

    Robot starts at S, goes to F (arrives 6.2) and X (10.4).  At X: I = (S 10.3, F 4.2, X 0,
    G 10.4, U 10.4), D = (6, 2, 0, 4.5, 5), Dmax = 6, Imax = 10.4; scores S 0 + 10.3/10.4,
    F 4/6 + 4.2/10.4, G 1.5/6 + 1, U 1/6 + 1 -> G.  Arc weights (cmin 1, cmax 5): via F
    (10.4-4.2)/10.4 + 0.25 + 0 + 0.375 = 1.221, via U 0 + 1 + 0 + 0 = 1.0 -> X, U, G although
    X, F, G is the cost-shortest path (4.5 m against 6 m).
    """
    env = patrol_env.make(
        hpcc_graph(),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=[0],
        interference_mode="none",
        duration=30.0,
    )
    policy = baselines.make("HPCC")
    obs, infos = env.reset(seed=0)
    policy.reset(env, seed=0)
    view = env.unwrapped.view
    seen = []
    while not (infos["robot_0"]["decision"] and infos["robot_0"]["vertex"] == 2):
        acts = policy.act(obs, infos)
        seen.append((view.time, acts["robot_0"]))
        obs, _, _, _, infos = env.step(acts)
    assert seen == [(0.0, 1), (pytest.approx(6.2), 2)]
    assert view.time == pytest.approx(10.4)
    idle = policy.own_idleness(0)
    assert idle == pytest.approx([10.3, 4.2, 0.0, 10.4, 10.4])
    hand = [10.3 / 10.4, 4 / 6 + 4.2 / 10.4, 0.0, 1.5 / 6 + 1, 1 / 6 + 1]
    assert policy.goal_scores(2, idle) == pytest.approx(hand)
    assert policy.plan_path(2, 3, idle) == [2, 4, 3]
    assert env.unwrapped.graph.path(2, 3) == [2, 1, 3]
    assert policy.plan_path(2, 3, np.full(5, 10.4)) == [2, 1, 3]  # equal idleness: by cost
    assert policy.act(obs, infos)["robot_0"] == 4


def test_hpcc_stops_and_visits_every_vertex_of_its_path():
    """After planning X, U, G the robot stops at U (a visit, no re-plan) and then at G."""
    env = patrol_env.make(
        hpcc_graph(),
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=[0],
        interference_mode="none",
        duration=30.0,
    )
    policy = baselines.make("HPCC")
    log = decisions(env, policy, seed=0)
    assert [d[2:] for d in log[:4]] == [(0, 1), (1, 2), (2, 4), (4, 3)]
    assert log[4][2] == 3
    view = env.unwrapped.view
    visits = [(v, t) for t, r, v in view.visit_log]
    assert [v for v, _ in visits[:5]] == [0, 1, 2, 4, 3]
    t_x = visits[2][1]
    assert t_x == pytest.approx(10.4)
    assert all(t > t_x for _, t in visits[3:5])
    # plans at S, F, X and G; none at U (the path was not used up there)
    policy2 = baselines.make("HPCC")
    plans_after = []
    obs, infos = env.reset(seed=0)
    policy2.reset(env, seed=0)
    for _ in range(5):
        obs, _, _, _, infos = env.step(policy2.act(obs, infos))
        plans_after.append(policy2.plans[0])
    assert plans_after == [1, 2, 3, 3, 4]


class RecordingHPCC(HeuristicPathfinderCC):
    """HPCC that keeps every planned path per robot."""

    def on_reset(self) -> None:
        super().on_reset()
        self.paths: list[list[list[int]]] = [[] for _ in range(self.n)]
        self._last: list[int] = []

    def plan_path(self, cur, goal, idleness):
        self._last = super().plan_path(cur, goal, idleness)
        return self._last

    def decide(self, i):
        k = self.plans[i]
        g = super().decide(i)
        if self.plans[i] > k:
            self.paths[i].append(self._last)
        return g


def test_hpcc_visit_sequence_is_the_concatenation_of_its_plans():
    """On the office map every robot's visits are exactly its planned paths, one after another."""
    env = patrol_env.make(
        "office", start_jitter=0.0, decision_delay=0.2, n_robots=4, duration=400.0
    )
    policy = RecordingHPCC()
    patrol_env.rollout(env, policy, seed=3)
    view = env.unwrapped.view
    g = env.unwrapped.graph
    for i in range(4):
        paths = policy.paths[i]
        assert len(paths) > 3
        assert paths[0][0] == view.start_vertex[i]
        for a, b in zip(paths, paths[1:]):
            assert b[0] == a[-1]  # re-planned exactly where the previous path ended
        flat = [v for p in paths for v in p[1:]]
        assert all(g.cost[u, v] < np.inf for u, v in zip([paths[0][0]] + flat, flat))
        visits = [v for t, r, v in view.visit_log if r == i][1:]
        assert flat[: len(visits)] == visits
        assert 1 <= len(flat) - len(visits) <= len(paths[-1]) - 1


def test_hpcc_distance_of_a_neighbour_is_its_edge_cost():
    """D uses the direct edge cost for a neighbour even when a detour is shorter.

    Triangle 0 -(10, curved)- 1, 0 -(3)- 2 -(3)- 1: from 0, D = (0, 10, 3), Dmax = 10, so with
    I = 0 the scores are (0, 0, 0.7) (a shortest-path D = (0, 6, 3) would give (0, 0, 0.5)).
    """
    G = graph(
        {0: (0.0, 0.0), 1: (4.0, 0.0), 2: (2.0, 2.0)}, [(0, 1, 10.0), (0, 2, 3.0), (1, 2, 3.0)]
    )
    env = patrol_env.make(
        G,
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=[0],
        interference_mode="none",
    )
    env.reset(seed=0)
    policy = baselines.make("HPCC")
    policy.reset(env, seed=0)
    assert policy.goal_scores(0, np.zeros(3)) == pytest.approx([0.0, 0.0, 0.7])
    assert policy.goal_scores(0, np.array([0.0, 8.0, 4.0])) == pytest.approx([0.0, 1.0, 1.2])


def test_hpcc_dijkstra_ties_go_to_the_lowest_index_first():
    """On a diamond with equal arc weights the path goes through 1 (expanded before 2)."""
    G = graph(
        {0: (0.0, 0.0), 1: (1.0, 1.0), 2: (1.0, -1.0), 3: (2.0, 0.0)},
        [(0, 1), (0, 2), (1, 3), (2, 3)],
    )
    env = patrol_env.make(
        G,
        start_jitter=0.0,
        decision_delay=0.2,
        n_robots=1,
        start_vertices=[0],
        interference_mode="none",
    )
    env.reset(seed=0)
    policy = baselines.make("HPCC")
    policy.reset(env, seed=0)
    assert policy.plan_path(0, 3, np.full(4, 5.0)) == [0, 1, 3]
    assert policy.plan_path(0, 3, np.array([5.0, 4.0, 5.0, 5.0])) == [0, 2, 3]


# ---- whole episodes -------------------------------------------------------------------------
@pytest.mark.parametrize("name", FAMILY)
def test_same_seed_gives_identical_summaries(name):
    """Two episodes with the same seed give identical summaries (wall time aside)."""
    env = patrol_env.make(
        "office", start_jitter=0.0, decision_delay=0.2, n_robots=4, duration=600.0, noise=0.1
    )
    a = patrol_env.rollout(env, baselines.make(name), seed=7)
    b = patrol_env.rollout(env, baselines.make(name), seed=7)
    a.pop("wall_time")
    b.pop("wall_time")
    assert a == b


@pytest.mark.parametrize("name", FAMILY)
def test_cumberland_episode_visits_every_vertex(name):
    """A 3600 s cumberland episode with 8 robots (default starts) visits every vertex."""
    env = patrol_env.make(str(CUMBERLAND), start_jitter=0.0, decision_delay=0.2, n_robots=8)
    assert env.unwrapped.view.start_vertex == (30, 0, 12, 22, 33, 4, 26, 6)
    out = patrol_env.rollout(env, baselines.make(name), seed=0)
    visited = {v for t, _, v in env.unwrapped.view.visit_log if t > 0}
    assert visited == set(range(40))
    assert None not in out["vertex_mean_interval"]
