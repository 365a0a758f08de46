"""Meetings in narrow passages (docs/model.md, "Meetings in narrow passages"): passage widths,
the single-lane rules, move_base's recovery loop, stalls and the time lost to meetings."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import patrol_env
from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.maps import builtin_map, load_graph
from patrol_env.maps.passages import edge_widths, narrow_edges, widths_from_image
from tests.helpers import line_graph, patrolling_sim_map, random_walk

#: the reference material beside the repository (``../shared``; occupancy images are not
#: shipped): CI has a copy of it beside the clone, so the tests that read it run there;
#: ``PATROL_SHARED=DIR`` points elsewhere (a worktree, say)
SHARED = Path(os.environ.get("PATROL_SHARED") or Path(__file__).resolve().parents[2] / "shared")
REFERENCE_MAPS = SHARED / "maps" / "patrolling_sim"

HALF_TURN = math.pi / 1.0 + 1.0 / 0.75  # pi rad at 1 rad/s, 0.75 rad/s^2 (the ros preset)


def _image_map(tmp_path):
    """A 4 m x 2.1 m corridor (0.1 m px): walls on image rows 0-4 and 16-20 (free width
    1.2 m about y = 1.05 m) and a door post at column 20, rows 5-7, 0.3 m from the centre
    line; one edge along y = 1.05 m from x = 0.5 to 3.5 m."""
    occ = np.zeros((21, 40), dtype=bool)
    occ[:5] = occ[16:] = True
    occ[5:8, 20] = True
    img = np.where(occ, 0, 255).astype(np.uint8)
    (tmp_path / "occupancy").mkdir()
    (tmp_path / "occupancy" / "hall.pgm").write_bytes(b"P5\n# test\n40 21\n255\n" + img.tobytes())
    (tmp_path / "hall.yaml").write_text(
        "image: hall.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\noccupied_thresh: 0.65\n"
    )
    (tmp_path / "hall.graph").write_text(
        "2\n40\n21\n0.1\n0\n0\n\n0\n5\n10.5\n1\n1\nE\n30\n\n1\n35\n10.5\n1\n0\nW\n30\n"
    )
    return tmp_path / "hall.graph"


def test_width_is_twice_the_wall_distance_minimum_along_the_segment(tmp_path):
    """Row 10 is 6 px from the walls (1.2 m) and 3 px from the door post (0.6 m)."""
    path = _image_map(tmp_path)
    g = load_graph(path)
    assert edge_widths(g) == {(0, 1): pytest.approx(0.6)}
    assert narrow_edges(g, 1.215) == [(0, 1, pytest.approx(0.6), pytest.approx(3.0))]
    assert narrow_edges(g, 0.5) == []


def test_width_table_and_defaults(tmp_path):
    """Built-in and user graphs without an image are wide; meta widths are used as given;
    the shipped table covers cumberland (12 single-lane edges under the ros radii)."""
    assert edge_widths(builtin_map("office")) == {}
    g = line_graph([10.0, 5.0])
    assert edge_widths(g) == {}
    g.meta["passage_widths"] = {(1, 0): 0.8}
    assert edge_widths(g) == {(0, 1): 0.8}
    import networkx as nx

    from patrol_env.maps import MapError, from_networkx

    G = nx.Graph()
    G.add_node("a", pos=(0.0, 0.0))
    G.add_node("b", pos=(3.0, 4.0))
    G.add_node("c", pos=(3.0, 0.0))
    G.add_edge("a", "b", width=0.7)
    G.add_edge("b", "c")
    assert edge_widths(from_networkx(G)) == {(0, 1): 0.7}
    G.edges["b", "c"]["width"] = -1.0
    with pytest.raises(MapError, match="width must be a positive"):
        from_networkx(G)
    cum = load_graph(patrolling_sim_map("cumberland"))
    table = edge_widths(cum)
    assert len(table) == cum.n_edges
    assert len(narrow_edges(cum, 1.215)) == 12
    assert len(narrow_edges(load_graph(patrolling_sim_map("grid")), 1.215)) == 0
    # the shipped table and the image agree
    from patrol_env.maps.passages import image_of

    found = image_of(REFERENCE_MAPS / "cumberland.graph")
    if found is None:
        pytest.skip(
            f"cumberland's occupancy image is absent ({REFERENCE_MAPS}/occupancy: reference "
            f"material beside the clone, not shipped; CI has it; PATROL_SHARED=DIR)"
        )
    img = widths_from_image(cum, *found)
    assert all(
        table[e] == pytest.approx(w, abs=1e-4) or (w == table[e] == math.inf)
        for e, w in img.items()
    )


def _lane_sim(lengths, narrow, **kw):
    g = line_graph(lengths)
    g.meta["passage_widths"] = {e: 0.8 for e in narrow}
    opts = dict(
        fidelity="ros",
        n_robots=2,
        start_jitter=0.0,
        interference_mode="none",
        goal_tolerance=0.0,
        action_mode="any",
        duration=100.0,
        anomalies=(0,),
        record_trajectories=True,
    )
    opts.update(kw)
    env = patrol_env.make(g, **opts)
    sim = env.unwrapped.sim
    sim.reset(np.random.default_rng(0))
    return sim


def test_head_on_the_robot_nearer_its_end_backs_out_and_waits():
    """Robot 0 goes 0 -> 2 (40 m in 42 s), robot 1 goes 1 -> 0 (10 m in 12 s) 2 s later,
    through the single-lane edge 0-1.  They meet (0.66 m apart) at t_c; robot 1 is nearer
    its end (vertex 1): it turns (HALF_TURN), drives back from rest, robot 0 resumes 0.2 s
    after it is out, passes vertex 1 and, 0.66 m further, lets robot 1 turn back and go."""
    sim = _lane_sim([10.0, 30.0], [(0, 1)], start_vertices=(0, 1))
    sim.send(1, 10)  # 10 messages x 0.2 s: robot 1 departs at t = 2
    sim.decide(0, 2)
    sim.decide(1, 0)
    sim.advance()
    r0, r1 = 40.0 / 42.0, 10.0 / 12.0
    tc = (10.0 + 2.0 * r1 - 0.66) / (r0 + r1)
    back = r1 * (tc - 2.0)  # robot 1's distance from vertex 1
    t2 = tc + HALF_TURN + back + 2.0  # travel_time(back >= 2 m) = back/1 + 1/0.5
    t_o = t2 + 0.2
    rest = 40.0 - r0 * tc
    tt = rest + 2.0
    t_pass = t_o + tt * (10.0 - r0 * tc + 0.66) / rest
    t4 = max(t2, t_pass) + 0.2 + HALF_TURN
    assert sim.pending == [1] and sim.now == pytest.approx(t4 + 12.0)
    assert sim.yields == [0, 1] and sim.blocks == [1, 0]
    assert (pytest.approx(t_o + tt * (10.0 - r0 * tc) / rest), 0, 1) in sim.route_log
    lost = (t4 + 12.0 - 14.0) + (t_o + tt - 42.0)
    assert sim.metrics()["meeting_time"] == pytest.approx(lost)
    assert sim.metrics()["narrow_yields"] == 1


def test_head_on_in_a_wide_passage_keeps_the_yield_block():
    sim = _lane_sim([10.0, 30.0], [], start_vertices=(0, 1))
    sim.send(1, 10)
    sim.decide(0, 2)
    sim.decide(1, 0)
    sim.advance()
    assert sim.yields == [0, 0] and sim.blocks == [0, 1]


def test_no_overtaking_in_a_single_lane_passage():
    """Robot 0 (122 m leg, rate 122/124) catches robot 1 (20 m leg from x = 2, rate 20/22,
    1 s later) at t_b on the single-lane edge 1-2: the lower-id follower waits behind it (on a
    wide edge robot 1 would stop and robot 0 would pass)."""
    lengths = [2.0, 20.0, 100.0]
    r0, r1 = 122.0 / 124.0, 20.0 / 22.0
    t_b = (2.0 - r1 - 0.66) / (r0 - r1)
    for narrow in ([(1, 2)], []):
        sim = _lane_sim(lengths, narrow, start_vertices=(0, 1), duration=200.0)
        sim.send(1, 5)
        sim.decide(0, 3)
        sim.decide(1, 2)
        sim.advance()
        if narrow:
            assert sim.pending == [1] and sim.now == pytest.approx(23.0)
            assert sim.blocks[1] == 0 and sim.blocks[0] >= 1
            assert sim.position(0)[0] <= 22.0 - 0.66 + 1e-9  # still behind robot 1
            assert sim.lost[1] == 0.0 and sim.lost[0] > 0.0
        else:
            assert sim.blocks == [0, 1]
            assert sim.block_since[1] == pytest.approx(t_b)


def test_recovery_abort_backup_resend_then_abandon():
    """Robot 1 (0 -> 2 through x = 10, 20 m in 22 s) stops 0.66 m before robot 0, which holds
    vertex 1 for 200 s, at t_b = 9.34 * 22/20.  Each recovery cycle is 5 planner patiences +
    2 rotations (25.1 s) and the 1.01 s backup; three resends, then the leg is abandoned."""
    sim = _lane_sim([10.0, 10.0, 10.0], [], start_vertices=(1, 0), duration=300.0)
    sim.send(0, 1000)
    sim.decide(0, 3)
    sim.decide(1, 2)
    sim.advance()
    t_b = 9.34 * 22.0 / 20.0
    assert sim.pending == [1] and sim.now == pytest.approx(t_b + 4 * (25.0 + 0.1 + 1.01))
    assert sim.recoveries == [0, 4] and sim.aborted == [0, 1] and sim.blocks == [0, 4]
    # the arrival moves from 22 s to the first restart's t_b + 26.11 + 12.66 (12.66 s from
    # rest for the last 10.66 m); each restart is blocked again at once, so those 12.66 s lie
    # within the next block and count once: the seconds lost are [22, abandon]
    assert sim.metrics()["meeting_time"] == pytest.approx(t_b + 4 * 26.11 - 22.0)
    sim2 = _lane_sim(
        [10.0, 10.0, 10.0], [], start_vertices=(1, 0), duration=300.0, planner_recovery=False
    )
    sim2.send(0, 1000)
    sim2.decide(0, 3)
    sim2.decide(1, 2)
    sim2.advance()  # no recovery: robot 1 waits until robot 0 leaves at t = 200
    assert sim2.recoveries == [0, 0] and sim2.now > 200.0


@pytest.mark.parametrize("mode, hold", [("recover", 25.1 + 1.01), ("dead_robot", 50.0)])
def test_a_collision_stalls_both_robots(mode, hold):
    """Robot 1 is blocked at x = 9.34; robot 0 leaves vertex 1 (x = 10) at t = 20 toward x = 0
    (10 m in 12 s) and comes within 2 x 0.225 m of it at t = 20 + 0.21 * 12/10: with
    stall_probability 1 both stall for the stall time, then abandon their legs."""
    sim = _lane_sim(
        [10.0, 10.0, 10.0],
        [],
        start_vertices=(1, 0),
        stall_probability=1.0,
        stall_mode=mode,
        dead_robot_time=50.0,
    )
    sim.send(0, 100)
    sim.decide(0, 0)
    sim.decide(1, 2)
    sim.advance()
    t_s = 20.0 + 0.21 * 1.2
    assert sim.pending == [0, 1] and sim.now == pytest.approx(t_s + hold)
    t_b = 9.34 * 22.0 / 20.0  # robot 1's wait from then on is part of its stall
    assert sim.lost == pytest.approx([hold, t_s + hold - t_b])
    assert sim.stalls == 1 and sim.stall_draws == 1
    assert sim.aborted == [1, 1]


def test_the_stall_stream_leaves_every_other_draw_alone():
    """stall_probability > 0 draws from its own child stream: with a probability too small to
    ever stall, the episode (with sensor noise and start jitter) is the same as with 0."""
    g = line_graph([3.0, 4.0, 5.0, 3.0, 6.0])
    out = []
    for p in (0.0, 1e-300):
        env = patrol_env.make(
            g,
            fidelity="ros",
            n_robots=3,
            noise=0.2,
            start_jitter=2.0,
            duration=600.0,
            stall_probability=p,
        )
        sim = random_walk(env, seed=3)
        s = sim.summary()
        out.append(
            (
                s["avg_idleness"],
                s["f_score"],
                s["interference"],
                sim.blocks,
                json.dumps(sim.beliefs.tolist()),
            )
        )
    assert out[0] == out[1]


def test_config_fields_and_presets():
    assert PatrolConfig(fidelity="graph").narrow_passages is False
    assert PatrolConfig(fidelity="ros").narrow_passages is True
    assert PatrolConfig(fidelity="fork").planner_recovery is True
    c = PatrolConfig(fidelity="ros", costmap_robot_radius=0.16, stall_probability=0.5)
    assert PatrolConfig.from_json(c.to_json()) == c
    with pytest.raises(ConfigError, match="stall_mode"):
        PatrolConfig(stall_mode="forever")
    with pytest.raises(ConfigError, match="stall_probability"):
        PatrolConfig(stall_probability=1.5)
    with pytest.raises(ConfigError, match="planner_patience"):
        PatrolConfig(planner_patience=-1.0)
    old = PatrolConfig(fidelity="ros").to_dict()
    for k in ("narrow_passages", "planner_recovery", "stall_probability", "stall_mode"):
        del old[k]
    assert PatrolConfig.from_dict(old).narrow_passages is True  # old saved configs load


def test_info_lists_the_narrow_passages(capsys):
    from patrol_env.cli import main

    assert main(["info", "cumberland"]) == 0
    out = capsys.readouterr().out
    assert "narrow passages 12 edges" in out and "37-39" in out


@pytest.mark.parametrize("cancel", [False, True])
@pytest.mark.slow
def test_pair_index_matches_full_search_in_narrow_passages(cancel):
    """cumberland (12 single-lane edges) with 20 robots, stalls on: the pair index (sim/
    contacts.py) and the full search give the same episode, with yields, follower blocks,
    recoveries and stalls in it."""
    path = patrolling_sim_map("cumberland")
    out = []
    for index in (True, False):
        env = patrol_env.make(
            str(path), fidelity="ros", n_robots=20, duration=900.0, stall_probability=0.3
        )
        sim = env.unwrapped.sim
        sim.index_from = 2 if index else 10**9
        random_walk(env, 1, cancel)
        s = sim.summary()
        out.append(
            (
                s["avg_idleness"],
                s["meeting_time"],
                s["stalls"],
                s["narrow_yields"],
                s["recoveries"],
                sim.blocks,
                list(sim.exchange_log),
            )
        )
    assert out[0] == out[1]
    assert out[0][3] > 0 and out[0][2] > 0


@pytest.mark.parametrize("seed", range(3))
def test_narrow_passage_invariants(seed):
    """Random walks on cumberland under ros: time advances to the end (no deadlock without
    progress), every robot's plan is continuous, nobody yields and is blocked at once, and
    the time lost is within [0, n T]."""
    env = patrol_env.make(
        "cumberland", fidelity="ros", n_robots=8, duration=1800.0, stall_probability=0.1
    )
    sim = random_walk(env, seed)
    s = sim.summary()
    assert sim.done and s["time"] == 1800.0
    assert 0.0 <= s["meeting_time"] <= 8 * 1800.0
    assert s["narrow_yields"] > 0
    for plan in sim.plan:
        for p, q in zip(plan, plan[1:]):
            assert q[0] == pytest.approx(p[1], abs=1e-6)
            end = (p[2] + p[4] * (p[1] - p[0]), p[3] + p[5] * (p[1] - p[0]))
            assert end == pytest.approx((q[2], q[3]), abs=1e-6)


def test_a_stall_after_a_restart_counts_each_second_once():
    """Robot 1 is blocked at t_b (as above), recovers and restarts at t_r = t_b + 26.11 (its
    arrival moves from 22 s to t_r + 12.66) and is blocked again at once; robot 0 leaves at
    t = 40 into it and both stall at t_s = 40 + 0.21 * 1.2 for 26.11 s.  Robot 1's seconds
    lost are [22, t_r + 12.66] and then the stall's [t_b2 = t_r, t_s + 26.11] without the
    12.66 s already counted: [22, t_s + 26.11]; robot 0's are the stall's 26.11 s."""
    sim = _lane_sim([10.0, 10.0, 10.0], [], start_vertices=(1, 0), stall_probability=1.0)
    sim.send(0, 200)
    sim.decide(0, 0)
    sim.decide(1, 2)
    sim.advance()
    t_b = 9.34 * 22.0 / 20.0
    t_r = t_b + 25.1 + 1.01
    t_s = 40.0 + 0.21 * 1.2
    assert sim.recoveries == [0, 1] and sim.blocks == [0, 2] and sim.stalls == 1
    assert sim.block_since[1] == pytest.approx(t_r)
    assert sim.pending == [0, 1] and sim.now == pytest.approx(t_s + 26.11)
    assert sim.lost == pytest.approx([26.11, t_s + 26.11 - 22.0])
    assert sim.metrics()["meeting_time"] == pytest.approx(t_s + 2 * 26.11 - 22.0)


@settings(max_examples=40, deadline=None, database=None)
@example(lengths=[1.0, 1.5], narrow=[False] * 5, n=3, p=1.0, seed=1, cancel=True)
@given(
    lengths=st.lists(st.floats(1.0, 12.0), min_size=2, max_size=5),
    narrow=st.lists(st.booleans(), min_size=5, max_size=5),
    n=st.integers(2, 4),
    p=st.sampled_from([0.0, 0.5, 1.0]),
    seed=st.integers(0, 99),
    cancel=st.booleans(),
)
def test_lane_episodes_always_finish(lengths, narrow, n, p, seed, cancel):
    """Any line of single-lane and wide edges, any team, stalls or not, cancels or not: the
    episode reaches its end, the time lost is within [0, n T] and each plan is continuous."""
    if n > len(lengths) + 1:
        n = len(lengths) + 1
    g = line_graph(lengths)
    g.meta["passage_widths"] = {(k, k + 1): 0.8 for k in range(len(lengths)) if narrow[k]}
    env = patrol_env.make(
        g, fidelity="ros", n_robots=n, duration=400.0, stall_probability=p, anomalies=(0,)
    )
    sim = random_walk(env, seed, cancel)
    s = sim.summary()
    assert sim.done and s["time"] == 400.0
    assert 0.0 <= s["meeting_time"] <= n * 400.0 + 1e-6
    assert all(0.0 <= x <= 400.0 + 1e-6 for x in sim.lost)  # disjoint seconds of [0, T]
    for plan in sim.plan:
        for a, b in zip(plan, plan[1:]):
            assert b[0] == pytest.approx(a[1], abs=1e-6)
