"""Run one episode of a policy and return its summary metrics."""

from __future__ import annotations

import time
from typing import Any


def rollout(env: Any, policy: Any, seed: int | None = None) -> dict[str, Any]:
    """Reset ``env`` and ``policy`` with ``seed``, run to the end, return ``env.summary()``.

    ``policy`` follows the :mod:`baselines.base` protocol (``reset(env, seed)`` and
    ``act(observations, infos) -> actions``).  The summary gains ``seed``, ``algorithm`` (the
    policy's ``name``) and ``wall_time`` (seconds).
    """
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed=seed)
    while env.agents:
        obs, _, _, _, infos = env.step(policy.act(obs, infos))
    out = env.unwrapped.summary()
    out["seed"] = seed
    out["algorithm"] = getattr(policy, "name", type(policy).__name__)
    out["wall_time"] = time.perf_counter() - t0
    return out
