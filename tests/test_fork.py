"""Known answers of the ``fidelity="fork"`` quirks (docs/model.md, The fork preset), computed by hand.

The fork is Morphdust/patrolling_sim d643153 (docs/model.md, "The fork preset").  Legs are rest
to rest at v = 1 m/s, a = 0.5 m/s^2: a leg of L >= 2 m takes L + 2 s.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from gymnasium.utils import seeding

import baselines
import patrol_env
from patrol_env.config import FIDELITY_PRESETS, PRESET_FIELDS, ConfigError, PatrolConfig
from patrol_env.sim.perception import (
    Sensor,
    flip_table,
    fork_vertex_noise,
    fuse_fork,
    fuse_vectors_fork,
)
from tests.helpers import line_graph, run

#: the fork's motion is the ros preset's; hand-computed scenes switch it off explicitly
PLAIN = dict(
    turn_accel=0.0,
    goal_tolerance=0.0,
    interference_mode="none",
    blocking="none",
    start_jitter=0.0,
    message_delay=0.0,
)


def test_fork_preset_values_and_overrides():
    """fork = ros motion + 4 m / 5 s one-sided exchanges, next goal measured, overwrite, the
    fork's fusion, anomaly at 50 s; graph and ros keep 5 m / 30 s; explicit values win."""
    c = PatrolConfig(fidelity="fork")
    assert (c.comm_range, c.comm_timeout, c.anomaly_appear_time) == (4.0, 5.0, 50.0)
    assert (c.exchange_timers, c.sense_at, c.measurement_update, c.fusion) == (
        "robot",
        "next_goal",
        "overwrite",
        "fork",
    )
    assert c.reading_before_appear == "zero"
    ros = PatrolConfig(fidelity="ros")
    assert all(
        getattr(c, k) == getattr(ros, k)
        for k in ("turn_accel", "goal_tolerance", "interference_mode", "blocking")
    )
    for fid in ("graph", "ros"):
        g = PatrolConfig(fidelity=fid)
        assert (g.comm_range, g.comm_timeout, g.anomaly_appear_time) == (5.0, 30.0, 0.0)
        assert (g.exchange_timers, g.sense_at, g.measurement_update, g.fusion) == (
            "pair",
            "arrival",
            "fuse",
            "clip",
        )
    e = PatrolConfig(fidelity="fork", comm_range=5.0, fusion="clip")
    assert (e.comm_range, e.comm_timeout, e.fusion) == (5.0, 5.0, "clip")
    assert PatrolConfig.from_json(e.to_json()) == e
    g = c.replace(fidelity="graph", comm_timeout=7.0)
    assert (g.comm_range, g.comm_timeout, g.sense_at) == (5.0, 7.0, "arrival")
    assert set(PRESET_FIELDS) == set(FIDELITY_PRESETS["fork"])
    with pytest.raises(ConfigError, match="exchange_timers"):
        PatrolConfig(exchange_timers="one-sided")
    with pytest.raises(ConfigError, match="pass 0 explicitly"):
        PatrolConfig(fidelity="fork", anomaly_move_rate=1.0)
    assert PatrolConfig(fidelity="fork", anomaly_move_rate=1.0, anomaly_appear_time=0.0)


def test_fork_fusion_table():
    """three_val_pairwise_comp(own, other), fork:src/PatrolAgent.cpp:1087-1107, by hand
    (codes -1 = 0, 0 = 1/2, +1 = 1): the other's decided value wins."""
    table = {
        (-1, -1): -1,
        (-1, 0): -1,
        (-1, 1): 1,
        (0, -1): -1,
        (0, 0): 0,
        (0, 1): 1,
        (1, -1): -1,
        (1, 0): 1,
        (1, 1): 1,
    }
    for (own, other), want in table.items():
        assert fuse_fork(own, other) == want
    own, other = (
        np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1], np.int8),
        np.array([-1, 0, 1] * 3, np.int8),
    )
    assert fuse_vectors_fork(own, other).tolist() == [
        table[k] for k in zip(own.tolist(), other.tolist())
    ]
    assert fuse_vectors_fork(own, other).dtype == np.int8


