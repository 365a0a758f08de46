"""The native TorchRL env over the batched env: specs, masks and the batched env's data."""

from __future__ import annotations

import importlib.util
import multiprocessing

import numpy as np
import pytest

import patrol_env

if importlib.util.find_spec("torchrl") is None:
    pytest.skip(
        "torchrl not installed (optional: pip install 'patrol_env[marl]')", allow_module_level=True
    )


@pytest.fixture
def trl():
    """patrol_env.integrations.torchrl, imported here: importing torchrl sets multiprocessing's
    start method to "spawn" (torchrl/__init__.py); the previous setting is restored after."""
    before = multiprocessing.get_start_method(allow_none=True)
    from patrol_env.integrations import torchrl as mod

    yield mod
    multiprocessing.set_start_method(before, force=True)


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_check_env_specs_passes(trl, obs_mode):
    from torchrl.envs.utils import check_env_specs

    env = trl.PatrolTorchRLEnv(
        "ring",
        3,
        n_robots=2,
        duration=60.0,
        obs_mode=obs_mode,
        episode_metrics=("time_avg_idleness",),
    )
    check_env_specs(env)
    assert env.batch_size == (3,)
    assert env.full_action_spec["robot", "action"].shape == (3, 2)


@pytest.mark.slow
def test_rollout_matches_the_batched_env_across_resets(trl):
    """A random masked rollout with TorchRL's own partial resets gives, step by step, the
    rewards, observations, state and deciding flags of the batched env stepped with the same
    actions; chosen actions respect the masks; finished episodes report their metric."""
    import torch

    opts = dict(n_robots=3, duration=80.0, noise=0.1)
    env = trl.PatrolTorchRLEnv("office", 2, episode_metrics=("time_avg_idleness",), **opts)
    env.set_seed(3)
    torch.manual_seed(0)
    td = env.rollout(150, break_when_any_done=False)
    ref = patrol_env.make_batch("office", 2, **opts)  # same-step autoreset: same episodes
    obs, _ = ref.reset(seed=3)
    acts = td["robot", "action"].numpy()
    mask = td["robot", "action_mask"]
    chosen = mask.gather(-1, td["robot", "action"].unsqueeze(-1)).squeeze(-1)
    assert bool(chosen.all())
    ended = 0
    for t in range(acts.shape[1]):
        np.testing.assert_array_equal(td["robot", "observation"][:, t].numpy(), obs["observation"])
        np.testing.assert_array_equal(td["state"][:, t].numpy(), obs["state"])
        np.testing.assert_array_equal(td["robot", "deciding"][:, t, :, 0].numpy(), obs["deciding"])
        obs, rew, _, trunc, info = ref.step(acts[:, t])
        np.testing.assert_array_equal(
            td["next", "robot", "reward"][:, t, :, 0].numpy(), rew.astype(np.float32)
        )
        assert td["next", "done"][:, t, 0].numpy().tolist() == trunc.tolist()
        tai = td["next", "episode", "time_avg_idleness"][:, t, 0].numpy()
        if trunc.any():
            ended += int(trunc.sum())
            np.testing.assert_array_equal(
                tai[trunc], info["final_info"]["time_avg_idleness"][trunc].astype(np.float32)
            )
        assert (tai[~trunc] == -1.0).all()
    assert ended >= 2


def test_missing_extra_gives_a_clear_error(monkeypatch):
    import builtins
    import sys

    real = builtins.__import__

    def no_torchrl(name, *args, **kwargs):
        if name.startswith(("torchrl", "tensordict")):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "patrol_env.integrations.torchrl", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_torchrl)
    with pytest.raises(ImportError, match=r"patrol_env\[marl\]"):
        importlib.import_module("patrol_env.integrations.torchrl")


def _ring_env(trl):
    """Three ring episodes of two robots, 60 s each: about 15 steps per episode."""
    env = trl.PatrolTorchRLEnv("ring", 3, n_robots=2, duration=60.0)
    env.set_seed(1)
    return env


def _valid(td) -> bool:
    """Every chosen action is allowed by the mask it was chosen under."""
    act = td["robot", "action"].unsqueeze(-1)
    return bool(td["robot", "action_mask"].gather(-1, act).all())


def test_random_policy_built_before_the_first_reset_follows_the_live_mask(trl):
    """TorchRL's RandomPolicy samples from a clone of the action spec taken when it is built;
    the env updates the clone's mask every step, so a policy built before any reset still
    draws only valid goals over whole episodes (an invalid goal raises ActionError)."""
    from torchrl.envs.utils import RandomPolicy

    env = _ring_env(trl)
    policy = RandomPolicy(env.action_spec)
    td = env.rollout(60, policy, break_when_any_done=False)
    assert td["next", "done"].any(-2).all()  # every episode ended at least once
    assert _valid(td)


def test_rand_step_runs_a_full_episode(trl):
    env = trl.PatrolTorchRLEnv("ring", 1, n_robots=2, duration=60.0)
    env.set_seed(1)
    td = env.reset()
    for steps in range(1, 200):  # noqa: B007
        td = env.rand_step(td)
        assert _valid(td)
        if td["next", "done"].all():
            break
        td = env.step_mdp(td)
    assert td["next", "done"].all() and steps > 5


def test_policy_less_collector_respects_the_masks(trl):
    """A Collector without a policy (TorchRL's RandomPolicy over the env's action spec)
    collects across episode ends and TorchRL's partial resets."""
    from torchrl.collectors import Collector

    env = _ring_env(trl)
    col = Collector(env, None, frames_per_batch=90, total_frames=180)
    batches = list(col)
    col.shutdown()
    assert len(batches) == 2
    for td in batches:
        assert _valid(td)
    assert sum(int(td["next", "done"].sum()) for td in batches) >= 3


