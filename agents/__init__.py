"""Learned patrollers: a single-agent decision view for shared-parameter RL, training with
sb3-contrib MaskablePPO, evaluation against the scripted baselines.

::

    import gymnasium, patrol_env, agents
    from agents.train import train
    from agents.evaluate import evaluate

    env = gymnasium.make("patrol_env/PatrolDecision-v0", map="office", n_robots=4)
    result = train("office", n_robots=4, timesteps=50_000, out_dir="runs/office4")
    policy = agents.load_policy("ppo", "runs/office4")      # the baselines protocol
    patrol_env.rollout(patrol_env.make("office", n_robots=4), policy, seed=0)
    evaluate("runs/office4", seeds=[0, 1, 2])               # list of summaries

torch / stable-baselines3 / sb3-contrib are optional (``pip install 'patrol_env[rl]'``):
importing this package, :mod:`agents.cli` and the decision view works without them;
:mod:`agents.train`, :mod:`agents.evaluate` and :func:`load_policy` import them when called.
"""

from __future__ import annotations

import gymnasium

from agents.decision_env import ATTRIBUTIONS, PatrolDecisionEnv
from agents.policy import LearnedPolicy, load_policy

ENV_ID = "patrol_env/PatrolDecision-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="agents.decision_env:PatrolDecisionEnv")


__all__ = ["ATTRIBUTIONS", "ENV_ID", "LearnedPolicy", "PatrolDecisionEnv", "load_policy"]
