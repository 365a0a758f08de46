"""The policy registry: scripted baselines, saved models and named groups, resolved in one place.

::

    from patrol_env.policies import resolve_policy, expand
    resolve_policy("CR")                          # a baseline (baselines.make)
    resolve_policy("ppo:examples/models/graph_ros")  # a saved model (agents.load_policy)
    expand(["classic"])                           # the ten classic algorithms' names

Groups of names (``--alg GROUP`` on the command line):

``classic``     the ten classic algorithms (``baselines.ALGORITHMS``: RAND, CR, HCR, HPCC, CGG,
                GBS, SEBS, CBLS, DTAG, DTAP)
``perceptive``  the belief-aware policies (``baselines.PERCEPTIVE_ALGORITHMS``: PHPCC, LIH, LIL,
                LIM)
``all``         every registered scripted policy: ``classic`` then ``perceptive`` (no learned
                models; add those as ``KIND:PATH``)
``available``   the registered scripted policies whose module imports in this installation

This module sits above both policy packages (docs/architecture.md): ``baselines`` imports nothing
of ``patrol_env`` or ``agents``, ``agents`` imports ``baselines``, and only this registry (and
the study and command line above it) imports both.  The saved-model loader is imported when a
``KIND:PATH`` spec is resolved, so the baselines need no RL extras.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import baselines
from baselines.base import Policy


def _classic() -> tuple[str, ...]:
    return tuple(baselines.ALGORITHMS)


def _perceptive() -> tuple[str, ...]:
    return tuple(baselines.PERCEPTIVE_ALGORITHMS)


def _all() -> tuple[str, ...]:
    return tuple(baselines.registered())


def available() -> tuple[str, ...]:
    """The registered scripted policies whose module imports now, in registry order."""
    out = []
    for name in baselines.registered():
        try:
            baselines.policy_class(name)
        except (ImportError, AttributeError, ValueError):
            continue
        out.append(name)
    return tuple(out)


#: group name -> the function listing its members (module docstring)
GROUPS: dict[str, Callable[[], tuple[str, ...]]] = {
    "classic": _classic,
    "perceptive": _perceptive,
    "all": _all,
    "available": available,
}


def is_model(spec: str) -> bool:
    """True for a ``KIND:PATH`` learned-model spec."""
    return ":" in spec


def expand(specs: Iterable[str]) -> tuple[str, ...]:
    """Policy specs with group names (``classic``, ``perceptive``, ``all``, ``available``;
    case-insensitive) replaced by their members; duplicates dropped, order kept."""
    out: list[str] = []
    for spec in specs:
        group = GROUPS.get(spec.lower()) if not is_model(spec) else None
        out += list(group()) if group is not None else [spec]
    return tuple(dict.fromkeys(out))


def model_labels(specs: Iterable[str]) -> list[str]:
    """The short names results show for ``KIND:PATH`` model specs: the algorithm that trained
    each model (``PPO``, ``MAPPO``, from its ``env_config.json``) and its folder name, with more
    of the folder path where two folder names collide (:func:`agents.policy.model_labels`)."""
    from agents.policy import model_labels as labels

    return labels([spec.split(":", 1)[1] for spec in specs])


def resolve_policy(spec: str, **params: Any) -> Policy:
    """A policy from its spec: a registered name (``"CR"``, ``"PHPCC"``; parameters ``params``)
    or ``"KIND:PATH"`` of a saved model (``KIND`` ``ppo`` or ``mappo``, either format; ``params``:
    ``name``, ``deterministic``), read without unpickling anything (docs/agents.md, Sharing
    models).  The command line and the study runner both resolve policies here."""
    if is_model(spec):
        import agents  # the saved-model loader (it checks the kind: ppo, maskable_ppo, mappo)

        kind, path = spec.split(":", 1)
        return agents.load_policy(kind, path, **params)
    return baselines.make(spec, **params)


def check_name(spec: str) -> None:
    """ValueError unless ``spec`` is a registered name or a ``KIND:PATH`` spec."""
    if not is_model(spec) and spec.upper() not in baselines.registered():
        raise ValueError(
            f"unknown algorithm {spec!r}{baselines.did_you_mean(spec)} (known: "
            f"{', '.join(baselines.registered())}, the groups "
            f"{', '.join(GROUPS)}, or KIND:PATH of a learned model)"
        )


__all__ = [
    "GROUPS",
    "Policy",
    "available",
    "check_name",
    "expand",
    "is_model",
    "model_labels",
    "resolve_policy",
]
