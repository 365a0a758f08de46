"""GBS, SEBS and CBLS (docs/baselines.md): characteristic decisions on small hand-made graphs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import networkx as nx
import numpy as np
import pytest

import baselines
import patrol_env
from baselines.bayesian import (
    ConcurrentBayesianLearning,
    GreedyBayesian,
    StateExchangeBayesian,
    gbs_probability,
    resolve_gbs_constants,
    sebs_factor,
)
from patrol_env.maps import from_networkx
from tests.helpers import patrolling_sim_map


def graph(
    edges: dict[tuple[int, int], float], name: str = "hand", upm: float = 1.0, env: bool = False
):
    """A graph with the given edge lengths (metres); vertices on a circle (positions are cosmetic)."""
    G = nx.Graph(name=name, units_per_metre=upm)
    nodes = sorted({u for e in edges for u in e})
    for k in nodes:
        a = 2 * math.pi * k / len(nodes)
        G.add_node(k, pos=(50 * math.cos(a), 50 * math.sin(a)))
    for (u, v), L in edges.items():
        G.add_edge(u, v, length=L)
    return G if env else from_networkx(G, name=name)


class StubView:
    """A hand-set coordination view: ``last_visit`` and visit counts follow from ``visit_log``."""

    def __init__(self, g, vertex, goal=None, time=0.0, log=()):
        self.graph, self.n_robots, self.n_vertices = g, len(vertex), g.n_vertices
        self.vertex, self.goal = tuple(vertex), tuple(vertex if goal is None else goal)
        self.time, self.visit_log = float(time), tuple(log)
        self.world = patrol_env.PatrolConfig(
            fidelity="graph", interference_mode="pause", message_channel="global", message_delay=0.2
        ).world  # exact global table

    @property
    def last_visit(self):
        lv = np.zeros(self.n_vertices)
        for t, _, v in self.visit_log:
            lv[v] = t
        return lv

    def idleness(self):
        return self.time - self.last_visit

    @property
    def n_visits(self):
        return len(self.visit_log)

    def visit_log_since(self, k):
        return list(self.visit_log[k:])


def bind(policy, view, seed=0):
    """Reset ``policy`` on a stub env that exposes ``view``; return the policy."""
    env = SimpleNamespace(view=view, config=patrol_env.PatrolConfig(action_mode="neighbors"))
    env.unwrapped = env
    policy.reset(env, seed=seed)
    return policy


STAR3 = {(0, 1): 10.0, (0, 2): 40.0, (0, 3): 20.0}
# idleness at t = 100: I(1) = 30, I(2) = 100, I(3) = 70
STAR3_LOG = [(0.0, 0, 0), (70.0, 0, 1), (30.0, 0, 3)]


def star3_view():
    log = sorted(STAR3_LOG)
    return StubView(graph(STAR3), [0], time=100.0, log=log)


# -- GBS -----------------------------------------------------------------------------------------
def test_gbs_probability_formula():
    """P = G1 at g = 0, G1**(1 - g/G2) below G2, and 1 at or above G2."""
    p = gbs_probability([0.0, 50.0, 100.0, 250.0], 0.1, 100.0)
    np.testing.assert_allclose(p, [0.1, 0.1**0.5, 1.0, 1.0])


def test_gbs_prefers_idleness_per_unit_cost():
    """With g = I/c = 3, 2.5, 3.5 GBS takes vertex 3, not the stalest vertex 2."""
    pol = bind(GreedyBayesian(), star3_view())
    nb, p = pol.probabilities(0)
    assert nb == (1, 2, 3)
    np.testing.assert_allclose(p, [0.1**0.97, 0.1**0.975, 0.1**0.965])
    assert pol.decide(0) == 3


def test_gbs_edge_min_floors_the_cost():
    """edge_min = 50 makes every cost 50, so g = 0.6, 2, 1.4 and the stalest vertex 2 wins."""
    pol = bind(GreedyBayesian(edge_min=50.0), star3_view())
    np.testing.assert_allclose(pol.probabilities(0)[1], [0.1**0.994, 0.1**0.98, 0.1**0.986])
    assert pol.decide(0) == 2


def test_gbs_uses_native_cost_units():
    """Costs 1, 4, 2 m at 10 px/m are 10, 40, 20 px: edge_min = 15 px floors only the first."""
    g = graph({e: L / 10 for e, L in STAR3.items()}, upm=10.0)
    view = StubView(g, [0], time=100.0, log=sorted(STAR3_LOG))
    pol = bind(GreedyBayesian(edge_min=15.0), view)
    # g = 30/15, 100/40, 70/20 = 2, 2.5, 3.5 (in metres it would be 2, 6.67, 4.67 -> vertex 2)
    np.testing.assert_allclose(pol.probabilities(0)[1], [0.1**0.98, 0.1**0.975, 0.1**0.965])
    assert pol.decide(0) == 3


def test_gbs_cumberland_table_for_8_robots():
    """A map named cumberland with 8 robots uses G2 = 63.5 and edge_min = 50."""
    G = graph({(0, 1): 3.0, (0, 2): 3.0}, name="cumberland", env=True)
    env = patrol_env.make(G, n_robots=8, start_vertices=[0] * 8, interference_mode="none")
    env.reset(seed=0)
    pol = GreedyBayesian()
    pol.reset(env, seed=0)
    assert (pol.G2_used, pol.edge_min_used) == (63.5, 50.0)
    pol = GreedyBayesian(G2=70.0, edge_min=5.0)
    pol.reset(env, seed=0)
    assert (pol.G2_used, pol.edge_min_used) == (70.0, 5.0)


def test_gbs_other_maps_use_base_constants():
    """A map without a table gets G2 = 100 and edge_min = 1."""
    pol = bind(GreedyBayesian(), star3_view())
    assert (pol.G2_used, pol.edge_min_used) == (100.0, 1.0)


def test_gbs_missing_team_size_fallback():
    """A team size absent from the table gets base G2 ("default") or the nearest size's value."""
    tables = {
        "cumberland": {
            "edge_min": 50,
            "G2": {1: 152, 2: 100.4, 4: 80.74, 6: 77.0, 8: 63.5, 12: 63.5},
        }
    }

    def res(n, fb):
        return resolve_gbs_constants("cumberland", n, None, None, tables, 100.0, 1.0, fb)

    assert res(3, "default") == (100.0, 50.0)
    assert res(3, "nearest") == (100.4, 50.0)  # 2 and 4 are equally near: the smaller team
    assert res(5, "nearest") == (80.74, 50.0)
    assert res(20, "nearest") == (63.5, 50.0)
    with pytest.raises(ValueError, match="table_fallback"):
        res(3, "closest")


