"""The bounds of every config value and the small checks that enforce them (docs/robustness.md,
"Config values"): each check returns the clean value or raises :class:`ConfigError` naming the
flat option, the value and what would be valid.

The bounds and small checks live in the simulator layer (:mod:`patrol_env.sim.value_checks`; the
world's rules built from them in :mod:`patrol_env.sim.world_checks`), so that a hand-built world
config is held to the same rules as a PatrolConfig; they are re-exported here with the env
layer's own bounds.
"""

from __future__ import annotations

from patrol_env.sim.value_checks import (
    MAX_ANOMALY_CHANGES,
    MAX_FAILURES,
    MAX_LENGTH,
    MAX_RATE,
    MAX_REPEATS,
    MAX_RESENDS,
    MAX_ROBOTS,
    MAX_TIME,
    MAX_VERTEX_ID,
    MIN_RATE,
    MIN_REPEAT_TIME,
    ConfigError,
    _check,
    _choice,
    _fail,
    _finite,
    _flag,
    _integer,
    _is_int,
    _number,
    _plain,
    _sequence,
    _show,
    _vertex_ids,
)

#: idleness_scale lies in [MIN_SCALE, MAX_SCALE] s (its square divides the idleness reward).
MIN_SCALE, MAX_SCALE = 1e-3, 1e9
#: Largest padding size of the graph observation (its (V, V) edge matrix is built per robot).
MAX_GRAPH_VERTICES = 4096
#: Largest magnitude of a reward weight or bonus.
MAX_WEIGHT = 1e9


class UnknownOptionError(TypeError):
    """A config option that does not exist (a typo): names the option and the known ones."""


__all__ = [
    "MAX_ANOMALY_CHANGES",
    "MAX_FAILURES",
    "MAX_GRAPH_VERTICES",
    "MAX_LENGTH",
    "MAX_RATE",
    "MAX_REPEATS",
    "MAX_RESENDS",
    "MAX_ROBOTS",
    "MAX_SCALE",
    "MAX_TIME",
    "MAX_VERTEX_ID",
    "MAX_WEIGHT",
    "MIN_RATE",
    "MIN_REPEAT_TIME",
    "MIN_SCALE",
    "ConfigError",
    "UnknownOptionError",
    "_check",
    "_choice",
    "_fail",
    "_finite",
    "_flag",
    "_integer",
    "_is_int",
    "_number",
    "_plain",
    "_sequence",
    "_show",
    "_vertex_ids",
]
