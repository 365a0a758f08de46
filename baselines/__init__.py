"""The ten classic patrol algorithms as scripted policies (docs/baselines.md), and the
belief-aware ones (``baselines/perceptive.py``, docs/perception.md).

``ALGORITHMS`` maps each algorithm's name to ``"module:Class"``; :func:`make` builds one::

    policy = baselines.make("SEBS", G2=100.0)
    policy = baselines.resolve_policy("ppo:runs/model")   # a learned model, same protocol
"""

from __future__ import annotations

import importlib
from typing import Any

from baselines.base import ScriptedPolicy, policy_rng

ALGORITHMS: dict[str, str] = {
    "RAND": "baselines.random_walk:RandomPolicy",
    "CR": "baselines.conscientious:ConscientiousReactive",
    "HCR": "baselines.conscientious:HeuristicConscientiousReactive",
    "HPCC": "baselines.conscientious:HeuristicPathfinderCC",
    "CGG": "baselines.cyclic:CyclicGenericGraph",
    "GBS": "baselines.bayesian:GreedyBayesian",
    "SEBS": "baselines.bayesian:StateExchangeBayesian",
    "CBLS": "baselines.bayesian:ConcurrentBayesianLearning",
    "DTAG": "baselines.task_assignment:DynamicTaskAssignmentGreedy",
    "DTAP": "baselines.auction:DynamicTaskAssignmentAuction",
    # belief-aware (docs/perception.md): HPCC + perception term, latent-inhibition teams
    "PHPCC": "baselines.perceptive:PerceptiveHPCC",
    "LIH": "baselines.perceptive:LatentInhibitionHigh",
    "LIL": "baselines.perceptive:LatentInhibitionLow",
    "LIM": "baselines.perceptive:LatentInhibitionMixed",
}
#: the ten classic algorithms of docs/baselines.md (the reference study and the fingerprints)
CLASSIC: tuple[str, ...] = ("RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS", "DTAG",
                            "DTAP")
#: the belief-aware policies (read their robot's own belief through ``view.own_belief``)
PERCEPTIVE: tuple[str, ...] = ("PHPCC", "LIH", "LIL", "LIM")


def policy_class(name: str) -> type[ScriptedPolicy]:
    """The class registered under ``name`` (case-insensitive); ValueError listing the names."""
    key = name.upper()
    if key not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    mod, cls = ALGORITHMS[key].split(":")
    return getattr(importlib.import_module(mod), cls)


def make(name: str, **params: Any) -> ScriptedPolicy:
    """A fresh policy instance of algorithm ``name`` with parameter overrides ``params``."""
    return policy_class(name)(**params)


def resolve_policy(spec: str, **params: Any):
    """A policy from its spec: a baseline name (``"CR"``) or ``"KIND:PATH"`` of a learned model.

    Learned models are loaded by :func:`agents.load_policy` (imported only when asked for, so the
    baselines need no RL extras).  The CLI and the study runner both resolve policies here.
    """
    if ":" in spec:
        kind, path = spec.split(":", 1)
        agents = importlib.import_module("agents")
        return agents.load_policy(kind, path, **params)
    return make(spec, **params)


__all__ = ["ALGORITHMS", "CLASSIC", "PERCEPTIVE", "ScriptedPolicy", "make", "policy_class", "policy_rng", "resolve_policy"]
