"""Metric definitions of docs/metrics.md: hand-computed answers and tracker == reference."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from patrol_env.sim import metrics as M

# 3 robots x 4 vertices; anomaly at vertex 1.  Codes: -1 = 0, 0 = 1/2, +1 = 1.
TRUTH = np.array([0, 1, 0, 0], dtype=np.int8)
B = np.array(
    [
        [-1, 1, -1, -1],  # robot 0: all correct
        [-1, 1, 0, 1],  # robot 1: tn, tp, u, fp
        [0, -1, -1, -1],  # robot 2: u, fn, tn, tn
    ],
    dtype=np.int8,
)


def test_belief_counts_by_hand():
    """tp/tn/fp/fn/u pooled over all robot-vertex beliefs."""
    assert M.belief_counts(B, TRUTH) == (2, 6, 1, 1, 2)


def test_f_score_by_hand():
    """F = 2(tp+tn) / (2(tp+tn) + fp + fn + u/2) = 16 / (16 + 1 + 1 + 1)."""
    assert M.f_score(B, TRUTH) == 16 / 19


def test_system_error_by_hand():
    """E = (fp + fn + u/2) / (n m) = (1 + 1 + 1) / 12, and 0.5 when all beliefs are 1/2."""
    assert M.system_error(B, TRUTH) == 3 / 12
    assert M.system_error(np.zeros((3, 4), dtype=np.int8), TRUTH) == 0.5


def test_quorum_f_score_by_hand():
    """With q = 2 the labels are 0, 1, 0, 0 (vertex 3: one 1 and two 0s) and F = 1."""
    assert M.quorum_labels(B, 2).tolist() == [-1, 1, -1, -1]
    assert M.f_score_quorum(B, TRUTH, 2) == 1.0
    # q = 3: no vertex has three robots agreeing, so every label is uncertain
    assert M.quorum_labels(B, 3).tolist() == [0, 0, 0, 0]
    assert M.f_score_quorum(B, TRUTH, 3) == 0.0


def test_consensus_and_positive_consensus():
    """Only robot 0 equals S*; vertex 1 has positive consensus with q = 2 but not q = 3."""
    assert M.robots_in_consensus(B, TRUTH) == 1
    assert M.positive_consensus(B, 2).tolist() == [False, True, False, False]
    assert M.positive_consensus(B, 3).tolist() == [False, False, False, False]


def test_algebraic_connectivity_path_of_three():
    """W of a path 0-1-2 with unit counts has Laplacian eigenvalues 0, 1, 3 -> 1."""
    W = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    assert abs(M.algebraic_connectivity(W) - 1.0) < 1e-12


def test_algebraic_connectivity_weighted_pair():
    """Two robots with 5 exchanges: L = [[5,-5],[-5,5]] has eigenvalues 0 and 10."""
    W = np.array([[0, 5], [5, 0]])
    assert abs(M.algebraic_connectivity(W) - 10.0) < 1e-12
    assert abs(M.algebraic_connectivity(W, normalized=True) - 2.0) < 1e-12


def test_algebraic_connectivity_silent_robot_is_zero():
    """A robot that never exchanged is still a vertex, which disconnects the network."""
    W = np.array([[0, 3, 0], [3, 0, 0], [0, 0, 0]])
    assert M.algebraic_connectivity(W) == 0.0
    assert M.algebraic_connectivity(W, normalized=True) == 0.0


def test_algebraic_connectivity_disconnected_is_zero():
    """Two separate pairs: 0 exactly, not a rounding residue."""
    W = np.array([[0, 2, 0, 0], [2, 0, 0, 0], [0, 0, 0, 4], [0, 0, 4, 0]])
    assert M.algebraic_connectivity(W) == 0.0


def test_complete_graph_connectivity():
    """K4 with unit weights has algebraic connectivity 4 (normalised 4/3)."""
    W = np.ones((4, 4)) - np.eye(4)
    assert abs(M.algebraic_connectivity(W) - 4.0) < 1e-12
    assert abs(M.algebraic_connectivity(W, normalized=True) - 4 / 3) < 1e-12


def assert_tracker_exact(tr, b, truth, q):
    """The incremental tracker's values equal the reference functions on beliefs b."""
    assert tr.totals() == M.belief_counts(b, truth)
    assert abs(tr.f_score - M.f_score(b, truth)) < 1e-12
    assert abs(tr.system_error - M.system_error(b, truth)) < 1e-12
    assert tr.robots_in_consensus == M.robots_in_consensus(b, truth)
    assert abs(tr.f_score_quorum() - M.f_score_quorum(b, truth, q)) < 1e-12
    assert tr.fp_consensus() == int(np.count_nonzero(M.positive_consensus(b, q) & (truth == 0)))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_tracker_matches_reference(seed):
    """After random measurements and exchanges the tracker equals the reference functions."""
    rng = np.random.default_rng(seed)
    n, m, q = 5, 7, 4
    truth = (rng.random(m) < 0.3).astype(np.int8)
    b = np.zeros((n, m), dtype=np.int8)
    tr = M.BeliefTracker(b, truth, q, 0.0)
    t = 0.0
    for _ in range(40):
        t += float(rng.random())
        if rng.random() < 0.6:
            i, v = int(rng.integers(n)), int(rng.integers(m))
            old = int(b[i, v])
            b[i, v] = max(-1, min(1, old + int(rng.choice([-1, 1]))))
            tr.changed_one(i, v, old, t)
        else:
            i, j = rng.choice(n, 2, replace=False)
            oi, oj = b[i].copy(), b[j].copy()
            f = np.clip(oi + oj, -1, 1).astype(np.int8)
            b[i] = f
            b[j] = f
            tr.changed(int(i), oi, t)
            tr.changed(int(j), oj, t)
        assert_tracker_exact(tr, b, truth, q)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from(["fuse", "overwrite"]),
    st.sampled_from(["clip", "fork"]),
)
def test_tracker_matches_reference_under_every_belief_rule(seed, update, fusion):
    """The incremental tracker stays exact under the fork's rules too: a measurement that
    overwrites (a jump from 1 to 0 in one step) and the fork's asymmetric fusion (only one
    robot's row may change), the rules the simulator applies (patrol_env.sim.perception)."""
    from patrol_env.sim.perception import fuse, fuse_vectors, fuse_vectors_fork

    rng = np.random.default_rng(seed)
    n, m, q = 5, 7, 3
    truth = (rng.random(m) < 0.3).astype(np.int8)
    b = np.zeros((n, m), dtype=np.int8)
    tr = M.BeliefTracker(b, truth, q, 0.0)
    fuse_vec = fuse_vectors_fork if fusion == "fork" else fuse_vectors
    t = 0.0
    for _ in range(40):
        t += float(rng.random())
        if rng.random() < 0.6:
            i, v = int(rng.integers(n)), int(rng.integers(m))
            old = int(b[i, v])
            code = int(rng.choice([-1, 1]))
            b[i, v] = code if update == "overwrite" or fusion == "fork" else fuse(old, code)
            tr.changed_one(i, v, old, t)
        else:
            a, c = (int(x) for x in rng.choice(n, 2, replace=False))  # a initiates
            oa, oc = b[a].copy(), b[c].copy()
            f = fuse_vec(oa, oc)
            b[a] = f
            b[c] = f
            tr.changed(a, oa, t)
            tr.changed(c, oc, t)
        assert_tracker_exact(tr, b, truth, q)
        assert (tr.pos == np.count_nonzero(b == 1, axis=0)).all()