def test_gbs_map_tables_are_private_copies():
    """Editing one policy's map_tables leaves the class default untouched."""
    pol = GreedyBayesian()
    pol.map_tables["cumberland"]["G2"][8] = 1.0
    assert GreedyBayesian.defaults["map_tables"]["cumberland"]["G2"][8] == 63.5


# -- SEBS ----------------------------------------------------------------------------------------
def test_sebs_factor_formula():
    """2**(N-k) / (2**N - 1): 2/3 for N=2, k=1; 128/255 and 64/255 for N=8; 1 for k = 0."""
    assert sebs_factor(2, 1) == pytest.approx(2 / 3)
    assert sebs_factor(8, 1) == pytest.approx(128 / 255)
    assert sebs_factor(8, 2) == pytest.approx(64 / 255)
    assert sebs_factor(8, 0) == 1.0


def sebs_view(i1: float, i2: float):
    """Robot 0 at 0 (neighbours 1, 2 at 10 px); robot 1 at vertex 3 intends 1; I(1), I(2) given."""
    g = graph({(0, 1): 10.0, (0, 2): 10.0, (1, 3): 10.0})
    t = 1000.0
    log = sorted([(0.0, 0, 0), (0.0, 1, 3), (t - i1, 1, 1), (t - i2, 0, 2)])
    return StubView(g, [0, 3], goal=[0, 1], time=t, log=log)