def test_flip_table_and_per_vertex_sensor():
    """Three independent flips: p = 0.1, w = (0, 0.3), p_r = 0.2 by hand; a reading with flip
    probability 0 or 1 is certain, and only positive probabilities draw."""
    t = flip_table(0.1, (0.2,), (0.0, 0.3))
    assert t[0] == pytest.approx([0.26, 0.404], abs=1e-15)
    assert flip_table(0.1, (0.2, 0.0), None) == pytest.approx([0.26, 0.1])
    s = Sensor(flip_table(0.0, (0.0, 1.0), (0.0, 1.0)), np.random.default_rng(0))
    assert [s.read(0, 0, 0), s.read(0, 0, 1), s.read(1, 0, 0), s.read(1, 0, 1)] == [0, 1, 1, 0]
    # robot 1 on vertex 1: two flips of probability 1 cancel (1 + 1 - 2 = 0); only the two
    # readings of probability 1 drew
    assert s._k == 2


def test_vertex_noise_must_match_the_map():
    with pytest.raises(ConfigError, match="vertex_noise has 3 values"):
        patrol_env.make(
            line_graph([10.0]), n_robots=1, start_vertices=(0,), vertex_noise=(0.0, 0.1, 0.2)
        )
    with pytest.raises(ConfigError, match=r"vertex_noise\[1\]"):
        PatrolConfig(vertex_noise=(0.0, 1.5))


def two_robots(**kw):
    """Vertices 0 (x = 0), 1 (x = 10), 2 (x = 13); robot 0 at 1, robot 1 at 2, 3 m apart;
    both go to vertex 0; robot 0 always reads wrong (flip 1), robot 1 always right.  Both
    legs start at t = 0 with the same trapezoid, so the gap stays 3 m until robot 0 brakes at
    t = 10 and then shrinks: they stay within 4 m (and 5 m) for the whole 14 s episode."""
    opts = dict(
        fidelity="fork",
        n_robots=2,
        start_vertices=(1, 2),
        anomalies=(2,),
        anomaly_appear_time=0.0,
        robot_noise=(1.0, 0.0),
        action_mode="any",
        duration=14.0,
        **PLAIN,
    )
    opts.update(kw)
    env = patrol_env.make(line_graph([10.0, 3.0]), **opts)
    run(env, {"robot_0": [0, 2], "robot_1": [0]})
    return env.unwrapped.sim


def test_fork_beliefs_by_hand():
    """fork: at t = 0 robot 0 measures its goal 0 (truth 0, flipped: +1), robot 1 too (-1);
    the start vertices are not measured.  They are in range at t = 0 with every clock run
    out: robot 0 initiates (robot 1's -1 wins), then robot 1 initiates (equal: no change).
    Every robot re-initiates every 5 s: exchanges at 0, 5 and 10 by each robot (6).  At
    t = 12 robot 0 reaches 0 (no measurement of it) and measures its next goal 2 (truth 1,
    flipped: -1, overwriting 1/2)."""
    sim = two_robots()
    assert sim.beliefs.tolist() == [[-1, 0, -1], [-1, 0, 0]]
    assert [t for t, _, _ in sim.exchange_log] == [0.0, 0.0, 5.0, 5.0, 10.0, 10.0]
    assert sim.W[0, 1] == 6 and sim.n_exchanges == 6
    assert sim.last_exchange[0][1] == sim.last_exchange[1][0] == 10.0


def test_graph_rules_on_the_same_scene_by_hand():
    """The graph rules on the same scene: the start vertices are read at t = 0 (robot 0 reads
    vertex 1 as 1, robot 1 reads vertex 2 as 1), the pair exchanges at 0, 5, 10 (one timer:
    3 exchanges) with clip fusion, and robot 0 reads vertex 0 as 1 when it arrives at 12."""
    sim = two_robots(
        exchange_timers="pair", sense_at="arrival", measurement_update="fuse", fusion="clip"
    )
    assert sim.beliefs.tolist() == [[1, 1, 1], [0, 1, 1]]
    assert [t for t, _, _ in sim.exchange_log] == [0.0, 5.0, 10.0]
    # the fork's fusion alone: robot 0 initiates at t = 0 on [0, 1, 0] and [0, 0, 1]: the
    # union; one-sided timers alone: the same beliefs, every exchange twice
    assert two_robots(
        exchange_timers="pair", sense_at="arrival", measurement_update="fuse"
    ).beliefs.tolist() == [[1, 1, 1], [0, 1, 1]]
    one = two_robots(sense_at="arrival", measurement_update="fuse", fusion="clip")
    assert one.beliefs.tolist() == [[1, 1, 1], [0, 1, 1]] and one.n_exchanges == 6


