"""A native RLlib multi-agent env (new API stack): only the robots that decide are observed.

    from patrol_env.integrations.rllib import PatrolRLlibEnv, masked_ppo_config
    config = masked_ppo_config({"map": "cumberland", "n_robots": 8})   # PPO, one shared policy
    algo = config.build_algo()
    print(algo.train()["env_runners"]["episode_return_mean"])

Needs the optional ``rllib`` extra (``pip install 'patrol_env[rllib]'``: ``ray[rllib]``).

RLlib's convention for agents that act at different times: a step's observations hold the agents
that must act next, and the env is given actions for those only.  Here they are the robots at a
decision point (``infos[agent]["decision"]`` of the parallel env); a robot travelling to its
goal is not observed, not sampled and not stored, so every sample RLlib collects is a decision.
At the episode's end (truncation at ``duration``) every robot gets its last observation and
``truncateds[agent] = True``.

Each observation is the dict RLlib's action-masking RLModule reads
(``ray/rllib/examples/rl_modules/classes/action_masking_rlm.py``; :func:`masked_ppo_config`
uses it): ``"observations"``, the parallel env's flat ``observation`` vector (table in
:mod:`patrol_env.env`), and ``"action_mask"``, its mask as float32 (1 = valid goal).

A robot's reward is the parallel env's reward summed over the steps since its previous
observation (with the default team reward: minus the idleness integral over that time), paid
with its next observation; so the returns are the parallel env's, and a policy's value is not
spread over the steps in which it did not act.

With the parallel env's default ``invalid_action="keep"`` an action outside the mask becomes
the lowest valid one and is counted in ``invalid_actions``, so RLlib's env check, which samples
the action spaces without the mask, passes.  The per-step infos are empty; the infos of the
episode's last step hold the live team metrics (the numeric entries of ``env.metrics()``, as
the parallel env's infos hold them), so callbacks can log them once per episode.

Failed robots (``failures``) are not at a decision point, so they are not observed until they
recover (and decide) or the episode ends.  Only the flat observation is supported
(``obs_mode="flat"``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    from gymnasium import spaces
    from ray.rllib.env.multi_agent_env import MultiAgentEnv
except ImportError as exc:  # the optional "rllib" extra
    raise ImportError(
        "patrol_env.integrations.rllib needs ray[rllib]: pip install 'patrol_env[rllib]'"
    ) from exc

from patrol_env.env import info_scalars, make

#: the config keys that are not PatrolConfig fields
ENV_KEYS = ("map",)


class PatrolRLlibEnv(MultiAgentEnv):
    """RLlib ``MultiAgentEnv`` over :func:`patrol_env.make` (see the module docstring).

    Args:
        config: RLlib's env config (a dict): ``map`` (default ``"office"``) and any
            :class:`~patrol_env.config.PatrolConfig` field (``n_robots``, ``fidelity``,
            ``duration``, ...).
    """

    def __init__(self, config: dict | None = None) -> None:
        super().__init__()
        options = dict(config or {})
        map_ = options.pop("map", "office")
        if options.get("obs_mode", "flat") != "flat":
            raise ValueError(
                f"PatrolRLlibEnv: obs_mode={options['obs_mode']!r} is not supported; "
                f'it observes the flat vector (obs_mode="flat")'
            )
        self.env = make(map_, info_metrics="end", **options)
        core = self.env
        m = core.n_vertices
        base = core.observation_space(core.possible_agents[0])["observation"]
        agent_space = spaces.Dict(
            {
                "observations": base,
                "action_mask": spaces.Box(0.0, 1.0, (m,), dtype=np.float32),
            }
        )
        self.possible_agents = list(core.possible_agents)
        self.agents = []
        self.observation_spaces = {a: agent_space for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(m) for a in self.possible_agents}
        self._acc = np.zeros(len(self.possible_agents))

    # ---- helpers -------------------------------------------------------------------------
    def _obs(self, i: int) -> dict[str, np.ndarray]:
        core = self.env
        return {
            "observations": core.observe(i),
            "action_mask": core.action_mask(i).astype(np.float32),
        }

    # ---- MultiAgentEnv -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (``options`` as for the parallel env's ``reset``); every robot
        decides at t = 0, so every robot is observed."""
        core = self.env
        core.start_episode(seed, options)
        self.agents = list(self.possible_agents)
        self._acc[:] = 0.0
        names = self.possible_agents
        pending = sorted(core.sim.pending)
        return {names[i]: self._obs(i) for i in pending}, {names[i]: {} for i in pending}

    def step(self, action_dict: dict[str, Any]):
        """Apply the observed robots' goals, advance to the next decision point, observe the
        robots that decide there (every robot at the episode's end)."""
        core = self.env
        sim = core.sim
        index = core._index
        core.apply_goals({index[a]: int(x) for a, x in action_dict.items()})
        _, rew = core.advance()
        acc = self._acc
        acc += rew
        names = self.possible_agents
        done = sim.done
        who = range(len(names)) if done else sorted(sim.pending)
        obs, rewards = {}, {}
        for i in who:
            a = names[i]
            obs[a] = self._obs(i)
            rewards[a] = float(acc[i])
            acc[i] = 0.0
        if done:
            team = info_scalars(core.metrics())
            infos = {a: dict(team) for a in obs}
            truncs = dict.fromkeys(obs, True)
            truncs["__all__"] = True
            self.agents = []
        else:
            infos = {a: {} for a in obs}
            truncs = {"__all__": False}
        return obs, rewards, {"__all__": False}, truncs, infos


def register(name: str = "patrol_env") -> str:
    """Register :class:`PatrolRLlibEnv` with Ray Tune under ``name`` (so that env runners on
    other machines build it by name); returns ``name``."""
    from ray.tune.registry import register_env

    register_env(name, PatrolRLlibEnv)
    return name


def masked_ppo_config(
    env_config: dict | None = None,
    *,
    env_runners: int = 0,
    envs_per_runner: int = 1,
    fcnet_hiddens: tuple[int, ...] = (128, 128),
):
    """A PPO config on :class:`PatrolRLlibEnv` with one policy shared by every robot and
    RLlib's action-masking RLModule (invalid goals get zero probability).

    The rest is RLlib's PPO defaults (sampling may take up to 600 s per batch); set training parameters on the returned
    ``PPOConfig`` (``.training(...)``)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.examples.rl_modules.classes.action_masking_rlm import (
        ActionMaskingTorchRLModule,
    )

    return (
        PPOConfig()
        .environment(PatrolRLlibEnv, env_config=dict(env_config or {}))
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=envs_per_runner,
            # RLlib's default 60 s is short for a batch on a busy machine: an iteration whose
            # sampling times out trains on nothing
            sample_timeout_s=600.0,
        )
        .multi_agent(
            policies={"shared"},
            count_steps_by="agent_steps",  # batch sizes count decisions
            policy_mapping_fn=lambda agent_id, episode, **kw: "shared",
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    "shared": RLModuleSpec(
                        module_class=ActionMaskingTorchRLModule,
                        model_config={"head_fcnet_hiddens": list(fcnet_hiddens)},
                    )
                }
            )
        )
    )
