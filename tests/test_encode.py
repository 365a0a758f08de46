"""The observation encoder (patrol_env/encode/): the named layouts, rows computed by hand,
and invariants of the writers over random team states (B episodes at once equal B single
writes; padding stays zero; the intention counts leave out failed robots and the row's own)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrol_env.encode import (
    NODE_FEATURES,
    Constants,
    FlatLayout,
    Snapshot,
    StateLayout,
    write_flat,
    write_nodes,
    write_state,
)


def fake_sim(now, vertex, goal, last_visit, beliefs, alive=None, on_leg=None):
    """The attributes the snapshot reads, for a team whose legs have no travel (so the state
    places every robot at its vertex)."""
    n, m = len(vertex), len(last_visit)
    on_leg = on_leg or [False] * n
    return SimpleNamespace(
        n=n,
        m=m,
        now=float(now),
        vertex=list(vertex),
        goal=list(goal),
        last_visit=np.asarray(last_visit, dtype=float),
        beliefs=np.asarray(beliefs, dtype=np.int8),
        alive=list(alive) if alive is not None else [True] * n,
        robot_failures=0 if alive is None else sum(not a for a in alive),
        depart=[now - 1.0 if leg else now + 1.0 for leg in on_leg],
        arrival=[now + 5.0 for _ in on_leg],
        travel=[0.0] * n,
    )


def test_flat_layout_names_the_blocks():
    lay = FlatLayout(4)
    assert (lay.vertex, lay.goal, lay.idleness) == (slice(0, 4), slice(4, 8), slice(8, 12))
    assert (lay.beliefs, lay.intentions, lay.time) == (slice(12, 16), slice(16, 20), slice(20, 21))
    assert lay.size == 21
    low, high = lay.bounds(3)
    assert high[lay.intentions].tolist() == [2.0] * 4 and np.isinf(high[lay.idleness]).all()
    assert low[lay.beliefs].tolist() == [-1.0] * 4
    assert np.isinf(lay.bounds()[1][lay.intentions]).all()  # no team size: unbounded
    with pytest.raises(AttributeError):
        _ = lay.nothing


def test_flat_rows_by_hand_with_a_failed_robot():
    """3 robots on 4 vertices at t = 10, scale 5, duration 100; robot 1 has failed."""
    sim = fake_sim(
        10.0,
        vertex=[0, 1, 3],
        goal=[2, 2, 3],
        last_visit=[0.0, 5.0, 10.0, 8.0],
        beliefs=[[1, 0, -1, 0], [0, 0, 0, 0], [0, 1, 0, 0]],
        alive=[True, False, True],
    )
    lay = FlatLayout(4)
    out = np.zeros((1, 3, lay.size), dtype=np.float32)
    write_flat(out, lay, Snapshot.take([sim], Constants([5.0], [100.0])))
    rows = out[0]
    assert rows[:, lay.vertex].tolist() == [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]]
    assert rows[:, lay.goal].tolist() == [[0, 0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    assert rows[0, lay.idleness].tolist() == [2.0, 1.0, 0.0, 0.4000000059604645]
    assert rows[1, lay.beliefs].tolist() == [0, 0, 0, 0]
    # the others heading for each vertex, working robots only: robot 1 is in no row, and its
    # own row counts robots 0 and 2
    assert rows[:, lay.intentions].tolist() == [[0, 0, 0, 1], [0, 0, 1, 1], [0, 0, 1, 0]]
    assert rows[:, lay.time].ravel().tolist() == [0.10000000149011612] * 3


def test_graph_nodes_by_hand():
    """Positions count only standing working robots other than the row's own."""
    sim = fake_sim(
        10.0,
        vertex=[1, 1, 1, 0],
        goal=[2, 1, 3, 0],
        last_visit=[0.0, 5.0, 10.0, 8.0],
        beliefs=[[0] * 4] * 4,
        alive=[True, True, False, True],
        on_leg=[True, False, False, False],  # robot 0 has left vertex 1
    )
    nodes = np.zeros((1, 4, 5, len(NODE_FEATURES)), dtype=np.float32)  # padded to V = 5
    write_nodes(nodes, Snapshot.take([sim], Constants([1.0], [100.0]), motion=True))
    col = {f: NODE_FEATURES.index(f) for f in NODE_FEATURES}
    present = nodes[0, :, :, col["robots_present"]]
    assert present.tolist() == [  # robot 3 stands at 0, robot 1 at 1
        [1, 1, 0, 0, 0],  # robot 0 (travelling) sees robots 3 and 1
        [1, 0, 0, 0, 0],  # robot 1: itself not counted, robot 2 failed, robot 0 travelling
        [1, 1, 0, 0, 0],  # robot 2 (failed) sees the working standing robots
        [0, 1, 0, 0, 0],
    ]
    assert nodes[0, :, :, col["intentions"]].tolist() == [
        [1, 1, 0, 0, 0],
        [1, 0, 1, 0, 0],
        [1, 1, 1, 0, 0],
        [0, 1, 1, 0, 0],
    ]
    assert nodes[0, :, 4].tolist() == [[0.0] * len(NODE_FEATURES)] * 4  # padding row