def test_tracker_consensus_time_and_error_integral():
    """Consensus time is the first time q robots equal S*; E is integrated sample-and-hold."""
    truth = np.array([1, 0], dtype=np.int8)
    b = np.zeros((2, 2), dtype=np.int8)
    tr = M.BeliefTracker(b, truth, 2, 0.0)
    for i, v, code, t in [(0, 0, 1, 1.0), (0, 1, -1, 2.0), (1, 0, 1, 3.0), (1, 1, -1, 4.0)]:
        old = int(b[i, v])
        b[i, v] = code
        tr.changed_one(i, v, old, t)
    assert tr.consensus_time == 4.0
    # E: 0.5 on [0,1), 0.375 on [1,2), 0.25 on [2,3), 0.125 on [3,4), 0 after
    assert abs(tr.time_avg_error(8.0) - (0.5 + 0.375 + 0.25 + 0.125) / 8.0) < 1e-12


def test_live_connectivity_matches_reference():
    """The simulator's live algebraic connectivity equals the reference function on its W."""
    import patrol_env

    env = patrol_env.make("office", n_robots=5, duration=1500.0)
    obs, infos = env.reset(seed=2)
    rng = np.random.default_rng(2)
    sim = env.unwrapped.sim
    checked = 0
    while env.agents:
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, _, _, _, infos = env.step(acts)
        ac, acn = (
            infos["robot_0"]["algebraic_connectivity"],
            infos["robot_0"]["algebraic_connectivity_normalized"],
        )
        assert abs(ac - M.algebraic_connectivity(sim.W)) < 1e-9
        assert abs(acn - M.algebraic_connectivity(sim.W, normalized=True)) < 1e-9
        checked += ac > 0
    assert checked > 0
