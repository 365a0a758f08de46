"""DTAG and DTAP (docs/baselines.md): DTAG's characteristic decisions on small hand-made graphs, both on
cumberland (DTAP's own decisions: tests/test_auction.py)."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

import baselines
import patrol_env
from baselines.auction import DynamicTaskAssignmentAuction
from baselines.task_assignment import DynamicTaskAssignmentGreedy
from tests.helpers import line_graph, patrolling_sim_map


def hand_graph(pos: dict[int, tuple[float, float]], edges: dict[tuple[int, int], float]):
    """A networkx graph with vertex positions and edge lengths in metres."""
    G = nx.Graph()
    for v, p in pos.items():
        G.add_node(v, pos=p)
    for (u, v), L in edges.items():
        G.add_edge(u, v, length=L)
    return G


def line(xs: list[float]):
    """Vertices 0..k on the x axis at ``xs``, consecutive ones joined by straight edges."""
    return hand_graph(
        {k: (x, 0.0) for k, x in enumerate(xs)},
        {(k, k + 1): xs[k + 1] - xs[k] for k in range(len(xs) - 1)},
    )


def grid(a: int, b: int, s: float = 5.0):
    """An a x b grid of spacing s metres; vertex x*b + y at (s x, s y)."""
    G = nx.Graph()
    for x in range(a):
        for y in range(b):
            G.add_node(x * b + y, pos=(s * x, s * y))
            if x > 0:
                G.add_edge((x - 1) * b + y, x * b + y, length=s)
            if y > 0:
                G.add_edge(x * b + y - 1, x * b + y, length=s)
    return G


def start(G, starts, policy, **options):
    """Build the env (action_mode="any", no interference), reset env and policy at seed 0."""
    env = patrol_env.make(
        G,
        n_robots=len(starts),
        start_vertices=tuple(starts),
        action_mode="any",
        interference_mode="none",
        **{"start_jitter": 0.0, **options},
    )
    obs, infos = env.reset(seed=0)
    policy.reset(env, seed=0)
    return env, obs, infos


# ---- registry ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, cls", [("DTAG", DynamicTaskAssignmentGreedy), ("DTAP", DynamicTaskAssignmentAuction)]
)
def test_registry_and_action_mode(name, cls):
    """The registry builds the class, and an env with neighbour-only actions is refused."""
    pol = baselines.make(name)
    assert type(pol) is cls and pol.name == name and pol.action_mode == "any"
    env = patrol_env.make(line([0.0, 4.0, 8.0]), n_robots=1, start_vertices=(0,))
    with pytest.raises(ValueError, match="action_mode='any'"):
        pol.reset(env, seed=0)


# ---- DTAG ----------------------------------------------------------------------------------
# T graph: 0 (0,0); 1 (4,0) and 2 (0,4) at 4 m from 0; 3 (8,0) behind 1 by a 6 m curved edge.
# pathcost from 0: 4, 4, 10; |v - start| (start 0): 4, 4, 8.  U = G - 0.75 cost - 5 |v - start|:
# U1 = G1 - 23, U2 = G2 - 23, U3 = G3 - 47.5.
T_GRAPH = hand_graph(
    {0: (0, 0), 1: (4, 0), 2: (0, 4), 3: (8, 0)}, {(0, 1): 4.0, (0, 2): 4.0, (1, 3): 6.0}
)


@pytest.mark.parametrize(
    "table, goal",
    [
        (None, 1),  # all 100: U = 77, 77, 52.5 -> tie between 1 and 2, lowest id
        ([0, 10, 20, 60], 3),  # U = -13, -3, 12.5
        ([0, 30, 30, 50], 1),  # U = 7, 7, 2.5 -> tie, lowest id
        ([0, 30, 31, 50], 2),  # U = 7, 8, 2.5
    ],
)
def test_dtag_utility_argmax(table, goal):
    """DTAG goes to the hand-computed argmax of U (path cost, start distance), ties lowest id."""
    pol = DynamicTaskAssignmentGreedy()
    env, obs, infos = start(T_GRAPH, [0], pol)
    if table is not None:
        pol.tables[0].g[:] = table
    assert pol.act(obs, infos) == {"robot_0": goal}


# Line 0 (x=0) - 1 (4) - 2 (8) - 3 (14); robots at 0 and 2, both deciding at t = 0.
LINE4 = line([0.0, 4.0, 8.0, 14.0])


def test_dtag_broadcast_steers_the_next_robot_away():
    """Robot 1 would take robot 0's announced vertex 1 (U 77 > 65.5) but the zeroed G sends it to 3."""
    pol = DynamicTaskAssignmentGreedy()
    env, obs, infos = start(LINE4, [0, 2], pol)
    # robot 0: U(1) = 100 - 3 - 20 = 77, U(2) = 54, U(3) = 19.5 -> 1; broadcasts G(0) = G(1) = 0
    # robot 1 (start 2): U(1) = 0 - 3 - 20 = -23, U(3) = 100 - 4.5 - 30 = 65.5 -> 3
    assert pol.act(obs, infos) == {"robot_0": 1, "robot_1": 3}
    assert pol.tables[1].g.tolist() == [0.0, 0.0, 0.0, 100.0]
    assert pol.redecisions == 0


