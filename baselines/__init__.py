"""The ten classic patrol algorithms as scripted policies (docs/baselines.md), and the
belief-aware policies beside them (``baselines/perceptive.py``, docs/perception.md).

``ALGORITHMS`` maps each of the ten classic algorithms' names to ``"module:Class"``;
``PERCEPTIVE_ALGORITHMS`` does the same for the belief-aware ones; :func:`make` builds either::

    policy = baselines.make("SEBS", G2=100.0)

Learned models (``"ppo:PATH"``) and group names (``classic``, ``perceptive``, ``all``) are
resolved one layer up, by :mod:`patrol_env.policies` (this package imports nothing above it).
"""

from __future__ import annotations

import importlib
from typing import Any

from baselines.base import Policy, ScriptedPolicy, policy_rng

#: the ten classic algorithms (the reference study and the fingerprints)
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
}
#: the belief-aware policies beyond the ten (they read their robot's own belief through
#: ``view.own_belief``): HPCC with a perception term, and latent-inhibition teams
PERCEPTIVE_ALGORITHMS: dict[str, str] = {
    "PHPCC": "baselines.perceptive:PerceptiveHPCC",
    "LIH": "baselines.perceptive:LatentInhibitionHigh",
    "LIL": "baselines.perceptive:LatentInhibitionLow",
    "LIM": "baselines.perceptive:LatentInhibitionMixed",
}
#: the ten classic algorithms' names, in table order
CLASSIC: tuple[str, ...] = tuple(ALGORITHMS)
#: the belief-aware policies' names
PERCEPTIVE: tuple[str, ...] = tuple(PERCEPTIVE_ALGORITHMS)


def registered() -> dict[str, str]:
    """Every scripted policy, ``{name: "module:Class"}``: the ten classics, then the
    belief-aware ones."""
    return {**ALGORITHMS, **PERCEPTIVE_ALGORITHMS}


def did_you_mean(name: str) -> str:
    """ "; did you mean 'SEBS'?" for a misspelt algorithm name (case-insensitive), else ""."""
    import difflib

    close = difflib.get_close_matches(str(name).upper(), list(registered()), n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else ""


def policy_class(name: str) -> type[ScriptedPolicy]:
    """The class registered under ``name`` (case-insensitive); ValueError listing the names."""
    key = name.upper()
    table = registered()
    if key not in table:
        raise ValueError(
            f"unknown algorithm {name!r}{did_you_mean(name)} (known: {', '.join(table)})"
        )
    mod, cls = table[key].split(":")
    return getattr(importlib.import_module(mod), cls)


def make(name: str, **params: Any) -> ScriptedPolicy:
    """A fresh policy instance of algorithm ``name`` with parameter overrides ``params``."""
    return policy_class(name)(**params)


def resolve_policy(spec: str, **params: Any) -> Policy:
    """A scripted policy from its name (``"CR"``).  ``"KIND:PATH"`` of a learned model is
    resolved by :func:`patrol_env.policies.resolve_policy` (which also accepts names)."""
    if ":" in spec:
        raise ValueError(
            f"{spec!r} names a learned model: resolve it with patrol_env.policies.resolve_policy"
        )
    return make(spec, **params)


__all__ = [
    "ALGORITHMS",
    "CLASSIC",
    "PERCEPTIVE",
    "PERCEPTIVE_ALGORITHMS",
    "Policy",
    "ScriptedPolicy",
    "make",
    "policy_class",
    "policy_rng",
    "registered",
    "resolve_policy",
]