def test_sebs_avoids_intended_neighbour_when_close():
    """I = 60 vs 50: P = 0.1**0.94 * 2/3 < 0.1**0.95, so SEBS takes 2 while GBS takes 1."""
    pol = bind(StateExchangeBayesian(), sebs_view(60.0, 50.0))
    np.testing.assert_allclose(pol.probabilities(0)[1], [0.1**0.94 * 2 / 3, 0.1**0.95])
    assert pol.decide(0) == 2
    assert bind(GreedyBayesian(), sebs_view(60.0, 50.0)).decide(0) == 1


def test_sebs_takes_intended_neighbour_when_gap_is_large():
    """I = 900 vs 10: P = 0.1**0.1 * 2/3 = 0.53 beats 0.1**0.99 = 0.10."""
    pol = bind(StateExchangeBayesian(), sebs_view(900.0, 10.0))
    np.testing.assert_allclose(pol.probabilities(0)[1], [0.1**0.1 * 2 / 3, 0.1**0.99])
    assert pol.decide(0) == 1


def test_sebs_ignores_cumberland_table():
    """SEBS uses G2 = 100 and edge_min = 1 even on a map named cumberland."""
    g = graph({(0, 1): 3.0, (0, 2): 3.0}, name="cumberland")
    pol = bind(StateExchangeBayesian(), StubView(g, [0] * 8))
    assert (pol.G2_used, pol.edge_min_used) == (100.0, 1.0)


@pytest.mark.parametrize("seed", range(4))
def test_sebs_team_splits_at_start(seed):
    """Two robots at the centre of a line at t = 0 (all P equal) leave in opposite directions."""
    G = graph({(0, 1): 5.0, (0, 2): 5.0}, env=True)
    env = patrol_env.make(G, n_robots=2, start_vertices=[0, 0], interference_mode="none")
    obs, infos = env.reset(seed=seed)
    pol = StateExchangeBayesian()
    pol.reset(env, seed=seed)
    acts = pol.act(obs, infos)
    assert {acts["robot_0"], acts["robot_1"]} == {1, 2}


# -- CBLS ----------------------------------------------------------------------------------------
# star 0 - {1, 2, 3} (leaves), one robot at 0, t = 100; n_v = 1, 2, 1, 0 so A(v) = t/(n_v + 1):
# A(1) = 100/3, A(2) = 50, A(3) = 100 -> prior = posterior = (2, 3, 6)/11
CBLS_LOG = [(0.0, 0, 0), (10.0, 0, 1), (40.0, 0, 1), (70.0, 0, 2)]


def cbls_view():
    return StubView(graph(STAR3), [0], time=100.0, log=CBLS_LOG)


def entropy2(*q: float) -> float:
    return -sum(x * math.log2(x) for x in q if x > 0)


def test_cbls_running_mean_from_visit_log():
    """n_v counts the start visit, a_v is the mean interval, A(v) = (a n + I)/(n + 1)."""
    pol = bind(ConcurrentBayesianLearning(), cbls_view())
    np.testing.assert_allclose(pol.n_visits, [1, 2, 1, 0])
    np.testing.assert_allclose(pol.mean_idleness, [0, 20, 70, 0])  # intervals (10, 30), (70)
    np.testing.assert_allclose(pol.expected_idleness(), [50, 100 / 3, 50, 100])


def test_cbls_posterior_and_choice():
    """Leaves take p = A: posterior (2, 3, 6)/11 and the choice is vertex 3."""
    pol = bind(ConcurrentBayesianLearning(), cbls_view())
    cand, post = pol.posterior(0)
    assert cand == (1, 2, 3)
    np.testing.assert_allclose(post, np.array([2, 3, 6]) / 11)
    assert pol.decide(0) == 3


def arrive_at_3(view):
    """Robot 0 reaches vertex 3 at t = 150: I over C = (110, 80, 0)."""
    view.vertex, view.goal, view.time = (3,), (3,), 150.0
    view.visit_log = view.visit_log + ((150.0, 0, 3),)


