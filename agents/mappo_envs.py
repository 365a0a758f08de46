"""The training envs of a MAPPO run across maps and fault conditions.

A :class:`agents.mappo.MappoConfig` with ``maps`` and/or ``variants`` trains on one batched env
per (map entry, variant):

* ``maps``: entries ``{"map", "n_robots", "weight", "env_options"}`` (``weight`` >= 1, default
  1: batches per visit of the rotation; ``env_options``: PatrolConfig fields for that map only,
  e.g. cumberland's ``start_vertices``, over the config's ``env_options``).  The config's own
  ``map`` / ``n_robots`` must be one of them: it is the env the model is saved with.
* ``variants``: PatrolConfig overrides applied to every map (e.g. ``{}``, ``{"failures":
  [[300, 2], [1100, 4]]}``, ``{"message_loss": 0.5, "exchange_loss": 0.5}``), as the
  ``resilience`` study preset names its conditions (``patrol_env.study.spec``).

Each batch is collected from one env, in a fixed rotation (:func:`rotation`): map entries in
order, each ``weight`` times, and within a map entry every variant in order.  The graph actor is
shared (no parameter depends on the map); the critic is one per map entry, since the length of
``state()`` depends on the map and the team, and reads the state with the one-hot of the
variant appended when there are several (the state does not say the loss rate, so without it
one value would average over conditions with different returns).  The differential reward's
rate and the average-idleness reference (``agents.mappo_reward``) are kept per env: both
depend on the map and the condition.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agents.mappo import MappoConfig

#: the fields of a map entry and their defaults (``map`` and ``n_robots`` are required)
MAP_ENTRY_DEFAULTS: dict[str, Any] = {"weight": 1, "env_options": {}}
#: PatrolConfig fields a variant or map entry may not set (the trainer sets them)
OWN_FIELDS = ("map", "n_robots", "obs_mode", "max_vertices")


@dataclasses.dataclass(frozen=True)
class TrainEnv:
    """One training env: map entry ``m`` (its critic), variant ``v``, and the env's options."""

    m: int
    v: int
    map: str
    n_robots: int
    options: dict
    label: str


def _json_copy(name: str, value: Any) -> Any:
    """``value`` as plain JSON data (tuples become lists), so that a saved config reloads equal."""
    import json

    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError):
        raise ValueError(f"MappoConfig.{name}: {value!r} is not JSON data") from None


def _check_options(name: str, opts: Any) -> dict:
    from patrol_env.config import PatrolConfig

    if not isinstance(opts, dict):
        raise ValueError(f"MappoConfig.{name}: {opts!r} is not a dict of PatrolConfig fields")
    known = {f.name for f in dataclasses.fields(PatrolConfig)}
    for k in opts:
        if k in OWN_FIELDS or k not in known:
            raise ValueError(
                f"MappoConfig.{name}: {k!r} is not a PatrolConfig field it may set "
                f"(not {', '.join(OWN_FIELDS)})"
            )
    return _json_copy(name, opts)


def normalise_maps(maps: Any) -> tuple[dict, ...]:
    """The validated entries of ``MappoConfig.maps`` (dicts with every field); ``ValueError``
    naming the entry otherwise."""
    from patrol_env.maps import resolve_map

    if isinstance(maps, (str, dict)) or not hasattr(maps, "__iter__"):
        raise ValueError(f"MappoConfig.maps: {maps!r} is not a list of map entries")
    out = []
    for k, e in enumerate(maps):
        name = f"maps[{k}]"
        if isinstance(e, (list, tuple)) and len(e) in (2, 3):
            e = dict(zip(("map", "n_robots", "weight"), e))
        if not isinstance(e, dict) or not {"map", "n_robots"} <= set(e):
            raise ValueError(
                f"MappoConfig.{name}: {e!r} is not a map entry "
                "({'map', 'n_robots'[, 'weight', 'env_options']} or [map, n_robots[, weight]])"
            )
        extra = set(e) - {"map", "n_robots", *MAP_ENTRY_DEFAULTS}
        if extra:
            raise ValueError(f"MappoConfig.{name}: unknown keys {sorted(extra)}")
        e = {**MAP_ENTRY_DEFAULTS, **e}
        if not isinstance(e["map"], str):
            raise ValueError(f"MappoConfig.{name}.map: {e['map']!r} is not a map name or path")
        try:
            resolve_map(e["map"])
        except Exception as exc:  # MapError, a bad file
            raise ValueError(f"MappoConfig.{name}.map: {exc}") from None
        for f in ("n_robots", "weight"):
            if isinstance(e[f], bool) or not isinstance(e[f], int) or e[f] < 1:
                raise ValueError(f"MappoConfig.{name}.{f}: {e[f]!r} is not an integer >= 1")
        e["env_options"] = _check_options(f"{name}.env_options", e["env_options"])
        out.append(e)
    if not out:
        raise ValueError("MappoConfig.maps: an empty list (give None for one map)")
    keys = [(e["map"], e["n_robots"]) for e in out]
    if len(set(keys)) != len(keys):
        raise ValueError(f"MappoConfig.maps: a (map, n_robots) appears twice in {keys}")
    return tuple(out)


