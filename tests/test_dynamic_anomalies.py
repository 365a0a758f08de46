"""Dynamic anomalies (sim/anomalies.py) and the detection metrics (sim/detection.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import baselines
import patrol_env
from patrol_env.config import PatrolConfig
from patrol_env.sim.anomalies import build_schedule, truth_at
from patrol_env.sim.detection import DetectionTracker
from tests.helpers import line_graph, run

RING = [[(v - 1) % 10, (v + 1) % 10] for v in range(10)]


# ---- config ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"anomaly_move_rate": -1.0}, "anomaly_move_rate"),
        ({"anomaly_schedule": ((0.0, 1, 1),)}, "anomaly_schedule"),
        ({"anomaly_schedule": ((5.0, 1, 2),)}, "anomaly_schedule"),
        ({"anomaly_schedule": ((5.0, 1, 1),), "anomaly_vanish_rate": 1.0}, "one or the other"),
        (
            {"anomaly_move_rate": 1.0, "anomaly_on_time": 10.0, "anomaly_off_time": 5.0},
            "anomaly_on_time",
        ),
        ({"anomaly_appear_rate": 1.0, "anomaly_appear_time": 10.0}, "anomaly_appear_time"),
    ],
)
def test_bad_dynamic_config_is_rejected(kw, match):
    with pytest.raises(ValueError, match=match):
        PatrolConfig(**kw)


def test_schedule_round_trip_and_map_check():
    cfg = PatrolConfig(anomaly_schedule=[[5, 1, 0], [7.5, 2, 1]])
    assert cfg.anomaly_schedule == ((5.0, 1, 0), (7.5, 2, 1))
    assert PatrolConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ValueError, match="vertex 9"):
        PatrolConfig(n_robots=2, anomaly_schedule=((5.0, 9, 1),)).check_against(4, "line")


# ---- the random process ------------------------------------------------------------------------


def counts(seeds: int, **rates) -> list[list]:
    cfg = PatrolConfig(**rates)
    return [build_schedule(cfg.world, RING, (0,), np.random.default_rng(s)) for s in range(seeds)]


def test_static_config_draws_nothing():
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    assert build_schedule(PatrolConfig().world, RING, (0,), rng) == []
    assert rng.bit_generator.state == state


def test_move_rate_gives_poisson_moves():
    """6 moves per hour, one anomaly on a ring (always a free neighbour): 400 hours give a
    Poisson(2400) number of moves (within 4 sigma); every move is off + on at a neighbour."""
    scheds = counts(400, anomaly_move_rate=6.0)
    moves = 0
    for s in scheds:
        assert len(s) % 2 == 0
        for off, on in zip(s[::2], s[1::2]):
            assert off[0] == on[0] and off[2] == 0 and on[2] == 1
            assert on[1] in RING[off[1]]
            moves += 1
    assert abs(moves - 2400) <= 4 * math.sqrt(2400)


def test_vanish_rate_gives_exponential_lifetimes():
    """2 per hour: the anomaly is gone within the hour with probability 1 - e^-2."""
    scheds = counts(1000, anomaly_vanish_rate=2.0)
    gone = sum(1 for s in scheds if s)
    p = 1 - math.exp(-2.0)
    assert all(len(s) <= 1 for s in scheds)
    assert abs(gone - 1000 * p) <= 4 * math.sqrt(1000 * p * (1 - p))


def test_appear_rate_and_truth_reference():
    scheds = counts(400, anomaly_appear_rate=3.0)
    n = sum(len(s) for s in scheds)
    assert abs(n - 1200) <= 4 * math.sqrt(1200)
    s = max(scheds, key=len)
    final = truth_at((0,), s, 10, 3600.0)
    assert final.sum() == 1 + len(s) and all(c[2] == 1 for c in s)


# ---- the simulator follows the schedule ----------------------------------------------------------


def test_truth_follows_the_schedule_and_is_recorded():
    """RAND on office with appear/vanish/move rates: at every step S* equals the reference
    truth of the drawn schedule; the truth log is the initial anomaly plus every change; the
    schedule depends on the seed only (the same for another algorithm)."""
    kw = dict(
        n_robots=4,
        duration=1800.0,
        anomaly_appear_rate=12.0,
        anomaly_vanish_rate=6.0,
        anomaly_move_rate=12.0,
    )
    env = patrol_env.make("office", **kw)
    pol = baselines.make("RAND")
    obs, infos = env.reset(seed=4)
    pol.reset(env, seed=4)
    sim = env.unwrapped.sim
    init = sim.anomalies
    assert len(sim.schedule) > 3
    while env.agents:
        assert np.array_equal(sim.truth, truth_at(init, sim.schedule, sim.m, sim.now))
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
    s = env.unwrapped.summary()
    want = [[0.0, v, 1] for v in init] + [list(c) for c in sim.schedule]
    assert s["truth_changes"] == want
    assert s["anomaly_onsets"] == sum(1 for c in want if c[2] == 1)
    for e in s["anomaly_episodes"]:  # every detection time lies inside its episode
        span = (e["end"] if e["end"] is not None else s["time"]) - e["onset"]
        for key in ("reading", "consensus"):
            assert e[key] is None or 0.0 <= e[key] <= span
        assert (e["lost"] is not None) <= bool(e["held_at_end"])
    other = patrol_env.make("office", **kw)
    patrol_env.rollout(other, baselines.make("CR"), seed=4)
    assert other.unwrapped.sim.schedule == sim.schedule


# ---- detection: hand-computed ------------------------------------------------------------------
# One robot (q = 1) on a 10 m edge 0-1, going 0 -> 1 -> 0 -> 1 -> 0: arrivals at 12.2,
# 24.4 + pi, 36.6 + 2 pi, 48.8 + 3 pi (tests/test_core.py).


def test_detection_times_by_hand():
    env = patrol_env.make(
        line_graph([10.0]),
        n_robots=1,
        start_vertices=(0,),
        anomalies=(1,),
        interference_mode="none",
        duration=70.0,
        start_jitter=0.0,
        decision_delay=0.2,
        anomaly_schedule=((20.0, 1, 0), (50.0, 0, 1)),
    )
    run(env, {"robot_0": [1, 0, 1, 0, 1]})
    s = env.unwrapped.summary()
    e1, e2 = s["anomaly_episodes"]
    # vertex 1 anomalous on [0, 20): read (and consensus, q = 1) at the arrival 12.2; the
    # consensus outlives the anomaly until the re-reading at 36.6 + 2 pi makes the belief 1/2
    assert (e1["vertex"], e1["onset"], e1["end"]) == (1, 0.0, 20.0)
    assert e1["reading"] == pytest.approx(12.2) and e1["consensus"] == pytest.approx(12.2)
    assert e1["held_at_end"] and e1["lost"] == pytest.approx(16.6 + 2 * math.pi)
    # vertex 0 anomalous from 50: read at 48.8 + 3 pi; its belief was 0 (two negative readings)
    # so the reading only makes it 1/2: no consensus before the end
    assert (e2["vertex"], e2["onset"], e2["end"]) == (0, 50.0, None)
    assert e2["reading"] == pytest.approx(48.8 + 3 * math.pi - 50.0)
    assert e2["consensus"] is None
    assert s["detect_reading_fraction"] == 1.0
    assert s["detect_reading_time"] == pytest.approx((12.2 + 3 * math.pi - 1.2) / 2)
    assert s["detect_consensus_fraction"] == 0.5
    assert s["detect_consensus_time"] == pytest.approx(12.2)
    assert s["consensus_loss_time"] == pytest.approx(16.6 + 2 * math.pi)
    assert (s["stale_consensus_episodes"], s["consensus_loss_pending"]) == (1, 0)
    assert s["false_alarms"] == 0 and s["false_alarm_rate"] == 0.0


def test_intermittent_anomalies_make_one_episode_per_on_period():
    """on 100 s / off 50 s from t = 0 over 400 s: episodes [0, 100), [150, 250), [300, end)."""
    env = patrol_env.make(
        "office", n_robots=3, duration=400.0, anomaly_on_time=100.0, anomaly_off_time=50.0
    )
    s = patrol_env.rollout(env, baselines.make("CR"), seed=0)
    v = s["anomalies"][0]
    assert [(e["vertex"], e["onset"], e["end"]) for e in s["anomaly_episodes"]] == [
        (v, 0.0, 100.0),
        (v, 150.0, 250.0),
        (v, 300.0, None),
    ]
    assert s["truth_changes"] == [
        [0.0, v, 1],
        [100.0, v, 0],
        [150.0, v, 1],
        [250.0, v, 0],
        [300.0, v, 1],
    ]


def test_false_alarm_by_hand():
    """Noise 1 (every reading flipped): the start reading of free vertex 0 is a positive belief
    of the only robot, a false-alarm consensus at t = 0; the anomaly at 1 is read as 0."""
    env = patrol_env.make(
        line_graph([10.0]),
        n_robots=1,
        start_vertices=(0,),
        anomalies=(1,),
        interference_mode="none",
        duration=1800.0,
        noise=1.0,
        start_jitter=0.0,
        decision_delay=0.2,
    )
    run(env, {"robot_0": [1]})
    s = env.unwrapped.summary()
    assert s["false_alarm_log"] == [[0.0, 0]]
    # the summary is taken at the arrival (t = 12.2): the rate is per hour simulated so far
    assert s["false_alarms"] == 1 and s["false_alarm_rate"] == pytest.approx(3600.0 / 12.2)
    assert s["detect_reading_fraction"] == 0.0 and s["detect_reading_time"] is None
    m = env.unwrapped.sim.metrics()
    assert m["false_alarms"] == 1 and m["anomaly_onsets"] == 1


def test_tracker_consensus_held_at_onset_counts_zero():
    """An anomaly appearing where positive consensus is already held is detected at once."""
    d = DetectionTracker(np.zeros(3, dtype=np.int8))
    d.consensus(1.0, 2, True)  # a false alarm at 2 ...
    d.truth(5.0, np.array([0, 0, 1]))  # ... then the anomaly appears there
    d.consensus(9.0, 2, False)
    d.truth(12.0, np.array([0, 0, 0]))
    ep = d.episodes[0]
    assert ep["consensus"] == 0.0 and ep["held_at_end"] is False and ep["lost"] is None
    assert d.false_alarm_log == [(1.0, 2)]


def test_tracker_listener_matches_positive_consensus():
    """Through a whole noisy episode the vertices the detection tracker holds as positive
    consensus are exactly those with >= q robots holding 1."""
    env = patrol_env.make("office", n_robots=5, noise=0.2, duration=900.0)
    pol = baselines.make("GBS")
    obs, infos = env.reset(seed=2)
    pol.reset(env, seed=2)
    sim = env.unwrapped.sim
    while env.agents:
        pos = set(np.flatnonzero((sim.beliefs == 1).sum(axis=0) >= sim.q).tolist())
        assert sim.detection.held == pos
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