def test_cbls_learning_moves_arc_weights():
    """At the next arrival w(0->1) += delta (max I), w(0->3) -= delta (min I), delta = 1 - H."""
    view = cbls_view()
    pol = bind(ConcurrentBayesianLearning(), view)
    assert pol.decide(0) == 3
    arrive_at_3(view)
    assert pol.decide(0) == 0  # a leaf: |C| = 1
    delta = 1 - entropy2(2 / 11, 3 / 11, 6 / 11) / math.log2(3)
    assert delta == pytest.approx(0.094382, abs=1e-6)
    assert pol.arc_weight(0, 0, 1) == pytest.approx(1 + delta)
    assert pol.arc_weight(0, 0, 2) == 1.0
    assert pol.arc_weight(0, 0, 3) == pytest.approx(1 - delta)
    assert pol.learn_log == [(0, 0, pytest.approx(delta))]


def test_cbls_learning_min_wins_on_equal_idleness():
    """When every candidate has the same current I (all just visited) each arc gets -delta."""
    view = cbls_view()
    pol = bind(ConcurrentBayesianLearning(), view)
    pol.decide(0)
    arrive_at_3(view)
    view.visit_log = view.visit_log + ((150.0, 0, 1), (150.0, 0, 2))
    pol.decide(0)
    delta = 1 - entropy2(2 / 11, 3 / 11, 6 / 11) / math.log2(3)
    for v in (1, 2, 3):
        assert pol.arc_weight(0, 0, v) == pytest.approx(1 - delta)


def test_cbls_learning_clamps_weights():
    """With w in [0.95, 1.05] the +-0.094 steps stop at the bounds."""
    view = cbls_view()
    pol = bind(ConcurrentBayesianLearning(w_min=0.95, w_max=1.05), view)
    pol.decide(0)
    arrive_at_3(view)
    pol.decide(0)
    assert (pol.arc_weight(0, 0, 1), pol.arc_weight(0, 0, 3)) == (1.05, 0.95)


def test_cbls_single_candidate_taken_without_learning():
    """When other robots intend 3 and 2 the only free neighbour, 1, is taken and nothing is learnt."""
    view = StubView(graph(STAR3), [0, 0, 0], goal=[0, 3, 2], time=100.0, log=CBLS_LOG)
    pol = bind(ConcurrentBayesianLearning(), view)
    assert pol.decide(0) == 1
    view.vertex, view.goal, view.time = (1, 0, 0), (1, 3, 2), 120.0
    view.visit_log = view.visit_log + ((120.0, 0, 1),)
    pol.decide(0)
    assert pol.learn_log == []
    assert pol.arc_weight(0, 0, 1) == 1.0


def test_cbls_candidates_exclude_intended_neighbours():
    """Robot 1 intends 3 (the best A): robot 0 chooses between 1 and 2, posterior (2, 3)/5."""
    view = StubView(graph(STAR3), [0, 0], goal=[0, 3], time=100.0, log=CBLS_LOG)
    pol = bind(ConcurrentBayesianLearning(), view)
    cand, post = pol.posterior(0)
    assert cand == (1, 2)
    np.testing.assert_allclose(post, [0.4, 0.6])
    assert pol.decide(0) == 2


def test_cbls_all_intended_keeps_all_neighbours():
    """With every neighbour intended by others the candidates are all neighbours."""
    view = StubView(graph(STAR3), [0, 0, 0, 0], goal=[0, 1, 2, 3], time=100.0, log=CBLS_LOG)
    pol = bind(ConcurrentBayesianLearning(), view)
    assert pol.posterior(0)[0] == (1, 2, 3)


def test_cbls_prior_mixes_best_free_neighbour():
    """On 3-1-0-2, p(1) = 0.75 A(1) + 0.25 max(A(0), A(3)); an intended 3 drops out of the max."""
    g = graph({(0, 1): 10.0, (0, 2): 10.0, (1, 3): 10.0})
    # t = 60; n = 3, 2, 0, 1 -> A = 15, 20, 60, 30
    log = [(0.0, 0, 0), (5.0, 0, 1), (10.0, 0, 0), (15.0, 0, 1), (20.0, 0, 0), (30.0, 0, 3)]
    pol = bind(ConcurrentBayesianLearning(), StubView(g, [0], time=60.0, log=log))
    np.testing.assert_allclose(pol.expected_idleness(), [15, 20, 60, 30])
    np.testing.assert_allclose(pol.posterior(0)[1], [22.5 / 82.5, 60 / 82.5])
    pol = bind(ConcurrentBayesianLearning(), StubView(g, [0, 1], goal=[0, 3], time=60.0, log=log))
    np.testing.assert_allclose(pol.posterior(0)[1], [18.75 / 78.75, 60 / 78.75])


