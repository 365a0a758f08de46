"""The bounds of config values and the small checks that enforce them (docs/robustness.md,
"Config values"): ``_number``, ``_integer``, ``_flag``, ``_choice``, ``_sequence``,
``_vertex_ids`` each return the clean value or raise :class:`ConfigError` naming the flat
option, the value and what would be valid.  The world's rules built from them are in
:mod:`patrol_env.sim.world_checks`; :mod:`patrol_env.config_checks` re-exports both for the
env layer.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Smallest allowed value (s) of every option that sets how often an event repeats
#: (``comm_timeout``, ``interference_cooldown``, a positive ``anomaly_on_time`` and its
#: ``anomaly_off_time``): a smaller one would let events pile up without simulated time
#: advancing.  Documented in docs/robustness.md.
MIN_REPEAT_TIME = 1e-3
#: Largest time (s) of any option (duration, timeouts, waits): 1e9 s is about 31 years.
MAX_TIME = 1e9
#: Largest ``duration / period`` of each repeating event (``comm_timeout``,
#: ``interference_cooldown`` under "pause" and "ros", the anomaly on/off times when
#: intermittent): at most a million exchanges per pair in an episode, so an accepted config
#: cannot ask for an episode that runs for hours of CPU time.
MAX_REPEATS = 1e6
#: Largest length (m) of any option (comm_range, interference_distance).
MAX_LENGTH = 1e6
#: Speed, acceleration and turn rate lie in [MIN_RATE, MAX_RATE] (m/s, m/s^2, rad/s).
MIN_RATE, MAX_RATE = 1e-6, 1e6
#: Largest team and largest vertex id or anomaly count a config may name.
MAX_ROBOTS = 1024
MAX_VERTEX_ID = 2**31 - 1
#: interference_resend_limit lies in [0, MAX_RESENDS].
MAX_RESENDS = 10**6
#: Dynamic anomalies change the ground truth at most this many times per episode (expected,
#: per anomaly, for the random rates): each change re-scores every robot's beliefs (O(n m)).
MAX_ANOMALY_CHANGES = 1e4
#: Largest number of scheduled robot failures, and of expected random failures per robot.
MAX_FAILURES = 1e4


class ConfigError(ValueError):
    """A config value of the wrong type or out of range: names the field (the flat
    PatrolConfig option, and its place when the value came from a hand-built world config),
    the value and what would be valid."""


# ---- small reusable checks: each returns the clean value or raises ConfigError ----------------


def _show(value: Any, limit: int = 80) -> str:
    """repr() cut to ``limit`` characters (and safe for ints beyond Python's str limit)."""
    try:
        r = repr(value)
    except ValueError:  # an int with more than sys.get_int_max_str_digits() digits
        return f"<{type(value).__name__} of {value.bit_length()} bits>"
    return r if len(r) <= limit else r[:limit] + "..."


def _fail(name: str, value: Any, must: str) -> ConfigError:
    return ConfigError(f"PatrolConfig.{name} = {_show(value)}: must be {must}")


def _check(cond: bool, name: str, value: Any, must: str) -> None:
    if not cond:
        raise _fail(name, value, must)


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _finite(x: Any) -> bool:
    """A real number that is not inf or nan (ints of any size count: they compare exactly)."""
    return _is_int(x) or (isinstance(x, (float, np.floating)) and math.isfinite(x))


def _plain(x: Any) -> Any:
    """numpy scalars as the equal Python int / float (JSON-ready); others unchanged."""
    return x.item() if isinstance(x, np.generic) else x


def _number(
    name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False, zero: bool = False
) -> float:
    """A real number (not a bool or string) in [lo, hi] ((lo, hi] when ``lo_open``); ``zero``
    also allows exactly 0 below ``lo`` (e.g. "0 = off")."""
    left = "(" if lo_open else "["
    must = f"a number in {left}{lo:g}, {hi:g}]" + (" or 0" if zero else "")
    if not _finite(value):
        raise _fail(name, value, must)
    if zero and value == 0:
        return _plain(value)
    if not ((value > lo if lo_open else value >= lo) and value <= hi):
        raise _fail(name, value, must)
    return _plain(value)


def _integer(name: str, value: Any, lo: int, hi: int) -> int:
    """An integer (Python or numpy, not a bool, not a float) in [lo, hi]."""
    if not (_is_int(value) and lo <= value <= hi):
        raise _fail(name, value, f"an integer in [{lo}, {hi}]")
    return int(value)


def _flag(name: str, value: Any) -> bool:
    """True or False (numpy bools accepted; 0, 1 and strings are not)."""
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(name, value, "True or False")
    return bool(value)


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    """One of the strings ``options``."""
    if not (isinstance(value, str) and value in options):
        raise _fail(name, value, f"one of {options}")
    return value


def _sequence(name: str, value: Any, what: str) -> tuple:
    """A list, tuple or 1-d array as a tuple; strings, bytes, mappings, sets and scalars raise
    (``'01'`` is not a sequence of two numbers)."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        return tuple(value.tolist())
    if not isinstance(value, (list, tuple)):
        raise _fail(name, value, f"a list or tuple of {what}")
    return tuple(value)


def _vertex_ids(name: str, value: Any) -> tuple[int, ...]:
    """A sequence of vertex ids (integers in [0, MAX_VERTEX_ID])."""
    seq = _sequence(name, value, "vertex ids")
    for v in seq:
        if not (_is_int(v) and 0 <= v <= MAX_VERTEX_ID):
            raise _fail(name, value, f"vertex ids (integers >= 0), not {_show(v)}")
    return tuple(int(v) for v in seq)