def test_state_by_hand():
    sim = fake_sim(
        4.0,
        vertex=[0, 2],
        goal=[1, 2],
        last_visit=[0.0, 1.0, 4.0],
        beliefs=[[1, 0, -1], [0, 1, 0]],
        alive=[True, False],
    )
    lay = StateLayout(3, 2)
    out = np.zeros((1, lay.size), dtype=np.float32)
    write_state(out, lay, Snapshot.take([sim], Constants([2.0], [8.0]), motion=True))
    s = out[0]
    assert s[lay.idleness].tolist() == [2.0, 1.5, 0.0]
    block = lay.robot_blocks(s)
    assert block[0, lay.edge_start].tolist() == [1, 0, 0]
    assert block[0, lay.edge_end].tolist() == [1, 0, 0]
    assert block[0, lay.goal].tolist() == [0, 1, 0] and block[0, lay.progress] == 0.0
    assert block[0, lay.beliefs].tolist() == [1, 0, -1]
    assert block[1].tolist() == [0.0] * lay.block  # a failed robot reads like an absent one
    assert s[lay.time] == 0.5


def test_writers_refuse_a_strided_output():
    sim = fake_sim(1.0, [0, 1], [1, 0], [0.0, 0.0], [[0, 0], [0, 0]])
    lay = FlatLayout(2)
    out = np.zeros((1, 4, lay.size), dtype=np.float32)[:, ::2]  # every other row
    with pytest.raises(ValueError, match="C-contiguous"):
        write_flat(out, lay, Snapshot.take([sim], Constants([1.0], [10.0])))


@st.composite
def teams(draw):
    """B random teams of one shape (n robots, m vertices), with failures."""
    B, n, m = draw(st.integers(1, 4)), draw(st.integers(1, 5)), draw(st.integers(2, 6))
    sims = []
    for _ in range(B):
        now = draw(st.floats(1.0, 500.0))
        v = draw(st.lists(st.integers(0, m - 1), min_size=n, max_size=n))
        g = draw(st.lists(st.integers(0, m - 1), min_size=n, max_size=n))
        lv = draw(st.lists(st.floats(0.0, now), min_size=m, max_size=m))
        bel = draw(st.lists(st.integers(-1, 1), min_size=n * m, max_size=n * m))
        alive = draw(st.lists(st.booleans(), min_size=n, max_size=n))
        leg = draw(st.lists(st.booleans(), min_size=n, max_size=n))
        sims.append(fake_sim(now, v, g, lv, np.reshape(bel, (n, m)), alive, leg))
    pad = draw(st.integers(0, 3))
    return sims, m + pad


@settings(max_examples=60, deadline=None)
@given(teams())
def test_a_batch_write_equals_single_writes_and_the_counts_leave_out_the_failed(team):
    sims, V = team
    B, n, m = len(sims), sims[0].n, sims[0].m
    consts = Constants([2.0] * B, [600.0] * B)
    lay, slay = FlatLayout(V), StateLayout(V, n + 1)  # a padding robot in the state
    flat = np.zeros((B, n, lay.size), dtype=np.float32)
    nodes = np.zeros((B, n, V, len(NODE_FEATURES)), dtype=np.float32)
    state = np.zeros((B, slay.size), dtype=np.float32)
    snap = Snapshot.take(sims, consts, motion=True)
    write_flat(flat, lay, snap)
    write_nodes(nodes, snap)
    write_state(state, slay, snap)
    for k, sim in enumerate(sims):
        one = Snapshot.take([sim], Constants([2.0], [600.0]), motion=True)
        f1 = np.zeros((1, n, lay.size), dtype=np.float32)
        n1 = np.zeros((1, n, V, len(NODE_FEATURES)), dtype=np.float32)
        s1 = np.zeros((1, slay.size), dtype=np.float32)
        write_flat(f1, lay, one)
        write_nodes(n1, one)
        write_state(s1, slay, one)
        np.testing.assert_array_equal(flat[k], f1[0])
        np.testing.assert_array_equal(nodes[k], n1[0])
        np.testing.assert_array_equal(state[k], s1[0])
        alive = np.array(sim.alive)
        counts = flat[k][:, lay.intentions]
        for i in range(n):  # every working robot other than the row's own, at its goal
            want = np.bincount([sim.goal[j] for j in range(n) if alive[j] and j != i], minlength=V)
            np.testing.assert_array_equal(counts[i], want)
        assert not flat[k][:, lay.idleness][:, m:].any()  # padding vertices stay zero
        assert not nodes[k][:, m:].any()
        assert not slay.robot_blocks(state[k])[n].any()  # the padding robot's block
        assert not slay.robot_blocks(state[k])[:n][~alive].any()
