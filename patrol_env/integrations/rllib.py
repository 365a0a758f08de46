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

``average_reward=True`` (an env-config key, default False; :func:`masked_ppo_config` turns it
on) makes the rewards differential, as ``agents.PatrolDecisionEnv``'s option of that name does:
a robot's reward becomes that sum minus ``rho`` times the simulated seconds since its previous
observation, ``rho`` the mean reward per robot per simulated second of this env's previous
episodes (an exponential average with weight 1/2; 0 during the first episode; ``reward_rate``
reads it).  RLlib discounts per step of a robot's own episode, i.e. per decision, while the
idleness cost accrues per simulated second: with the plain reward a short move makes the next
decision come sooner and costs less, so a discount below 1 favours frequent short moves
(docs/agents.md, "Choosing the reward and the discount"); the differential reward removes that.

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
ENV_KEYS = ("map", "average_reward")


class PatrolRLlibEnv(MultiAgentEnv):
    """RLlib ``MultiAgentEnv`` over :func:`patrol_env.make` (see the module docstring).

    Args:
        config: RLlib's env config (a dict): ``map`` (default ``"office"``) and any
            :class:`~patrol_env.config.PatrolConfig` field (``n_robots``, ``fidelity``,
            ``duration``, ...), and ``average_reward`` (bool, default False: the differential
            reward of the module docstring).  Every PatrolConfig field reaches
            :func:`patrol_env.make` as it is.
    """

    def __init__(self, config: dict | None = None) -> None:
        super().__init__()
        options = dict(config or {})
        map_ = options.pop("map", "office")
        average = options.pop("average_reward", False)
        if not isinstance(average, bool):
            raise ValueError(
                f"PatrolRLlibEnv: average_reward must be True or False, got {average!r}"
            )
        self.average_reward = average
        #: rho of the differential reward (mean reward per robot per simulated second)
        self.reward_rate = 0.0
        self._episodes = 0
        self._ep_reward = 0.0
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
        self._t_obs = np.zeros(len(self.possible_agents))  # time of each robot's last observation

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
        self._t_obs[:] = 0.0
        self._ep_reward = 0.0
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
        now = float(sim.now)
        rate = self.reward_rate if self.average_reward else 0.0
        if self.average_reward:
            self._ep_reward += float(rew.sum())
        who = range(len(names)) if done else sorted(sim.pending)
        obs, rewards = {}, {}
        t_obs = self._t_obs
        for i in who:
            a = names[i]
            obs[a] = self._obs(i)
            rewards[a] = float(acc[i]) - rate * (now - t_obs[i])
            acc[i] = 0.0
            t_obs[i] = now
        if done:
            if self.average_reward:
                rho = self._ep_reward / (len(names) * now) if now > 0 else 0.0
                self.reward_rate = rho if self._episodes == 0 else 0.5 * (self.reward_rate + rho)
                self._episodes += 1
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


#: the episode metrics :class:`PatrolMetricsCallback` logs (``env_runners/patrol/<name>``)
LOGGED_METRICS = ("time_avg_idleness", "avg_idleness", "worst_idleness")


def metrics_callback():
    """An RLlib callback class logging, for every finished episode, the team metrics of
    :data:`LOGGED_METRICS` from its last step's infos (the mean over the iteration's episodes
    lands in ``result["env_runners"]["patrol"]``): with the differential reward RLlib's episode
    return is measured against a moving reward rate, so it is not the patrol's yardstick."""
    from ray.rllib.callbacks.callbacks import RLlibCallback

    class PatrolMetricsCallback(RLlibCallback):
        def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
            if metrics_logger is None:
                return
            infos = episode.get_infos(-1)
            team = next((i for i in infos.values() if i), None)
            if not team:
                return
            for key in LOGGED_METRICS:
                if key in team:
                    metrics_logger.log_value(("patrol", key), float(team[key]), reduce="mean")

    return PatrolMetricsCallback


def masked_ppo_config(
    env_config: dict | None = None,
    *,
    env_runners: int = 0,
    envs_per_runner: int = 1,
    fcnet_hiddens: tuple[int, ...] = (128, 128),
    average_reward: bool = True,
):
    """A PPO config on :class:`PatrolRLlibEnv` with one policy shared by every robot and
    RLlib's action-masking RLModule (invalid goals get zero probability).

    The training settings are those of the project's MaskablePPO trainer
    (``agents.train.PPO_DEFAULTS``): learning rate 3e-4, minibatches of 256, 5 epochs, GAE
    lambda 0.95, entropy coefficient 0.01, clip 0.2, gradient norm clipped at 0.5, no KL term,
    separate policy and value MLPs (``fcnet_hiddens``, tanh),
    the differential reward (``average_reward``, on as ``agents.train`` turns it on) and the
    same discount per simulated second: that trainer discounts by 0.99 per decision of the
    team, a robot's own decisions are about ``n_robots`` team decisions apart, so here, where
    a robot's episode advances only when it decides, gamma is ``0.99 ** n_robots``.  Set
    others on the returned ``PPOConfig`` (``.training(...)``).  Sampling may take up to 600 s
    per batch; :func:`metrics_callback` logs the episodes' idleness."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.examples.rl_modules.classes.action_masking_rlm import (
        ActionMaskingTorchRLModule,
    )

    from patrol_env.config import PatrolConfig

    env_config = dict(env_config or {})
    env_config.setdefault("average_reward", average_reward)
    n_robots = env_config.get("n_robots", PatrolConfig.__dataclass_fields__["n_robots"].default)
    return (
        PPOConfig()
        .environment(PatrolRLlibEnv, env_config=env_config)
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=envs_per_runner,
            # RLlib's default 60 s is short for a batch on a busy machine: an iteration whose
            # sampling times out trains on nothing
            sample_timeout_s=600.0,
        )
        .callbacks(metrics_callback())
        .training(
            lr=3e-4,
            minibatch_size=256,
            num_epochs=5,
            gamma=0.99 ** int(n_robots),
            lambda_=0.95,
            entropy_coeff=0.01,
            clip_param=0.2,
            use_kl_loss=False,
            grad_clip=0.5,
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
                        # as SB3's MlpPolicy with net_arch [128, 128]: separate policy and
                        # value networks of tanh layers, a linear output each
                        model_config={
                            "fcnet_hiddens": list(fcnet_hiddens),
                            "fcnet_activation": "tanh",
                            "head_fcnet_hiddens": [],
                            "vf_share_layers": False,
                        },
                    )
                }
            )
        )
    )