def test_dtag_tables_age_and_merge_by_min():
    """At robot 0's arrival (t = 6.2) robot 1's aged table [6.2, 6.2, 6.2, 106.2] meets
    robot 0's message [0, 0, 6.2, 6.2] and keeps the element-wise min."""
    pol = DynamicTaskAssignmentGreedy()
    env, obs, infos = start(LINE4, [0, 2], pol)
    obs, _, _, _, infos = env.step(pol.act(obs, infos))
    view = env.unwrapped.view
    assert view.time == pytest.approx(6.2) and view.deciding == (0,)  # 0.2 + 4/1 + 1/0.5
    acts = pol.act(obs, infos)
    # robot 0: its table [0, 0, 0, 0] at t = 0 aged to 6.2, G(1) = 0; U(0) = 6.2 - 3 = 3.2 wins
    assert acts["robot_0"] == 0
    np.testing.assert_allclose(pol.tables[0].g, [6.2, 0.0, 6.2, 6.2])
    np.testing.assert_allclose(pol.tables[1].g, [0.0, 0.0, 6.2, 6.2])
    assert pol.tables[1].stamp == pytest.approx(6.2)


def test_dtag_conflict_replans_as_if_at_the_goal():
    """When robot 1 announces robot 0's goal 1, robot 0 plans its next goal from 1 (-> 0, not 2)."""
    pol = DynamicTaskAssignmentGreedy()
    env, obs, infos = start(line([0.0, 4.0, 8.0]), [0, 2], pol)
    # robot 0 -> 1 (U 77 vs 54); robot 1 sees G = [0, 0, 0]: U(0) = -46, U(1) = -23 -> 1.
    # robot 0 re-decides from 1 with G = [0, 0, 0]: U(0) = -3, U(2) = -3 - 40 (from its current
    # vertex 0 it would have been 2: U(2) = -6 - 40).
    assert pol.act(obs, infos) == {"robot_0": 1, "robot_1": 1}
    assert pol.plan == [0, None] and pol.redecisions == 1
    obs, _, _, _, infos = env.step(pol.act(obs, infos))
    assert env.unwrapped.view.deciding == (0, 1)
    assert pol.act(obs, infos)["robot_0"] == 0
    assert pol.plan == [None, None]