def test_fork_fusion_lets_the_other_robots_value_win_in_an_exchange():
    """Vertices at x = 0, 10, 12; sense_at="arrival" with the fork's fusion and one-sided
    timers, comm_range 4.5 (explicit).  t = 0: robot 0 reads vertex 1 as 1 (flipped), robot 1
    reads vertex 2 as 1; they exchange (2 m): both [1/2, 1, 1].  Robot 1 reaches vertex 1 at
    t = 4 (2 m: 2 + 2 s) and reads it right (0).  At t = 5 robot 0 is at x = 10 - (5 - 1) = 6,
    4 m from robot 1: robot 0 initiates and robot 1's 0 wins over its 1 (clip would give
    1/2); robot 1's own exchange then changes nothing."""

    def scene(fusion):
        env = patrol_env.make(
            line_graph([10.0, 2.0]),
            fidelity="fork",
            n_robots=2,
            start_vertices=(1, 2),
            anomalies=(2,),
            anomaly_appear_time=0.0,
            robot_noise=(1.0, 0.0),
            sense_at="arrival",
            action_mode="any",
            comm_range=4.5,
            fusion=fusion,
            duration=6.0,
            **PLAIN,
        )
        run(env, {"robot_0": [0], "robot_1": [1, 2]})
        return env.unwrapped.sim

    sim = scene("fork")
    assert [t for t, _, _ in sim.exchange_log] == [0.0, 0.0, 5.0, 5.0]
    assert sim.beliefs.tolist() == [[0, -1, 1], [0, -1, 1]]
    assert scene("clip").beliefs.tolist() == [[0, 0, 1], [0, 0, 1]]


def test_overwrite_versus_fuse_from_the_generator_stream():
    """One robot, flip 0.5, shuttling 0 -> 1 -> 0 -> 1 on 10 m: it reads vertex 0 at t = 0,
    then 1, 0, 1 on arrival; the readings are the sensor's first uniforms in order (nothing
    else draws: no jitter, fixed anomaly at 1).  "fuse" clips the sum, "overwrite" keeps the
    last reading of each vertex."""

    def beliefs(update):
        env = patrol_env.make(
            line_graph([10.0]),
            n_robots=1,
            start_vertices=(0,),
            anomalies=(1,),
            noise=0.5,
            measurement_update=update,
            duration=100.0,
            **PLAIN,
        )
        run(env, {"robot_0": [1, 0, 1]}, seed=3)
        return env.unwrapped.sim.beliefs[0].tolist()

    rng, _ = seeding.np_random(3)
    u = rng.random(4)
    truth = [0, 1, 0, 1]  # vertices read: 0 at t = 0, then 1, 0, 1
    reads = [1 if (tr ^ int(x < 0.5)) else -1 for tr, x in zip(truth, u)]
    fused = [0, 0]
    for v, r in zip([0, 1, 0, 1], reads):
        fused[v] = max(-1, min(1, fused[v] + r))
    last = {v: r for v, r in zip([0, 1, 0, 1], reads)}
    assert beliefs("fuse") == fused
    assert beliefs("overwrite") == [last[0], last[1]]


def test_next_goal_is_not_measured_after_an_abandoned_leg():
    """Head-on on 100 m, robot 1 abandons its leg at 52.48 (no resend allowed) and decides
    again: the fork measures only after a goal reached (or at the start).  Measurements: the
    two start decisions, robot 0's at 102 and robot 1's at 104.48: four sensor draws."""
    env = patrol_env.make(
        line_graph([100.0]),
        n_robots=2,
        start_vertices=(0, 1),
        start_jitter=0.0,
        interference_mode="ros",
        anomalies=(0,),
        duration=106.0,
        interference_resend_limit=0,
        noise=0.5,
        sense_at="next_goal",
    )
    run(env, {"robot_0": [1, 0], "robot_1": [0, 0, 1]})
    sim = env.unwrapped.sim
    assert sim.aborted == [0, 1]
    assert sim.sensor._k == 4


def test_readings_before_the_appearance_are_zero_under_fork():
    """noise 1: at t = 0 the robot measures its goal 1 (truth 0 before 50 s).  "zero" (fork)
    reads 0 without a draw (belief 0, code -1); "sensor" flips it (belief 1)."""

    def first(rule):
        env = patrol_env.make(
            line_graph([10.0]),
            fidelity="fork",
            n_robots=1,
            start_vertices=(0,),
            anomalies=(1,),
            noise=1.0,
            reading_before_appear=rule,
            duration=1.0,
            **PLAIN,
        )
        run(env, {"robot_0": [1]})
        return env.unwrapped.sim.beliefs[0].tolist(), env.unwrapped.sim.sensor._k

    assert first("zero") == ([0, -1], 0)
    assert first("sensor") == ([0, 1], 1)
    assert PatrolConfig(fidelity="fork").reading_before_appear == "zero"
    assert PatrolConfig(fidelity="ros").reading_before_appear == "sensor"


