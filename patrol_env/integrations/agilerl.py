"""The parallel env in the convention of PettingZoo's AgileRL tutorials.

    env = patrol_env.make("cumberland", n_robots=8, api="agilerl")

AgileRL's multi-agent algorithms (IPPO, MADDPG, MATD3, ...) read the action mask from the infos
and accept a plain ``Box`` observation, and take the action of an agent whose action the env
decides from ``infos[agent]["env_defined_actions"]``.  So, per agent:

* ``observation_space(agent)``: the flat ``observation`` ``Box((5m+1,), float32)`` of the
  parallel env (its table in :mod:`patrol_env.env`); observations are those vectors;
* ``infos[agent]["action_mask"]``: the parallel env's int8 mask (1 = valid goal);
* ``infos[agent]["env_defined_actions"]``: NaN for a robot at a decision point (the
  algorithm chooses), its current goal as a float for a robot that is travelling (the action
  the env applies whatever is given).  AgileRL reads NaN as "not env-defined", as it reads
  ``None``; a float in both cases keeps one dtype per key, which AgileRL's vectorised env
  needs (it types each info key's batch array by the first sub-env's value, so an int goal
  in one sub-env and ``None`` in another fail there);

plus the parallel env's own per-robot infos (``decision``, ``time``, ``elapsed``, ``vertex``,
``goal``) and, when the env is made with ``info_metrics="step"``, the team metrics.

``AgileRLParallelEnv(patrol_env.make(...), env_defined_actions=False)`` leaves that key out:
a travelling robot's mask allows its current goal only, so a masked policy picks it anyway.
AgileRL 2.58's MADDPG and MATD3 need this: with ``env_defined_actions`` they return the
replaced integer actions as the raw actions they store (``agilerl/algorithms/maddpg.py``
line 644, ``matd3.py`` line 692), and their critics then fail on the shape
(docs/training-libraries.md).

Everything else (agents, rewards, terminations, truncations, ``state()``, ``render()``,
``env.unwrapped``) is the parallel env's.  No AgileRL import is needed here.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from pettingzoo import ParallelEnv

NAN = float("nan")


class AgileRLParallelEnv(ParallelEnv):
    """A :class:`~patrol_env.env.PatrolEnv` with the mask in the infos (module docstring)."""

    def __init__(self, env, env_defined_actions: bool = True) -> None:
        mode = env.config.env.observation.mode
        if mode != "flat":
            raise ValueError(f'api="agilerl" needs the flat observation, not obs_mode={mode!r}')
        self.env = env
        #: whether the infos carry ``env_defined_actions`` (MADDPG and MATD3 need False)
        self.env_defined_actions = env_defined_actions
        self.metadata = env.metadata
        self.possible_agents = env.possible_agents
        self.render_mode = env.render_mode
        self.state_space = env.state_space
        self._obs_spaces = {a: env.observation_space(a)["observation"] for a in env.possible_agents}

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @property
    def unwrapped(self):
        return self.env

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space(agent)

    def _convert(self, obs, infos) -> tuple[dict, dict]:
        out_obs, out_infos = {}, {}
        for a in obs:
            o = obs[a]
            info = dict(infos[a])
            info["action_mask"] = o["action_mask"]
            if self.env_defined_actions:
                info["env_defined_actions"] = NAN if info["decision"] else float(info["goal"])
            out_obs[a] = o["observation"]
            out_infos[a] = info
        return out_obs, out_infos

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._convert(obs, infos)

    def step(self, actions: dict[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        obs, infos = self._convert(obs, infos)
        return obs, rewards, terms, truncs, infos

    def state(self):
        return self.env.state()

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()