def test_dtag_never_heads_for_an_announced_vertex():
    """On a 4x4 grid with 3 robots, no decision picks a vertex another robot is heading for."""
    pol = DynamicTaskAssignmentGreedy()
    env, obs, infos = start(grid(4, 4), [0, 15, 5], pol, duration=1800.0)
    view = env.unwrapped.view
    decisions = 0
    while env.agents:
        acts = pol.act(obs, infos)
        deciding = set(view.deciding)
        taken = {view.goal[k] for k in range(3) if k not in deciding}
        for i in sorted(deciding):
            assert acts[f"robot_{i}"] not in taken, (view.time, i, acts[f"robot_{i}"])
            taken.add(acts[f"robot_{i}"])
            decisions += 1
        obs, _, _, _, infos = env.step(acts)
    assert decisions > 300 and pol.redecisions == 0


# ---- both ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["DTAG", "DTAP"])
def test_determinism(name):
    """Two runs with the same seed give identical visit logs and summaries."""
    runs = []
    for _ in range(2):
        env = patrol_env.make(
            grid(4, 4),
            n_robots=3,
            start_vertices=(0, 15, 5),
            action_mode="any",
            noise=0.1,
            duration=900.0,
        )
        out = patrol_env.rollout(env, baselines.make(name), seed=3)
        out.pop("wall_time")
        runs.append((out, env.unwrapped.view.visit_log))
    assert runs[0] == runs[1]


@pytest.mark.parametrize("name", ["DTAG", "DTAP"])
@pytest.mark.slow
def test_cumberland_episode_visits_every_vertex(name):
    """A 3600 s cumberland episode with 8 robots visits every vertex at least twice."""
    env = patrol_env.make(patrolling_sim_map("cumberland"), n_robots=8, action_mode="any")
    out = patrol_env.rollout(env, baselines.make(name), seed=0)
    assert out["complete_cycles"] >= 2
    assert None not in out["vertex_mean_interval"]


@pytest.mark.parametrize("retarget", [True, False])
def test_dtag_retarget_cancels_the_leg_to_the_contested_vertex(retarget):
    """Line 0, 41, 44, 48 m; robot 0 at vertex 0, robot 1 at vertex 3, start_weight 0.

    t = 0: robot 0 U(1) = 100 - 0.75 * 41 = 69.25 > U(2) = 67 -> 1; robot 1 (G(1) = 0 from
    robot 0's TABLE) U(2) = 100 - 3 = 97 -> 2.  t = 6.2 (0.2 + 4 + 2): robot 1 at 2, G = [6.2,
    6.2, 0, 6.2]: U(1) = 6.2 - 2.25 = 3.95 > U(3) = 3.2 -> 1, robot 0's goal.  Robot 0 (G =
    [6.2, 0, 0, 6.2] after the TABLE) re-plans from 1: U(0) = 6.2 - 30.75, U(2) = -2.25,
    U(3) = 6.2 - 5.25 = 0.95 -> 3.  With retarget it cancels at once: cruising at 1 m/s at arc
    41 * 6/43 m (departed 0.2, 43 s leg), it brakes 1 m in 2 s and decides at t = 8.2 there,
    heading for 3, sending no TABLE; it never reaches vertex 1.  Without, it visits 1 at 43.2.
    """
    pol = DynamicTaskAssignmentGreedy(start_weight=0.0, retarget=retarget)
    env, obs, infos = start(line([0.0, 41.0, 44.0, 48.0]), [0, 3], pol, duration=60.0)
    view = env.unwrapped.view
    assert pol.act(obs, infos) == {"robot_0": 1, "robot_1": 2}
    obs, _, _, _, infos = env.step({"robot_0": 1, "robot_1": 2})
    assert view.time == pytest.approx(6.2) and view.deciding == (1,)
    acts = pol.act(obs, infos)
    assert acts["robot_1"] == 1 and pol.plan[0] == 3
    obs, _, _, _, infos = env.step(acts)
    if retarget:
        assert view.time == pytest.approx(8.2) and view.deciding == (0,)
        assert view.leg_abandoned(0)
        assert view.position(0) == pytest.approx((41.0 * 6.0 / 43.0 + 1.0, 0.0))
        n_sent = len(pol.announcements)
        acts = pol.act(obs, infos)
        assert acts["robot_0"] == 3
        assert len(pol.announcements) == n_sent and pol.retargets == 1
        obs, _, _, _, infos = env.step(acts)
    while env.agents:
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
    visits0 = [(t, v) for t, r, v in view.visit_log if r == 0]
    if retarget:
        assert all(v != 1 for _, v in visits0)
        assert env.unwrapped.sim.cancels[0] == pol.retargets >= 1
    else:
        assert (pytest.approx(43.2), 1) in [(t, v) for t, v in visits0]
        assert env.unwrapped.sim.cancels == [0, 0]


