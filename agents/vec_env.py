"""Several decision-view episodes stepped in one process: an SB3 ``VecEnv`` with action masks.

A decision of :class:`agents.PatrolDecisionEnv` costs tens of microseconds, so
``SubprocVecEnv``'s process round trip per step costs more than the step (docs/performance.md,
Where the time goes).  :class:`PatrolVecEnv` keeps ``n_envs`` decision views in
the calling process and steps them one after the other, like SB3's ``DummyVecEnv`` (which it
extends: seeding, ``get_attr``/``env_method``, auto-reset with ``terminal_observation`` and
``TimeLimit.truncated`` infos are the same), but

* observations go into one preallocated ``(n_envs, obs_dim)`` float32 buffer, returned as a copy
  (no deep copy of a dict of buffers);
* the infos the views return are fresh dicts each step, so they are passed on without a deep copy;
* ``action_masks()`` gives the stacked ``(n_envs, m)`` bool masks of the robots being served
  (what sb3-contrib's ``MaskablePPO`` reads through ``env_method("action_masks")``, which is
  answered from the same buffer).

    from agents.vec_env import PatrolVecEnv
    venv = PatrolVecEnv(4, map="office", n_robots=4, seed=0)
    model = MaskablePPO("MlpPolicy", venv)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.decision_env import PatrolDecisionEnv


class PatrolVecEnv(DummyVecEnv):
    """``n_envs`` :class:`PatrolDecisionEnv` stepped in this process (see the module docstring).

    Args:
        n_envs: number of episodes stepped side by side (>= 1).
        seed: seeds the first reset of env k with ``seed + k`` (None: unseeded).
        **kwargs: passed to every :class:`PatrolDecisionEnv` (``map``, env options, ...).
    """

    def __init__(self, n_envs: int, seed: int | None = None, **kwargs: Any) -> None:
        if not isinstance(n_envs, int) or isinstance(n_envs, bool) or n_envs < 1:
            raise ValueError(f"PatrolVecEnv: n_envs={n_envs!r} must be an integer >= 1")
        super().__init__([lambda: PatrolDecisionEnv(**kwargs) for _ in range(n_envs)])
        shape = self.observation_space.shape
        self._obs = np.zeros((n_envs, *shape), dtype=np.float32)
        self._masks = np.zeros((n_envs, self.action_space.n), dtype=bool)
        if seed is not None:
            self.seed(seed)

    def _save(self, k: int, obs: np.ndarray) -> None:
        self._obs[k] = obs
        self._masks[k] = self.envs[k].unwrapped.mask_view()

    def reset(self) -> np.ndarray:
        for k, env in enumerate(self.envs):
            opts = {"options": self._options[k]} if self._options[k] else {}
            obs, self.reset_infos[k] = env.reset(seed=self._seeds[k], **opts)
            self._save(k, obs)
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_wait(self):
        rews = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = []
        for k, env in enumerate(self.envs):
            obs, rews[k], term, trunc, info = env.step(self.actions[k])
            done = term or trunc
            dones[k] = done
            info["TimeLimit.truncated"] = trunc and not term
            if done:
                info["terminal_observation"] = obs
                obs, self.reset_infos[k] = env.reset()
            self._save(k, obs)
            infos.append(info)
        return self._obs.copy(), rews, dones, infos

    def action_masks(self) -> np.ndarray:
        """(n_envs, m) bool: the valid goals of the robot each env is serving (a copy)."""
        return self._masks.copy()

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        if method_name == "action_masks" and not method_args and not method_kwargs:
            return list(self._masks[self._get_indices(indices)])
        return super().env_method(method_name, *method_args, indices=indices, **method_kwargs)