def test_fork_anomaly_appears_at_50_s():
    env = patrol_env.make(
        line_graph([10.0]),
        fidelity="fork",
        n_robots=1,
        start_vertices=(0,),
        anomalies=(1,),
        duration=60.0,
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    assert sim.truth.tolist() == [0, 0]
    while sim.now < 50.0 and not sim.done:
        if sim.pending:
            for i in list(sim.pending):
                sim.decide(i, 1 - sim.vertex[i])
        sim.advance()
    assert sim.now >= 50.0 and sim.truth.tolist() == [0, 1]


@pytest.mark.parametrize("rules", list(itertools.product(("fuse", "overwrite"), ("clip", "fork"))))
def test_fork_episode_replicates_per_seed(rules):
    """Each combination of the new rules gives the same episode for the same seed."""
    upd, fus = rules

    def once(seed):
        env = patrol_env.make(
            "office", fidelity="fork", measurement_update=upd, fusion=fus, noise=0.1, duration=400.0
        )
        s = patrol_env.rollout(env, baselines.make("CR"), seed=seed)
        return s["avg_idleness"], s["exchanges"], s["f_score"]

    assert once(2) == once(2)


def test_live_metrics_stay_exact_in_a_fork_episode():
    """Overwrites, one-sided exchanges and the fork's fusion keep the incremental tracker equal
    to the reference functions on the final beliefs (noise 0.2, office, 600 s)."""
    from patrol_env.sim import metrics as M

    env = patrol_env.make("office", fidelity="fork", noise=0.2, duration=600.0)
    patrol_env.rollout(env, baselines.make("GBS"), seed=1)
    sim = env.unwrapped.sim
    b, truth, q = sim.beliefs, sim.truth, sim.q
    assert sim.tracker.totals() == M.belief_counts(b, truth)
    assert sim.tracker.f_score == pytest.approx(M.f_score(b, truth), abs=1e-12)
    assert sim.tracker.f_score_quorum() == pytest.approx(M.f_score_quorum(b, truth, q), abs=1e-12)
    assert sim.tracker.robots_in_consensus == M.robots_in_consensus(b, truth)
    assert sim.n_exchanges > 0 and truth.any()


def test_study_grid_runs_the_fork_exchanges():
    """``--grid fidelity=graph,ros,fork``: the jobs carry each preset's resolved exchange
    fields (the reference study no longer pins comm_range / comm_timeout, so ros stays 5 m /
    30 s and fork gets 4 m / 5 s)."""
    from patrol_env.study.spec import REFERENCE, StudySpec, preset

    d = preset("demo")
    d["grid"]["fidelity"] = ("graph", "ros", "fork")
    got = {
        (
            j.config["fidelity"],
            j.config["comm_range"],
            j.config["comm_timeout"],
            j.config["exchange_timers"],
            j.config["anomaly_appear_time"],
        )
        for j in StudySpec.from_dict(d).jobs()
    }
    assert got == {
        ("graph", 5.0, 30.0, "pair", 0.0),
        ("ros", 5.0, 30.0, "pair", 0.0),
        ("fork", 4.0, 5.0, "robot", 50.0),
    }
    assert "comm_range" not in REFERENCE and "comm_timeout" not in REFERENCE


def test_fork_weight_files_as_vertex_noise():
    """cumberland has 40 vertices: 0.05 everywhere, 0.2 at vertex 16, 0.4 at vertex 36; the
    reading of vertex 36 by a robot with the files' 0.05 flips with 0.4 + 0.05 - 2 * 0.02."""
    w = fork_vertex_noise(40)
    assert len(w) == 40 and w[16] == 0.2 and w[36] == 0.4
    assert sorted(set(w)) == [0.05, 0.2, 0.4] and w.count(0.05) == 38
    assert fork_vertex_noise(10) == (0.05,) * 10
    assert flip_table(0.0, (0.05,), w)[0][36] == pytest.approx(0.41)
    env = patrol_env.make("office", vertex_noise=fork_vertex_noise(40), robot_noise=(0.05,) * 8)
    assert env.unwrapped.config.vertex_noise[36] == 0.4