def _posed_corridor(tmp_path, poses: str):
    """A 3-vertex .graph corridor at x = 0, 10, 20 m (1 px = 1 m) with ``params/
    initial_poses.txt`` beside it holding ``poses``."""
    lines = [
        "3",
        "30",
        "10",
        "1.0",
        "0.0",
        "0.0",
        "",
        "0",
        "0",
        "0",
        "1",
        "1",
        "E",
        "10",
        "",
        "1",
        "10",
        "0",
        "2",
        "0",
        "W",
        "10",
        "2",
        "E",
        "10",
        "",
        "2",
        "20",
        "0",
        "1",
        "1",
        "W",
        "10",
        "",
    ]
    path = tmp_path / "posed.graph"
    path.write_text("\n".join(lines) + "\n")
    (tmp_path / "params").mkdir()
    (tmp_path / "params" / "initial_poses.txt").write_text(poses + "\n")
    return path


def test_dtag_start_distance_is_from_the_initial_pose(tmp_path):
    """DTAGreedy_Agent.cpp:106, 131-134, 139-142: the distance term is from the robot's initial pose.
    Robot 0's pose (1, 3) is nearest vertex 0 (L1 4 < 12); robot 1's (19, 0) nearest vertex 2:
    start terms 5 |pos(v) - pose| = 5 sqrt(1 + 9), 5 sqrt(81 + 9), 5 sqrt(361 + 9) for robot 0
    and 5 * 19, 5 * 9, 5 * 1 for robot 1; with origin="vertex" 0, 50, 100 and 100, 50, 0."""
    path = _posed_corridor(tmp_path, "posed_2: [1.0, 3.0, 19.0, 0.0]")
    env = patrol_env.make(str(path), n_robots=2, action_mode="any")
    env.reset(seed=0)
    view = env.unwrapped.view
    assert view.start_vertex == (0, 2)
    assert view.initial_pose == ((1.0, 3.0), (19.0, 0.0))
    pol = DynamicTaskAssignmentGreedy()
    pol.reset(env, seed=0)
    np.testing.assert_allclose(pol._start_term[0], 5 * np.sqrt([10.0, 90.0, 370.0]))
    np.testing.assert_allclose(pol._start_term[1], [95.0, 45.0, 5.0])
    pol = DynamicTaskAssignmentGreedy(origin="vertex")
    pol.reset(env, seed=0)
    np.testing.assert_allclose(pol._start_term[0], [0.0, 50.0, 100.0])
    np.testing.assert_allclose(pol._start_term[1], [100.0, 50.0, 0.0])


def test_initial_pose_falls_back_to_the_start_vertex(tmp_path):
    """A robot placed elsewhere than its pose's nearest vertex, or a team size without an
    entry, starts at its start vertex's position."""
    path = _posed_corridor(tmp_path, "posed_2: [1.0, 3.0, 19.0, 0.0]")
    env = patrol_env.make(str(path), n_robots=2, start_vertices=[0, 1])
    env.reset(seed=0)
    assert env.unwrapped.view.initial_pose == ((1.0, 3.0), (10.0, 0.0))
    env = patrol_env.make(str(path), n_robots=3, start_vertices=[0, 1, 2], action_mode="any")
    env.reset(seed=0)
    assert env.unwrapped.view.initial_pose == ((0.0, 0.0), (10.0, 0.0), (20.0, 0.0))
    with pytest.raises(ValueError, match="origin"):
        DynamicTaskAssignmentGreedy(origin="start").reset(env, seed=0)


