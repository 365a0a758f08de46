"""TorchRL's PettingZoo wrapper runs on the parallel env with action masks and the state."""

from __future__ import annotations

import importlib.util
import multiprocessing

import pytest

import patrol_env

if importlib.util.find_spec("torchrl") is None:
    pytest.skip(
        "torchrl not installed (optional: pip install 'patrol_env[marl]')", allow_module_level=True
    )


@pytest.fixture
def pettingzoo_lib():
    """torchrl.envs.libs.pettingzoo, imported here (not at collection): importing torchrl sets
    multiprocessing's global start method to "spawn" (torchrl/__init__.py), which would change
    how every later test's process pools start; the previous setting is restored after."""
    before = multiprocessing.get_start_method(allow_none=True)
    from torchrl.envs.libs import pettingzoo

    yield pettingzoo
    multiprocessing.set_start_method(before, force=True)


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
@pytest.mark.slow
def test_pettingzoo_wrapper_with_masks_and_state(obs_mode, pettingzoo_lib):
    """check_env_specs passes and a rollout keeps masked actions, flat infos and the state."""
    import torch
    from torchrl.envs.utils import check_env_specs

    par = patrol_env.make(
        "ring",
        n_robots=2,
        duration=150.0,
        obs_mode=obs_mode,
        max_vertices=24 if obs_mode == "graph" else None,
    )
    env = pettingzoo_lib.PettingZooWrapper(
        par, use_mask=True, categorical_actions=True, return_state=True
    )
    check_env_specs(env)
    td = env.rollout(30)
    assert td["state"].shape[-1] == par.state_space.shape[0]
    acts = td["robot", "action"]
    masks = td["robot", "action_mask"]
    chosen = masks.gather(-1, acts.long().unsqueeze(-1)).squeeze(-1)
    assert bool(chosen.all())  # every sampled action was allowed by its mask
    info = td["next", "robot", "info"]
    assert info["time_avg_idleness"].dtype == torch.float32
    assert bool((info["time"][1:, 0] >= info["time"][:-1, 0]).all())
