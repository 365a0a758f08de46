"""The average-idleness term of MAPPO training (agents/mappo_reward.py), rebuilt by hand from
the simulator's visit log, and a short MAPPO run that pays it."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import patrol_env
from agents.mappo_reward import MIN_REFERENCE_TIME, IntervalBonus


def drive(batch, obs, rng):
    """One batched step with a uniformly random allowed goal for every deciding robot."""
    mask = obs["action_mask"]
    acts = np.zeros(mask.shape[:2], dtype=np.int64)
    for b in range(mask.shape[0]):
        for i in range(mask.shape[1]):
            acts[b, i] = rng.choice(np.flatnonzero(mask[b, i]))
    return batch.step(acts)


def closing_visits(log, start: int) -> list[int]:
    """The vertices of ``log[start:]`` entries that close a revisit interval (the vertex was
    visited by an earlier entry of the episode's log)."""
    seen = {v for _, _, v in log[:start]}
    out = []
    for _, _, v in log[start:]:
        if v in seen:
            out.append(v)
        seen.add(v)
    return out


def test_bonus_and_reference_by_hand():
    w = 0.7
    batch = patrol_env.make_batch("ring", 2, n_robots=3, duration=2000.0, record_trajectories=True)
    obs, _ = batch.reset(seed=3)
    bonus = IntervalBonus(batch, w)
    m, s = batch.envs[0].n_vertices, batch.envs[0].config.idleness_scale
    rng = np.random.default_rng(0)
    # before a reference exists, nothing is paid; young episodes do not set one
    obs, *_ = drive(batch, obs, rng)
    assert bonus.step(np.zeros(2, bool)).tolist() == [0.0, 0.0]
    bonus.end_batch()
    assert bonus.reference is None
    ref = 10.0 + np.arange(batch.V, dtype=float)
    bonus.reference = ref.copy()
    paid_any = False
    while batch.envs[0].sim.now < MIN_REFERENCE_TIME:
        lens = [len(e.sim.visits.visit_log) for e in batch.envs]
        obs, _, _, trunc, _ = drive(batch, obs, rng)
        got = bonus.step(trunc)
        for k, env in enumerate(batch.envs):
            vs = closing_visits(env.sim.visits.visit_log, lens[k])
            want = w / (m * s * s) * sum(ref[v] ** 2 for v in vs)
            assert got[k] == pytest.approx(want, rel=1e-12, abs=0.0)
            paid_any |= bool(vs)
    assert paid_any
    # the reference: each old-enough episode's t / max(c_v, 1), averaged with the previous
    g = []
    for env in batch.envs:
        log, t = env.sim.visits.visit_log, float(env.sim.now)
        c = np.zeros(batch.V)
        for v in closing_visits(log, 0):
            c[v] += 1
        g.append(t / np.maximum(c, 1.0))
    bonus.end_batch()
    assert bonus.reference == pytest.approx(0.5 * (ref + np.mean(g, axis=0)), rel=1e-12)


def test_an_episode_that_ends_pays_nothing_in_its_last_step():
    batch = patrol_env.make_batch("ring", 1, n_robots=2, duration=60.0, record_trajectories=True)
    obs, _ = batch.reset(seed=0)
    bonus = IntervalBonus(batch, 1.0)
    bonus.reference = np.full(batch.V, 50.0)
    m, s = batch.envs[0].n_vertices, batch.envs[0].config.idleness_scale
    rng = np.random.default_rng(1)
    ended = False
    while not ended:
        obs, _, _, trunc, _ = drive(batch, obs, rng)
        got = bonus.step(trunc)
        ended = bool(trunc[0])
    assert got.tolist() == [0.0]
    # the next episode is paid from its own counts, from its first step on
    paid = 0
    for _ in range(12):
        start = len(batch.envs[0].sim.visits.visit_log)
        obs, _, _, trunc, _ = drive(batch, obs, rng)
        vs = closing_visits(batch.envs[0].sim.visits.visit_log, start)
        assert bonus.step(trunc)[0] == pytest.approx(len(vs) * 50.0**2 / (m * s * s))
        paid += len(vs)
    assert paid > 0


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_bad_weight_is_refused(bad):
    batch = patrol_env.make_batch("ring", 1, n_robots=2, duration=60.0)
    batch.reset(seed=0)
    with pytest.raises(ValueError, match="weight"):
        IntervalBonus(batch, bad)
    if importlib.util.find_spec("torch") is not None:
        from agents.mappo import MappoConfig

        with pytest.raises(ValueError, match="reward_interval_weight"):
            MappoConfig(reward_interval_weight=bad)


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("torchrl") is None, reason="torchrl not installed (marl extra)"
)
def test_mappo_trains_with_the_term(tmp_path):
    """A short MAPPO run with the term on the honest observation: it trains, and the reward
    rate it logs is the idleness reward's plus the term's (larger than without the term once
    the reference exists)."""
    import multiprocessing

    before = multiprocessing.get_start_method(allow_none=True)
    try:
        from agents import mappo

        def cfg(w):
            return mappo.MappoConfig(
                map="ring",
                n_robots=3,
                env_options={"duration": 900.0, "obs_knowledge": "channels"},
                obs="graph",
                num_envs=2,
                steps=64,
                epochs=1,
                minibatch=32,
                hidden=8,
                rounds=1,
                critic_hidden=16,
                minutes=None,
                max_frames=2 * 64 * 8,
                seed=2,
                reward_interval_weight=w,
            )

        on = mappo.train_mappo(cfg(1.0), tmp_path / "on")
        off = mappo.train_mappo(cfg(0.0), tmp_path / "off")
    finally:
        multiprocessing.set_start_method(before, force=True)
    assert on["frames"] == off["frames"] == 2 * 64 * 8
    assert all(np.isfinite(r["loss_actor"]) and r["actor_trained"] for r in on["rows"])
    # the first batch is identical (no reference yet), later ones pay the term
    assert on["rows"][0]["reward_rate"] == pytest.approx(off["rows"][0]["reward_rate"])
    assert on["rows"][-1]["reward_rate"] > off["rows"][-1]["reward_rate"]