def normalise_variants(variants: Any) -> tuple[dict, ...]:
    """The validated ``MappoConfig.variants`` (JSON copies); ``ValueError`` naming the one."""
    if isinstance(variants, (str, dict)) or not hasattr(variants, "__iter__"):
        raise ValueError(f"MappoConfig.variants: {variants!r} is not a list of dicts")
    out = tuple(_check_options(f"variants[{k}]", v) for k, v in enumerate(variants))
    if not out:
        raise ValueError("MappoConfig.variants: an empty list (give None for no variants)")
    return out


def map_entries(cfg: MappoConfig) -> tuple[dict, ...]:
    """The config's map entries: ``cfg.maps``, or its one map."""
    if cfg.maps is None:
        return ({"map": cfg.map, "n_robots": cfg.n_robots, **MAP_ENTRY_DEFAULTS},)
    return cfg.maps


def primary_entry(cfg: MappoConfig) -> dict:
    """The map entry of ``cfg.map`` / ``cfg.n_robots`` (the env the model is saved with)."""
    for e in map_entries(cfg):
        if (e["map"], e["n_robots"]) == (cfg.map, cfg.n_robots):
            return e
    raise ValueError(
        f"MappoConfig.maps: holds no entry for map={cfg.map!r} with n_robots={cfg.n_robots} "
        "(the env the model is saved with must be a training env)"
    )


def train_envs(cfg: MappoConfig) -> list[TrainEnv]:
    """Every training env, map entries in order and within each every variant in order; the
    options are the config's ``env_options``, the entry's, then the variant's."""
    variants = cfg.variants if cfg.variants is not None else ({},)
    out = []
    for m, e in enumerate(map_entries(cfg)):
        for v, var in enumerate(variants):
            opts = {**cfg.env_options, **e["env_options"], **var}
            label = f"{Path(e['map']).stem}/{e['n_robots']}" + (
                f"/v{v}" if len(variants) > 1 else ""
            )
            out.append(TrainEnv(m, v, e["map"], e["n_robots"], opts, label))
    return out


def check_envs(cfg: MappoConfig) -> None:
    """``ValueError`` naming the map entry and the variant whose options PatrolConfig refuses
    (e.g. message loss on the instantaneous ``global`` channel)."""
    from patrol_env.config import PatrolConfig

    n_var = 1 if cfg.variants is None else len(cfg.variants)
    for te in train_envs(cfg):
        try:
            PatrolConfig(map=te.map, n_robots=te.n_robots, obs_mode=cfg.obs, **te.options)
        except (TypeError, ValueError) as e:
            where = f"maps[{te.m}]" if cfg.maps is not None else f"map={cfg.map!r}"
            if n_var > 1 or cfg.variants is not None:
                where += f" with variants[{te.v}]"
            raise ValueError(f"MappoConfig: {where}: {e}") from None


def rotation(cfg: MappoConfig) -> list[int]:
    """One cycle of the rotation: indices into :func:`train_envs`, each map entry's envs
    ``weight`` times in a row; batch k is collected from env ``rotation[k % len(rotation)]``."""
    n_var = 1 if cfg.variants is None else len(cfg.variants)
    out = []
    for m, e in enumerate(map_entries(cfg)):
        for v in range(n_var):
            out.extend([m * n_var + v] * e["weight"])
    return out


def check_one_interval_term(cfg: MappoConfig) -> None:
    """``ValueError`` if the env options of a training env also set ``reward_interval_weight``
    while ``cfg.reward_interval_weight`` (:class:`agents.mappo_reward.IntervalBonus`) is on:
    the average-idleness term would be paid twice."""
    for te in train_envs(cfg):
        if te.options.get("reward_interval_weight", 0):
            where = f"maps[{te.m}]" if cfg.maps is not None else f"map={cfg.map!r}"
            if cfg.variants is not None:
                where += f" with variants[{te.v}]"
            raise ValueError(
                f"MappoConfig: {where}: env option reward_interval_weight="
                f"{te.options['reward_interval_weight']!r} and reward_interval_weight="
                f"{cfg.reward_interval_weight!r} both pay the average-idleness term; set one"
            )