def test_step_output_needs_no_completion_by_torchrl(trl):
    """The env skips EnvBase._step_proc_data (without run_type_checks): on its step outputs,
    before and at episode ends, TorchRL's own processing would change nothing."""
    import torch
    from torchrl.envs import EnvBase

    env = _ring_env(trl)
    torch.manual_seed(0)
    td = env.reset()
    ends = 0
    for _ in range(40):
        td = env.rand_action(td)
        out = env._step(td)
        ref = EnvBase._step_proc_data(env, out.clone())
        assert set(ref.keys(True, True)) == set(out.keys(True, True))
        for key in ref.keys(True, True):
            assert ref[key].shape == out[key].shape and ref[key].dtype == out[key].dtype, key
            assert torch.equal(ref[key], out[key]), key
        ends += int(out["done"].sum())
        td = env.maybe_reset(env.step_mdp(td.set("next", out)))
    assert ends >= 2


def _twin_collections(trl, obs_mode: str, devices=None):
    """Collector batches over the env and over a twin that takes TorchRL's own step,
    ``step_mdp`` and ``maybe_reset`` (EnvBase._step_and_maybe_reset), with the same seeds
    and the same seeded random masked policy; episodes of 3 robots on office that end at
    different steps (TorchRL's partial resets).  ``devices``: instead, the env built with
    each of these two ``device`` arguments."""
    import torch
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import EnvBase

    class Pick(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.gen = torch.Generator().manual_seed(5)

        def forward(self, mask):
            return (torch.rand(mask.shape, generator=self.gen) * mask).argmax(-1)

    class TorchRLStep(trl.PatrolTorchRLEnv):
        _step_and_maybe_reset = EnvBase._step_and_maybe_reset

    out = []
    if devices is None:
        twins = [(trl.PatrolTorchRLEnv, {}), (TorchRLStep, {})]
    else:
        twins = [(trl.PatrolTorchRLEnv, {"device": d}) for d in devices]
    for cls, kw in twins:
        env = cls(
            "office",
            3,
            n_robots=3,
            duration=90.0,
            obs_mode=obs_mode,
            episode_metrics=("time_avg_idleness",),
            **kw,
        )
        env.set_seed(2)
        policy = TensorDictModule(
            Pick(), in_keys=[("robot", "action_mask")], out_keys=[("robot", "action")]
        )
        col = Collector(
            env,
            policy,
            frames_per_batch=3 * 40,
            total_frames=3 * 40 * 3,
            auto_register_policy_transforms=False,
        )
        out.append([td.clone() for td in col])
        col.shutdown()
    return out


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_one_pass_step_gives_torchrls_step_mdp_and_resets(trl, obs_mode):
    """The env's own step_and_maybe_reset (the step, step_mdp and maybe_reset in one pass)
    gives a Collector the very batches TorchRL's generic path gives: every key, shape, dtype
    and value, across episode ends and partial resets."""
    import torch

    ours, ref = _twin_collections(trl, obs_mode)
    ends = 0
    for a, b in zip(ours, ref, strict=True):
        keys = set(b.keys(True, True))
        assert set(a.keys(True, True)) == keys
        for key in keys:
            assert a[key].shape == b[key].shape and a[key].dtype == b[key].dtype, key
            assert torch.equal(a[key], b[key]), key
        done = b["next", "done"][..., 0]
        ends += int(done.sum())
        assert not bool(done.all(0).any())  # the episodes end at different steps
    assert ends >= 4


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_device_less_default_collects_what_a_cpu_env_collects(trl, obs_mode):
    """The env has no device by default (so that a Collector built without ``device=`` does
    not cast its carrier to the env's device every step): its tensors are CPU tensors, and a
    Collector gives the batches of the env built with ``device="cpu"``, every key, dtype and
    value, across partial resets."""
    import torch

    assert trl.PatrolTorchRLEnv("ring", 2, n_robots=2).device is None
    bare, cpu = _twin_collections(trl, obs_mode, devices=(None, "cpu"))
    for a, b in zip(bare, cpu, strict=True):
        keys = set(b.keys(True, True))
        assert set(a.keys(True, True)) == keys
        for key in keys:
            assert a[key].device == torch.device("cpu"), key
            assert a[key].shape == b[key].shape and a[key].dtype == b[key].dtype, key
            assert torch.equal(a[key], b[key]), key
    assert sum(int(td["next", "done"].sum()) for td in bare) >= 4


def test_next_root_is_new_containers_over_the_steps_tensors(trl):
    """The next root of step_and_maybe_reset shares the step's tensors but none of its
    tensordicts (so a reset writing into the root's containers cannot reach the step kept by
    a collector), and carries no reward, done-reset or "next" entries of the step before."""
    import torch

    env = _ring_env(trl)
    torch.manual_seed(0)
    td = env.reset()
    for _ in range(30):
        td = env.rand_action(td)
        step, root = env.step_and_maybe_reset(td)
        nxt = step["next"]
        assert root is not step and root["robot"] is not nxt["robot"]
        assert root["robot"] is not step["robot"]
        assert "next" not in root.keys() and ("robot", "reward") not in root.keys(True)
        if not bool(nxt["done"].any()):
            assert root["robot", "observation"] is nxt["robot", "observation"]
            assert root["state"] is nxt["state"]
        td = root