@pytest.mark.parametrize("seed", range(3))
def test_cbls_start_ties_go_to_the_cheapest_edge(seed):
    """At t = 0 the prior is uniform (A = 0) and the posterior tie goes to the shortest edge (1)."""
    pol = bind(
        ConcurrentBayesianLearning(), StubView(graph(STAR3), [0], log=[(0.0, 0, 0)]), seed=seed
    )
    np.testing.assert_allclose(pol.posterior(0)[1], [1 / 3] * 3)
    assert pol.decide(0) == 1


# -- whole episodes ------------------------------------------------------------------------------
ALGOS = ["GBS", "SEBS", "CBLS"]


@pytest.mark.parametrize("name", ALGOS)
def test_registry_builds_bayesian_policies(name):
    """baselines.make builds each algorithm with its registered name."""
    assert baselines.make(name).name == name


@pytest.mark.parametrize("name", ALGOS)
def test_same_seed_same_episode(name):
    """Two runs with the same seed give identical visit logs and summaries."""
    runs = []
    for _ in range(2):
        env = patrol_env.make("office", n_robots=4, duration=600.0)
        summ = patrol_env.rollout(env, baselines.make(name), seed=7)
        summ.pop("wall_time")
        runs.append((env.unwrapped.view.visit_log, summ))
    assert runs[0] == runs[1]


@pytest.fixture(scope="module")
def cumberland_runs():
    path = patrolling_sim_map("cumberland")
    out = {}
    for name in ALGOS:
        env = patrol_env.make(str(path), n_robots=8, duration=3600.0)
        pol = baselines.make(name)
        out[name] = (patrol_env.rollout(env, pol, seed=0), env, pol)
    return out


@pytest.mark.parametrize("name", ALGOS)
def test_cumberland_episode_visits_every_vertex(name, cumberland_runs):
    """A 3600 s cumberland episode with 8 robots visits every vertex at least twice."""
    _, env, _ = cumberland_runs[name]
    assert env.unwrapped.view.visit_count.min() >= 2


def test_cbls_weights_stay_clamped_on_cumberland(cumberland_runs):
    """Every learnt arc weight of a whole cumberland episode lies in [0.5, 2.0]."""
    _, _, pol = cumberland_runs["CBLS"]
    w = [
        pol.arc_weight(i, u, v) for i in range(8) for u in range(40) for v in pol.graph.neighbors[u]
    ]
    assert len(pol.learn_log) > 100
    assert 0.5 <= min(w) and max(w) <= 2.0
    assert any(x != 1.0 for x in w)


def test_cbls_weights_stay_clamped_on_builtin_office():
    """Every learnt arc weight of a 3600 s office episode (tight clamp 0.9..1.1) stays in bounds."""
    env = patrol_env.make("office", n_robots=4, duration=3600.0)
    pol = ConcurrentBayesianLearning(w_min=0.9, w_max=1.1)
    patrol_env.rollout(env, pol, seed=1)
    w = [
        pol.arc_weight(i, u, v)
        for i in range(4)
        for u in range(pol.m)
        for v in pol.graph.neighbors[u]
    ]
    assert 0.9 <= min(w) and max(w) <= 1.1
    assert min(w) == 0.9 or max(w) == 1.1  # the clamp was actually reached


# -- the reference's details (docs/baselines.md, As the reference code runs them) -------------
def two_robot_env(edges, starts):
    env = patrol_env.make(
        graph(edges, env=True),
        n_robots=len(starts),
        start_vertices=list(starts),
        interference_mode="none",
    )
    obs, infos = env.reset(seed=0)
    return env, obs, infos