def _dtag_first_goals(seed: int, **cfg):
    """DTAG's first goals on the line 0-1-2-3 (10 m edges), robots at 0 and 2, start_weight 0,
    path costs in metres: from 0, U = 100 - 7.5 hops (vertex 1 best); from 2, U(1) = U(3) =
    92.5 (tie: lowest id, 1) unless robot 0's TABLE (G(0) = G(1) = 0) has reached it (then 3);
    symmetrically robot 0 takes 3 once robot 1's TABLE (G(1) = G(2) = 0) has reached it."""
    env = patrol_env.make(
        line_graph([10.0] * 3),
        n_robots=2,
        start_vertices=(0, 2),
        action_mode="any",
        start_jitter=1.0,
        **cfg,
    )
    obs, infos = env.reset(seed=seed)
    pol = DynamicTaskAssignmentGreedy(start_weight=0.0, native_cost=False)
    pol.reset(env, seed=seed)
    actions = pol.act(obs, infos)
    return env.unwrapped.view.start_wait, pol, {k: int(v) for k, v in actions.items()}


def test_dtag_first_decisions_at_the_start_jitter_times():
    """PatrolAgent.cpp:836-846: each agent sleeps its jitter, then decides.  Seed 0: waits
    (0.637, 0.270): robot 1 decides first and robot 0 (global delivery, the graph preset) sees
    its TABLE; seed 1: waits (0.512, 0.950): robot 0 first.  The tables age from the start:
    at its decision robot 0's G(3) = 100 + 0.637.  first_at_jitter=False: all at t = 0 in
    id order (robot 0 first whatever the waits)."""
    waits, pol, acts = _dtag_first_goals(0)
    assert waits[1] < waits[0]
    assert acts == {"robot_0": 3, "robot_1": 1}
    assert [(round(t, 3), i, g) for t, i, g in pol.announcements] == [(0.270, 1, 1), (0.637, 0, 3)]
    assert pol.tables[0].stamp == waits[0]
    assert pol.tables[0].g[3] == pytest.approx(100 + waits[0])
    waits, pol, acts = _dtag_first_goals(1)
    assert waits[0] < waits[1] and acts == {"robot_0": 1, "robot_1": 3}
    env = patrol_env.make(
        line_graph([10.0] * 3), n_robots=2, start_vertices=(0, 2), action_mode="any"
    )
    obs, infos = env.reset(seed=0)
    pol = DynamicTaskAssignmentGreedy(start_weight=0.0, native_cost=False, first_at_jitter=False)
    pol.reset(env, seed=0)
    assert {k: int(v) for k, v in pol.act(obs, infos).items()} == {"robot_0": 1, "robot_1": 3}


def test_dtag_first_tables_arrive_message_delay_after_the_jitter():
    """With the reference agent's loop (delivery "tables", message_delay 0.2): seed 0, robot 1
    decides at 0.270, its TABLE reaches robot 0 at 0.470 <= 0.637: robot 0 takes 3.  Seed 2:
    waits (0.262, 0.298): robot 0's TABLE arrives at 0.462, after robot 1 decided: both take 1."""
    _, pol, acts = _dtag_first_goals(0, interference_mode="ros", message_channel="agent_loop")
    assert pol.delivery_used == "tables" and acts == {"robot_0": 3, "robot_1": 1}
    waits, pol, acts = _dtag_first_goals(2, interference_mode="ros", message_channel="agent_loop")
    assert waits[0] < waits[1] < waits[0] + 0.2
    assert acts == {"robot_0": 1, "robot_1": 1}
