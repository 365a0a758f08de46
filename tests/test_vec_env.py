"""agents.vec_env.PatrolVecEnv: the same transitions as SB3's DummyVecEnv, masks batched."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from agents.decision_env import PatrolDecisionEnv  # noqa: E402
from agents.vec_env import PatrolVecEnv  # noqa: E402

KW = dict(map="office", n_robots=3, duration=120.0)


@pytest.mark.slow
def test_same_transitions_as_dummy_vec_env():
    ours = PatrolVecEnv(3, seed=5, **KW)
    ref = DummyVecEnv([lambda: PatrolDecisionEnv(**KW) for _ in range(3)])
    ref.seed(5)
    o1, o2 = ours.reset(), ref.reset()
    rng = np.random.default_rng(0)
    dones_seen = 0
    for _ in range(400):
        masks = ours.action_masks()
        ref_masks = np.stack(ref.env_method("action_masks"))
        assert np.array_equal(masks, ref_masks)
        assert np.array_equal(np.stack(ours.env_method("action_masks")), masks)
        np.testing.assert_array_equal(o1, o2)
        acts = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        o1, r1, d1, i1 = ours.step(acts)
        o2, r2, d2, i2 = ref.step(acts)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2):
            assert a.keys() == b.keys() and a["robot"] == b["robot"]
            if "terminal_observation" in a:
                np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
        dones_seen += int(d1.sum())
    assert dones_seen > 0  # auto-reset was exercised


def test_bad_size_and_maskable_ppo_accepts_it():
    with pytest.raises(ValueError, match="n_envs"):
        PatrolVecEnv(0, **KW)
    sb3c = pytest.importorskip("sb3_contrib")
    venv = PatrolVecEnv(2, seed=0, **KW)
    model = sb3c.MaskablePPO(
        "MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu"
    )
    model.learn(total_timesteps=32)
    obs = venv.reset()
    act, _ = model.predict(obs, action_masks=venv.action_masks())
    assert all(venv.action_masks()[k, a] for k, a in enumerate(act))


@pytest.mark.slow
def test_train_uses_it_and_learns_what_dummy_vec_env_learns(tmp_path):
    """train(n_envs=2) runs MaskablePPO through PatrolVecEnv (the default vec env) for a few
    hundred decisions on a small map: the same transitions and seeds as SB3's DummyVecEnv give
    the same network weights and the same episode statistics."""
    pytest.importorskip("sb3_contrib")
    import torch

    from agents.train import TrainConfig, make_venv, train

    venv = make_venv("ring", {"n_robots": 2, "duration": 60.0}, {}, 2, 0)
    assert isinstance(venv.venv, PatrolVecEnv)
    venv.close()
    small = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}}
    runs = {}
    for kind in ("patrol", "dummy"):
        cfg = TrainConfig(
            map="ring",
            n_robots=2,
            timesteps=256,
            n_envs=2,
            vec_env=kind,
            env_options={"duration": 60.0},
            ppo=small,
            checkpoint_every=0,
        )
        res = train(cfg, tmp_path / kind, progress=False, tensorboard=False)
        assert res.timesteps == 256
        runs[kind] = res
    import sb3_contrib

    a, b = (
        sb3_contrib.MaskablePPO.load(runs[k].model_path, device="cpu").policy.state_dict()
        for k in ("patrol", "dummy")
    )
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    logs = [(tmp_path / k / "logs" / "progress.csv").read_text() for k in ("patrol", "dummy")]
    assert "rollout/ep_rew_mean" in logs[0].splitlines()[0]
    assert runs["patrol"].last_metrics == runs["dummy"].last_metrics != {}
    with pytest.raises(ValueError, match="vec_env"):
        TrainConfig(map="ring", n_robots=2, timesteps=64, vec_env="threads")
