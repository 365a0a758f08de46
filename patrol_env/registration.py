"""Gymnasium registration of the single-agent decision view (``patrol_env/PatrolDecision-v0``).

Called by ``import patrol_env``, and declared as the package's ``gymnasium.envs`` entry point in
``pyproject.toml`` for tools that load registration plugins.  The entry point is a string, so
registering imports neither :mod:`agents` nor torch; ``gymnasium.make`` imports
``agents.decision_env`` when it builds the env.  (Gymnasium 1.x itself no longer loads entry
points: ``gymnasium.make("patrol_env:patrol_env/PatrolDecision-v0")`` imports the package first
when nothing else has.)
"""

from __future__ import annotations

DECISION_ENV_ID = "patrol_env/PatrolDecision-v0"


def register_envs() -> None:
    """Register the decision view with Gymnasium (idempotent)."""
    import gymnasium

    if DECISION_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=DECISION_ENV_ID, entry_point="agents.decision_env:PatrolDecisionEnv")