@pytest.mark.parametrize("cls", [StateExchangeBayesian, ConcurrentBayesianLearning])
def test_undecided_robots_announce_nothing_at_start(cls):
    """At t = 0 robot 1 (standing at 1) has announced nothing, so robot 0 sees no intention on
    1; once robot 0 has decided in the same call, robot 1 sees robot 0's goal."""
    env, obs, infos = two_robot_env({(0, 1): 10.0, (0, 2): 10.0, (1, 3): 10.0}, [0, 1])
    pol = cls()
    pol.reset(env, seed=0)
    assert pol._others_intend(0) == [] and pol._others_intend(1) == []
    if cls is StateExchangeBayesian:
        p = pol.probabilities(0)[1]
        assert p[0] == p[1]  # no SEBS factor on vertex 1 (it was 2/3 when starts counted)
    pol._chosen = {0: 2}
    assert pol._others_intend(1) == [2]
    acts = pol.act(obs, infos)
    assert pol._others_intend(0) == [acts["robot_1"]]


def test_cbls_counts_only_its_own_start_until_the_others_announce():
    """At t = 0 robot i's visit counts hold only its own start (and the starts of robots that
    have already decided); after the first decisions every start counts once."""
    env, obs, infos = two_robot_env(STAR3, [0, 1])
    pol = ConcurrentBayesianLearning()
    pol.reset(env, seed=0)
    assert pol.visit_counts(0).tolist() == [1, 0, 0, 0]
    assert pol.visit_counts(1).tolist() == [0, 1, 0, 0]
    assert pol.visit_counts().tolist() == [1, 1, 0, 0]  # every registered visit
    pol._chosen = {0: 3}
    assert pol.visit_counts(1).tolist() == [1, 1, 0, 0]
    pol.act(obs, infos)
    assert pol.visit_counts(0).tolist() == [1, 1, 0, 0]


def test_cbls_all_intended_drops_the_lookahead():
    """On 3-1-0-2 with both neighbours of 0 intended by others, p(v) = A(v): (20, 60) / 80
    (with the look-ahead it would be (0.75 * 20 + 0.25 * 30, 60) / 82.5)."""
    g = graph({(0, 1): 10.0, (0, 2): 10.0, (1, 3): 10.0})
    log = [(0.0, 0, 0), (5.0, 0, 1), (10.0, 0, 0), (15.0, 0, 1), (20.0, 0, 0), (30.0, 0, 3)]
    view = StubView(g, [0, 3, 3], goal=[0, 1, 2], time=60.0, log=log)
    pol = bind(ConcurrentBayesianLearning(), view)
    cand, post = pol.posterior(0)
    assert cand == (1, 2)
    np.testing.assert_allclose(post, [0.25, 0.75])


def test_cbls_ties_go_to_the_last_cheapest_in_file_order(tmp_path):
    """Vertex 0 lists its neighbours as 3 (10 px), 1 (10 px), 2 (20 px): at t = 0 the posterior
    is uniform and the tie goes to the last of the cheapest in that order, vertex 1 (id order
    would give 3)."""
    blocks = {
        0: (50, 50, [(3, 10), (1, 10), (2, 20)]),
        1: (60, 50, [(0, 10)]),
        2: (50, 70, [(0, 20)]),
        3: (40, 50, [(0, 10)]),
    }
    lines = ["4", "100", "100", "1.0", "0", "0", ""]
    for v, (x, y, nbrs) in blocks.items():
        lines += [str(v), str(x), str(y), str(len(nbrs))]
        for w, c in nbrs:
            lines += [str(w), "N", str(c)]
        lines.append("")
    path = tmp_path / "tie.graph"
    path.write_text("\n".join(lines) + "\n")
    env = patrol_env.make(str(path), n_robots=1, start_vertices=[0], interference_mode="none")
    obs, infos = env.reset(seed=0)
    pol = ConcurrentBayesianLearning()
    pol.reset(env, seed=0)
    assert pol.posterior(0)[0] == (3, 1, 2)
    assert pol.act(obs, infos) == {"robot_0": 1}
