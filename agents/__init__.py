"""Learned patrollers: a single-agent decision view for shared-parameter RL, training with
sb3-contrib MaskablePPO, evaluation against the scripted baselines.

::

    import gymnasium, patrol_env, agents
    from agents.train import TrainConfig, train
    from agents.evaluate import evaluate

    env = gymnasium.make("patrol_env/PatrolDecision-v0", map="office", n_robots=4)
    result = train(TrainConfig(map="office", n_robots=4, timesteps=50_000), "runs/office4")
    policy = agents.load_policy("ppo", "runs/office4")      # the baselines protocol
    patrol_env.rollout(patrol_env.make("office", n_robots=4), policy, seed=0)
    evaluate("runs/office4", seeds=[0, 1, 2])               # list of summaries

torch / stable-baselines3 / sb3-contrib are optional (``pip install 'patrol_env[rl]'``):
importing this package, :mod:`agents.cli` and the decision view works without them;
:mod:`agents.train`, :mod:`agents.evaluate` and :func:`load_policy` import them when called.
"""

from __future__ import annotations

from agents.decision_env import ATTRIBUTIONS, ExperimentalReward, PatrolDecisionEnv
from agents.model_files import ModelError
from agents.policy import LearnedPolicy, load_policy, save_env_config
from patrol_env.registration import DECISION_ENV_ID as ENV_ID
from patrol_env.registration import register_envs

register_envs()  # also done by ``import patrol_env``


__all__ = [
    "ATTRIBUTIONS",
    "ENV_ID",
    "ExperimentalReward",
    "LearnedPolicy",
    "ModelError",
    "PatrolDecisionEnv",
    "load_policy",
    "save_env_config",
]
