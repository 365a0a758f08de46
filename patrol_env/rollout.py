"""Run one episode of a policy and return its summary metrics."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def rollout(
    env: Any, policy: Any, seed: int | None = None, on_step: Callable[[Any], None] | None = None
) -> dict[str, Any]:
    """Reset ``env`` and ``policy`` with ``seed``, run to the end, return ``env.summary()``.

    ``policy`` follows the :mod:`baselines.base` protocol (``reset(env, seed)`` and
    ``act(observations, infos) -> actions``).  The summary gains ``seed``, ``algorithm`` (the
    policy's ``name``) and ``wall_time`` (seconds).

    A policy whose ``needs_observations`` attribute is False (every scripted baseline) runs with
    the env's ``step_mode = "light"``: no observation vectors and no per-step metrics dict are
    built, which roughly halves the episode time; the trajectories are the same.

    ``on_step(env)``, when given, is called after the reset and after every step (e.g. to draw
    frames: :func:`patrol_env.render.record_episode`); it must not change the episode.
    """
    t0 = time.perf_counter()
    base = env.unwrapped
    light = not getattr(policy, "needs_observations", True)
    mode = base.step_mode
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed=seed)
    if on_step is not None:
        on_step(env)
    try:
        if light:  # the policy reads only the view and infos' decision/goal flags
            base.step_mode = "light"
        while env.agents:
            obs, _, _, _, infos = env.step(policy.act(obs, infos))
            if on_step is not None:
                on_step(env)
    finally:
        base.step_mode = mode
    out = base.summary()
    out["seed"] = seed
    out["algorithm"] = getattr(policy, "name", type(policy).__name__)
    out["wall_time"] = time.perf_counter() - t0
    return out
