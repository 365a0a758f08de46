"""One rule per kind of input, shared by every entry point (docs/robustness.md, Entry points).

Each check returns the clean value or raises :class:`InputError` naming where the value was
given (``where``, e.g. ``"make_batch: num_envs"``), the value and what would be valid::

    seed(s, "reset(seed=...)")              # a non-negative int (numpy ints accepted)
    count(n, "make_batch: num_envs", 1, MAX_NUM_ENVS)
    flag(copy, "make_batch: copy")          # True or False, nothing truthy
    options(opts, "reset(options=...)", ("reset_mask",))
    mask(m, "reset_mask", num_envs)         # (n,) of bools (or 0/1 integers)
    metric_names(names, "episode_metrics")  # registry names, with did-you-mean

The parallel env, the batched env, the TorchRL env, the study spec and the CLI use these, so
one kind of value has one meaning everywhere.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

#: largest ``num_envs`` of a batched env (each env is a parallel env built in Python: about
#: 25 ms each, so 1024 envs take about half a minute to build)
MAX_NUM_ENVS = 1024
#: largest number of seeds in a study (``--seeds N``)
MAX_SEEDS = 100_000
#: largest number of episodes in a study (checked before the job list is built)
MAX_JOBS = 1_000_000
#: largest total size of a batched env's preallocated buffers (bytes)
MAX_BATCH_BYTES = 4 * 2**30


class InputError(ValueError):
    """A value given to an entry point that its rule refuses: names where, the value and what
    would be valid."""


def show(value: Any, limit: int = 80) -> str:
    """repr() cut to ``limit`` characters (safe for ints beyond Python's str limit)."""
    try:
        r = repr(value)
    except ValueError:  # an int with more than sys.get_int_max_str_digits() digits
        return f"<{type(value).__name__} of {value.bit_length()} bits>"
    return r if len(r) <= limit else r[:limit] + "..."


def fail(where: str, value: Any, must: str) -> InputError:
    return InputError(f"{where} = {show(value)}: must be {must}")


def is_integer(x: Any) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def seed(value: Any, where: str = "seed") -> int:
    """A seed: a non-negative integer (Python or numpy; not a bool, float or string)."""
    if not (is_integer(value) and value >= 0):
        raise fail(where, value, "a non-negative integer")
    return int(value)


def count(value: Any, where: str, lo: int, hi: int) -> int:
    """An integer count in [lo, hi] (Python or numpy; not a bool, float or string)."""
    if not (is_integer(value) and lo <= value <= hi):
        raise fail(where, value, f"an integer in [{lo}, {hi}]")
    return int(value)


def flag(value: Any, where: str) -> bool:
    """True or False (numpy bools accepted; 0, 1, None and strings are not)."""
    if not isinstance(value, (bool, np.bool_)):
        raise fail(where, value, "True or False")
    return bool(value)


def did_you_mean(name: Any, known: Iterable[str]) -> str:
    """'; did you mean 'x'?' for the close names of ``known`` ('' when none is close)."""
    close = difflib.get_close_matches(str(name), list(known), n=3)
    return f"; did you mean {' or '.join(map(repr, close))}?" if close else ""


def options(value: Any, where: str, known: tuple[str, ...]) -> dict[str, Any]:
    """None or a mapping whose keys are among ``known`` (unknown keys: did-you-mean)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise fail(where, value, f"None or a dict with keys among {list(known)}")
    out = dict(value)
    for key in out:
        if key not in known:
            raise InputError(
                f"{where}: unknown key {show(key)}{did_you_mean(key, known)} (known: {list(known)})"
            )
    return out


def mask(value: Any, where: str, n: int) -> np.ndarray:
    """A boolean mask of shape (n,): bools, numpy bools, or integers 0 and 1 (a list, tuple or
    array; strings, floats and other integers are refused)."""
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise fail(where, value, f"a sequence of {n} bools")
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged nesting
        raise fail(where, value, f"a sequence of {n} bools") from None
    if arr.shape != (n,):
        raise InputError(f"{where}: shape {arr.shape}, expected ({n},) (one bool per env)")
    if arr.dtype == np.bool_:
        return arr.copy()
    if arr.dtype.kind in "iu" and bool(np.isin(arr, (0, 1)).all()):
        return arr.astype(bool)
    raise fail(where, value, f"a sequence of {n} bools (or integers 0 and 1)")


def metric_names(value: Any, where: str = "episode_metrics", live: bool = True) -> tuple[str, ...]:
    """Team metric names of the metrics registry (:mod:`patrol_env.sim.registry`): None (no
    names), one name, or a sequence of names; an unknown name is refused with the close
    registry names, and with ``live`` a summary-only metric (not in the live team metrics
    of a step) too."""
    from patrol_env.sim.registry import ALIASES, METRICS

    if value is None:
        return ()
    names = (value,) if isinstance(value, str) else value
    if isinstance(names, (bytes, Mapping)) or not isinstance(names, (list, tuple)):
        raise fail(where, value, "None, a metric name or a list of metric names")
    out = []
    for name in names:
        if not isinstance(name, str):
            raise fail(f"{where} entry", name, "a metric name (a string)")
        key = ALIASES.get(name, name)
        if key not in METRICS:
            raise InputError(
                f"{where}: unknown metric {name!r}{did_you_mean(name, METRICS)} "
                f"(the names of docs/metrics.md)"
            )
        if live and METRICS[key].where != "live":
            raise InputError(
                f"{where}: {name!r} is a summary metric (computed by summary() at the end of a "
                f"run), not a live team metric of a step; live ones: "
                f"{', '.join(k for k, m in METRICS.items() if m.where == 'live')}"
            )
        out.append(key)
    if len(set(out)) != len(out):
        raise InputError(f"{where}: a metric is repeated in {out}")
    return tuple(out)


def is_map(value: Any) -> bool:
    """A map as :func:`patrol_env.maps.resolve_map` takes it: a name or path, a PatrolGraph
    or a networkx graph (whether the name exists is the map loader's check)."""
    import os
    import sys

    from patrol_env.maps import PatrolGraph

    if isinstance(value, (str, os.PathLike, PatrolGraph)):
        return True
    nx_ = sys.modules.get("networkx")
    return nx_ is not None and isinstance(value, nx_.Graph)


MAP_SPECS = (
    "a map (a name, a .graph path or a graph), a (map, n_robots) pair, a list of those, or a "
    "callable rng -> entry"
)


def map_entry(value: Any, where: str = "maps") -> Any:
    """One entry of a batch's ``maps``: a map, or a ``(map, n_robots)`` pair (``n_robots`` an
    integer in [1, MAX_ROBOTS]); the pair is returned as a tuple."""
    from patrol_env.config import MAX_ROBOTS

    if is_map(value):
        return value
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or not is_map(value[0]):
            raise fail(where, value, "a map or a (map, n_robots) pair")
        count(value[1], f"{where}: n_robots of {show(value[0])}", 1, MAX_ROBOTS)
        return (value[0], int(value[1]))
    if isinstance(value, Mapping):
        raise fail(where, value, "a map or a (map, n_robots) pair (for team sizes: [(map, n)])")
    raise fail(where, value, "a map or a (map, n_robots) pair")


def map_specs(value: Any, where: str = "maps") -> list[Any] | Any:
    """A batch's ``maps``: the callable as is, else the list of checked entries
    (:func:`map_entry`).  One map or one ``(map, n_robots)`` pair is a list of one; a string
    is one map name (never a sequence of letters); a dict is refused (it would drop the team
    sizes or the maps)."""
    if callable(value) and not is_map(value):
        return value
    if is_map(value):
        return [value]
    if isinstance(value, tuple) and len(value) == 2 and is_map(value[0]) and is_integer(value[1]):
        return [map_entry(value, where)]
    if isinstance(value, (list, tuple)):
        if not value:
            raise InputError(f"{where}: give at least one map ({MAP_SPECS})")
        return [map_entry(e, f"{where}[{i}]") for i, e in enumerate(value)]
    if isinstance(value, Mapping):
        raise fail(where, value, f"{MAP_SPECS}; a dict is not one (for team sizes: [(map, n)])")
    raise fail(where, value, MAP_SPECS)


__all__ = [
    "MAX_BATCH_BYTES",
    "MAX_JOBS",
    "MAX_NUM_ENVS",
    "MAX_SEEDS",
    "InputError",
    "count",
    "did_you_mean",
    "flag",
    "is_integer",
    "is_map",
    "map_entry",
    "map_specs",
    "mask",
    "metric_names",
    "options",
    "seed",
    "show",
]
