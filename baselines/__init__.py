"""The ten classic patrol algorithms as scripted policies (SPEC section 6).

``ALGORITHMS`` maps each algorithm's name to ``"module:Class"``; :func:`make` builds one::

    policy = baselines.make("SEBS", G2=100.0)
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
    "DTAP": "baselines.task_assignment:DynamicTaskAssignmentAuction",
}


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


__all__ = ["ALGORITHMS", "ScriptedPolicy", "make", "policy_class", "policy_rng"]
