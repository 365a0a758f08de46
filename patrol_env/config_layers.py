"""The two layers of a :class:`~patrol_env.config.PatrolConfig` (docs/architecture.md, "Config
layers").

A ``PatrolConfig`` is the flat, validated object users write (``make(map, **options)``,
``--set key=value``, saved JSON).  It derives:

* ``cfg.world``: a :class:`~patrol_env.sim.world_config.WorldConfig`, everything the simulator
  reads, in six sub-configs (motion, interference and blocking, perception, communication,
  faults, anomalies);
* ``cfg.env``: an :class:`EnvConfig`, what only the env layer reads: the observation, the
  action, the reward and the recording; the simulator never sees it.

:data:`FLAT_TO_LAYER` maps every flat option to its place (``"world.comm.range"``); the
options of older versions are mapped to today's by :mod:`patrol_env.config_legacy`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from patrol_env.sim.world_config import (
    GROUPS,
    LOSS_PARTS,
    WORLD_PLACES,
    LossModel,
    WorldConfig,
    flat_names,
)


def _from(flat: str) -> Any:
    return field(metadata={"flat": flat})


@dataclass(frozen=True)
class Observation:
    """What a robot observes (patrol_env/env.py, graph_obs.py)."""

    mode: str = _from("obs_mode")
    max_vertices: int | None = _from("max_vertices")
    visit_stats: bool = _from("obs_visit_stats")
    idleness: str = _from("obs_idleness")
    knowledge: str = _from("obs_knowledge")


@dataclass(frozen=True)
class Action:
    """Which actions a robot may take and what an invalid one does."""

    mode: str = _from("action_mode")
    invalid: str = _from("invalid_action")


@dataclass(frozen=True)
class Reward:
    """The parallel env's reward parameters, with the idleness unit ``EnvConfig.idleness_scale``
    the one config its reward is computed from (patrol_env/reward.py; docs/env.md, "Reward
    knobs", lists them and the learners' own hyper-parameters)."""

    kind: str = _from("reward")
    f_weight: float = _from("reward_f_weight")
    consensus_bonus: float = _from("reward_consensus_bonus")
    interval_weight: float = _from("reward_interval_weight")


@dataclass(frozen=True)
class Recording:
    """What an episode keeps for plots (passed to the simulator as constructor keywords)."""

    series: bool = _from("record_series")
    trajectories: bool = _from("record_trajectories")


ENV_GROUPS = {
    "observation": Observation,
    "action": Action,
    "reward": Reward,
    "recording": Recording,
}


@dataclass(frozen=True)
class EnvConfig:
    """What only the env layer reads (module docstring)."""

    #: seconds per unit of idleness in observations and rewards
    idleness_scale: float = _from("idleness_scale")
    observation: Observation = _from("")
    action: Action = _from("")
    reward: Reward = _from("")
    recording: Recording = _from("")


def _table() -> dict[str, str]:
    out = {flat: f"world.{place}" for flat, place in WORLD_PLACES.items()}
    out.update({flat: f"env.{name}" for name, flat in flat_names(EnvConfig).items()})
    for group, cls in ENV_GROUPS.items():
        out.update({flat: f"env.{group}.{name}" for name, flat in flat_names(cls).items()})
    return out


#: every flat PatrolConfig option -> its place in the layers (docs/env.md, "Config layers")
FLAT_TO_LAYER: dict[str, str] = _table()


def _group(cls: type, cfg: Any) -> Any:
    kw = {}
    for name, flat in flat_names(cls).items():
        if cls.__dataclass_fields__[name].type == "LossModel":
            kind = flat.split("_")[0]
            kw[name] = LossModel(
                **{attr: getattr(cfg, f"{kind}_{part}") for part, attr in LOSS_PARTS.items()}
            )
        else:
            kw[name] = getattr(cfg, flat)
    return cls(**kw)


def world_of(cfg: Any) -> WorldConfig:
    """The world config of a validated PatrolConfig."""
    kw = {name: getattr(cfg, flat) for name, flat in flat_names(WorldConfig).items()}
    kw.update({name: _group(cls, cfg) for name, cls in GROUPS.items()})
    return WorldConfig(**kw)


def env_of(cfg: Any) -> EnvConfig:
    """The env config of a validated PatrolConfig."""
    kw = {name: getattr(cfg, flat) for name, flat in flat_names(EnvConfig).items()}
    kw.update({name: _group(cls, cfg) for name, cls in ENV_GROUPS.items()})
    return EnvConfig(**kw)
