"""patrol_env: multi-robot patrol with collective anomaly perception.

An exact event-driven simulator core (:mod:`patrol_env.sim.core`), a PettingZoo parallel environment
(:func:`make`), maps (:mod:`patrol_env.maps`) and metrics (:mod:`patrol_env.sim.metrics`).
"""

from __future__ import annotations

from patrol_env.batch import PatrolBatchEnv, make_batch
from patrol_env.config import PatrolConfig
from patrol_env.env import PatrolEnv, env, make
from patrol_env.maps import (
    BUILTIN_MAPS,
    DEFAULT_MAP,
    MapError,
    PatrolGraph,
    builtin_map,
    load_graph,
    resolve_map,
)
from patrol_env.registration import DECISION_ENV_ID, register_envs
from patrol_env.rollout import rollout
from patrol_env.sim.core import PatrolSim, SimError
from patrol_env.view import CoordinationView

__version__ = "0.1.0"

register_envs()  # gymnasium.make("patrol_env/PatrolDecision-v0") without importing agents

__all__ = [
    "BUILTIN_MAPS",
    "DEFAULT_MAP",
    "CoordinationView",
    "DECISION_ENV_ID",
    "MapError",
    "PatrolBatchEnv",
    "PatrolConfig",
    "PatrolEnv",
    "PatrolGraph",
    "PatrolSim",
    "SimError",
    "builtin_map",
    "env",
    "load_graph",
    "make",
    "make_batch",
    "resolve_map",
    "rollout",
    "__version__",
]
