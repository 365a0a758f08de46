"""The rules of every world value (docs/robustness.md, "Config values"), written once and applied
to both the flat :class:`patrol_env.config.PatrolConfig` and a hand-built
:class:`patrol_env.sim.world_config.WorldConfig`.

The small checks of :mod:`patrol_env.sim.value_checks` (``_number``, ``_integer``, ``_flag``,
``_choice``, ``_sequence``, ``_vertex_ids``) return the clean value or raise
:class:`ConfigError` naming the flat option, the value and what would be valid.  The world's
rules are :data:`FIELD_RULES` (one value on its own, keyed by the flat option) and
:func:`check_relations` (values that bound each other, e.g. a failure's robot id and
``n_robots``), both applied by :func:`check_world`; :func:`check_on_map` holds the rules that
need the map's vertex count.  Each reads and writes its values through an object whose
attributes are the flat option names (the PatrolConfig itself, or the world config's flat
view, :class:`patrol_env.sim.world_config.FlatView`), so a rule exists once.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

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
    _flag,
    _integer,
    _number,
    _sequence,
    _vertex_ids,
)

# ---- the world's choices and bounds ----------------------------------------------------------

LOSS_MODELS = ("bernoulli", "gilbert_elliott")
COMM_MODELS = ("disc", "exponential")
#: largest Gilbert-Elliott switching rate (per second)
MAX_GE_RATE = 1000.0
INTERFERENCE_MODES = ("none", "pause", "ros", "until_apart")
BLOCKING_MODES = ("none", "yield")
#: which passage widths make an edge single-lane: the straight chord's or the planned path's
LANE_WIDTHS = ("chord", "plans")
#: a head-on meeting on a wide edge: the interference stop alone, or plus the bodies' extra
HEAD_ON_AVOIDANCE = ("none", "orca")
MESSAGE_CHANNELS = ("global", "agent_loop")
STALL_MODES = ("recover", "dead_robot")
FAILURE_MODES = ("stop", "vanish")
#: the motion backends: the exact event simulator, or bodies moved by navground (optional extra)
BACKENDS = ("events", "navground")
#: navground's local behaviours the body backend can drive its robots with
LOCAL_PLANNERS = ("ORCA", "HL", "HRVO", "SocialForce")
EXCHANGE_TIMERS = ("pair", "robot")
SENSE_AT = ("arrival", "next_goal")
READINGS_BEFORE_APPEAR = ("sensor", "zero")
MEASUREMENT_UPDATES = ("fuse", "overwrite")
FUSIONS = ("clip", "fork")

#: Every plain number option of the world: name -> (lo, hi, lo_open, zero allowed); see
#: docs/robustness.md.
WORLD_NUMBERS: dict[str, tuple[float, float, bool, bool]] = {
    "anomaly_appear_time": (0.0, MAX_TIME, False, False),
    "anomaly_on_time": (MIN_REPEAT_TIME, MAX_TIME, False, True),  # 0 = static
    "anomaly_off_time": (0.0, MAX_TIME, False, False),  # >= MIN_REPEAT_TIME when on_time > 0
    "noise": (0.0, 1.0, False, False),
    "comm_range": (0.0, MAX_LENGTH, True, False),
    "comm_timeout": (MIN_REPEAT_TIME, MAX_TIME, False, False),
    "duration": (0.0, MAX_TIME, True, False),
    "speed": (MIN_RATE, MAX_RATE, False, False),
    "accel": (MIN_RATE, MAX_RATE, False, False),
    "turn_rate": (MIN_RATE, MAX_RATE, False, False),
    "decision_delay": (0.0, MAX_TIME, False, False),
    "interference_distance": (0.0, MAX_LENGTH, True, False),
    "interference_pause": (0.0, MAX_TIME, False, False),
    "interference_cooldown": (MIN_REPEAT_TIME, MAX_TIME, False, False),
    "quorum_fraction": (0.0, 1.0, True, False),
    "turn_accel": (MIN_RATE, MAX_RATE, False, True),  # 0 = no angular acceleration limit
    "goal_tolerance": (0.0, MAX_LENGTH, False, False),
    "start_jitter": (0.0, MAX_TIME, False, False),
    "message_delay": (0.0, MAX_TIME, False, False),
    "blocking_clearance": (0.0, MAX_LENGTH, True, False),
    "blocking_resume_delay": (0.0, MAX_TIME, False, False),
    "costmap_robot_radius": (0.0, MAX_LENGTH, True, False),
    "stage_radius": (0.0, MAX_LENGTH, True, False),
    "planner_patience": (0.0, MAX_TIME, False, False),
    "recovery_rotate_time": (0.0, MAX_TIME, False, False),
    "backup_time": (0.0, MAX_TIME, False, False),
    "stall_probability": (0.0, 1.0, False, False),
    "dead_robot_time": (0.0, MAX_TIME, True, False),
    "message_loss": (0.0, 1.0, False, False),
    "exchange_loss": (0.0, 1.0, False, False),
    "comm_decay_length": (0.0, MAX_LENGTH, True, False),
    "anomaly_appear_rate": (0.0, MAX_RATE, False, False),
    "anomaly_vanish_rate": (0.0, MAX_RATE, False, False),
    "anomaly_move_rate": (0.0, MAX_RATE, False, False),
    "failure_rate": (0.0, MAX_RATE, False, False),
}
#: Every True/False option of the world.
WORLD_FLAGS = ("narrow_passages", "planner_recovery", "visit_on_pass")
#: Every choice option of the world: name -> its options.
WORLD_CHOICES: dict[str, tuple[str, ...]] = {
    "backend": BACKENDS,
    "local_planner": LOCAL_PLANNERS,
    "blocking": BLOCKING_MODES,
    "lane_widths": LANE_WIDTHS,
    "head_on_avoidance": HEAD_ON_AVOIDANCE,
    "message_channel": MESSAGE_CHANNELS,
    "exchange_timers": EXCHANGE_TIMERS,
    "sense_at": SENSE_AT,
    "reading_before_appear": READINGS_BEFORE_APPEAR,
    "measurement_update": MEASUREMENT_UPDATES,
    "fusion": FUSIONS,
    "interference_mode": INTERFERENCE_MODES,
    "stall_mode": STALL_MODES,
    "failure_mode": FAILURE_MODES,
    "message_loss_model": LOSS_MODELS,
    "exchange_loss_model": LOSS_MODELS,
    "comm_model": COMM_MODELS,
}


# ---- the rules of one value ------------------------------------------------------------------


def _name(name: str, value: Any) -> str:
    _check(isinstance(value, str) and value != "", name, value, "a non-empty string")
    return value


def _start_vertices(name: str, value: Any) -> Any:
    if isinstance(value, str):
        _check(
            value == "random",
            name,
            value,
            'None, "random" or a list or tuple of vertex ids (one per robot)',
        )
        return value
    return None if value is None else _vertex_ids(name, value)


def _anomalies(name: str, value: Any) -> Any:
    if isinstance(value, str):
        _check(value == "random", name, value, 'None, "random" or a tuple of vertex ids')
        return value
    if value is None:
        return None
    an = _vertex_ids(name, value)
    _check(len(set(an)) == len(an), name, value, "distinct vertices")
    return an


def _probabilities(what: str) -> Callable[[str, Any], Any]:
    def rule(name: str, value: Any) -> Any:
        if value is None:
            return None
        seq = _sequence(name, value, f"numbers in [0, 1] ({what})")
        return tuple(float(_number(f"{name}[{k}]", x, 0.0, 1.0)) for k, x in enumerate(seq))

    return rule


def _gilbert_elliott(name: str, value: Any) -> Any:
    if value is None:
        return None
    must = "(loss_good, loss_bad, good_to_bad, bad_to_good): losses in [0, 1], rates in (0, 1000] per s"
    seq = _sequence(name, value, must)
    _check(len(seq) == 4, name, value, must)
    return tuple(
        float(_number(f"{name}[{k}]", x, 0.0, 1.0 if k < 2 else MAX_GE_RATE, lo_open=k >= 2))
        for k, x in enumerate(seq)
    )


def _anomaly_schedule(name: str, value: Any) -> Any:
    if value is None:
        return None
    seq = _sequence(name, value, "(time, vertex, on) changes")
    _check(len(seq) <= MAX_ANOMALY_CHANGES, name, value, f"at most {MAX_ANOMALY_CHANGES:g} changes")
    out = []
    for k, c in enumerate(seq):
        c = _sequence(f"{name}[{k}]", c, "(time, vertex, on)")
        _check(len(c) == 3, f"{name}[{k}]", c, "(time > 0, vertex, on in {0, 1})")
        out.append(
            (
                float(_number(f"{name}[{k}][0]", c[0], 0.0, MAX_TIME, lo_open=True)),
                _integer(f"{name}[{k}][1]", c[1], 0, MAX_VERTEX_ID),
                _integer(f"{name}[{k}][2]", c[2], 0, 1),
            )
        )
    return tuple(out)  # () = no change (kept as given: no silent coercion to None)


def _failure_schedule(name: str, value: Any) -> Any:
    """The schedule as a tuple of ``(time, robot id)``; the ids' bound by the team and the
    sorting are a relation (:func:`check_relations`)."""
    seq = _sequence(name, value, "(time, robot id) failures")
    _check(len(seq) <= MAX_FAILURES, name, value, f"at most {MAX_FAILURES:g}")
    out = []
    for k, f in enumerate(seq):
        f = _sequence(f"{name}[{k}]", f, "(time, robot id)")
        _check(len(f) == 2, f"{name}[{k}]", f, "(time >= 0, robot id >= 0)")
        out.append(
            (
                float(_number(f"{name}[{k}][0]", f[0], 0.0, MAX_TIME)),
                _integer(f"{name}[{k}][1]", f[1], 0, MAX_VERTEX_ID),
            )
        )
    return tuple(out)


def _recovery_time(name: str, value: Any) -> Any:
    return None if value is None else _number(name, value, MIN_REPEAT_TIME, MAX_TIME)


def _number_rule(lo: float, hi: float, lo_open: bool, zero: bool) -> Callable[[str, Any], Any]:
    return lambda name, value: _number(name, value, lo, hi, lo_open=lo_open, zero=zero)


#: The rule of each world option on its own: flat option -> ``rule(name, value)``, which
#: returns the clean value or raises ConfigError naming ``name``.
FIELD_RULES: dict[str, Callable[[str, Any], Any]] = {
    "fidelity": _name,
    "map": _name,
    "n_robots": lambda name, value: _integer(name, value, 1, MAX_ROBOTS),
    "n_anomalies": lambda name, value: _integer(name, value, 1, MAX_VERTEX_ID),
    "interference_resend_limit": lambda name, value: _integer(name, value, 0, MAX_RESENDS),
    "start_vertices": _start_vertices,
    "anomalies": _anomalies,
    "robot_noise": _probabilities("one per robot"),
    "vertex_noise": _probabilities("one per vertex"),
    "message_gilbert_elliott": _gilbert_elliott,
    "exchange_gilbert_elliott": _gilbert_elliott,
    "anomaly_schedule": _anomaly_schedule,
    "failures": _failure_schedule,
    "failure_recovery_time": _recovery_time,
    **{k: (lambda name, value, c=c: _choice(name, value, c)) for k, c in WORLD_CHOICES.items()},
    **{k: _number_rule(*b) for k, b in WORLD_NUMBERS.items()},
    **{k: _flag for k in WORLD_FLAGS},
}


def check_fields(o: Any, names: Any, set_: Callable[[Any, str, Any], None]) -> None:
    """Apply each option's rule of :data:`FIELD_RULES` to ``o.<name>`` for ``names`` and store
    the clean value with ``set_(o, name, value)``."""
    for name in names:
        rule = FIELD_RULES.get(name)
        if rule is not None:
            set_(o, name, rule(name, getattr(o, name)))


# ---- the rules that relate values ------------------------------------------------------------


def check_relations(o: Any, set_: Callable[[Any, str, Any], None]) -> None:
    """The world's rules between values (each value already clean by its own rule): one start
    vertex and noise per robot, intermittent anomalies' off time, narrow passages and their
    blocking mode, the repeating events' count in an episode, dynamic anomalies, message loss
    and the radio, robot failures."""
    n = o.n_robots
    sv = o.start_vertices
    if isinstance(sv, tuple):
        _check(
            len(sv) == n, "start_vertices", sv, f"one vertex per robot ({n} robots, got {len(sv)})"
        )
    if o.anomaly_on_time > 0:
        set_(
            o,
            "anomaly_off_time",
            _number("anomaly_off_time", o.anomaly_off_time, MIN_REPEAT_TIME, MAX_TIME),
        )
    rn = o.robot_noise
    if rn is not None:
        _check(
            len(rn) == n, "robot_noise", rn, f"{n} numbers in [0, 1] (one per robot, got {len(rn)})"
        )
    if o.narrow_passages and o.blocking != "yield":
        raise ConfigError(
            f"PatrolConfig.narrow_passages = True needs blocking='yield' (robots as "
            f"obstacles), but blocking = {o.blocking!r}: pass blocking='yield' too, or "
            f"narrow_passages=False"
        )
    _check_repeats(o)
    _check_dynamic_anomalies(o)
    _check_loss(o)
    _check_failures(o, set_)


def _check_repeats(o: Any) -> None:
    """``duration / period`` <= MAX_REPEATS for every repeating event that is in use."""
    periods = ["comm_timeout"]
    if o.interference_mode in ("pause", "ros"):  # the modes with a cooldown
        periods.append("interference_cooldown")
    if o.anomaly_on_time > 0:
        periods += ["anomaly_on_time", "anomaly_off_time"]
    for name in periods:
        period = getattr(o, name)
        if o.duration / period > MAX_REPEATS:
            raise ConfigError(
                f"PatrolConfig.{name} = {period!r} with duration = {o.duration!r}: an "
                f"episode may repeat it at most {MAX_REPEATS:g} times (duration / {name}); "
                f"use {name} >= {o.duration / MAX_REPEATS:g} s or a shorter duration"
            )


def _check_loss(o: Any) -> None:
    """The message-loss and radio relations (docs/model.md, "Message loss and radio models"):
    a Gilbert-Elliott tuple iff its model asks for it, then a Bernoulli probability of 0, no
    message loss on the exact global channel."""
    for kind in ("message", "exchange"):
        p = getattr(o, f"{kind}_loss")
        name = f"{kind}_gilbert_elliott"
        ge = getattr(o, name)
        if getattr(o, f"{kind}_loss_model") == "bernoulli":
            _check(ge is None, name, ge, f'None unless {kind}_loss_model="gilbert_elliott"')
            continue
        _check(
            p == 0.0,
            f"{kind}_loss",
            p,
            f'0 with {kind}_loss_model="gilbert_elliott" (the loss probabilities are '
            f"{name}'s first two entries)",
        )
        must = "(loss_good, loss_bad, good_to_bad, bad_to_good): losses in [0, 1], rates in (0, 1000] per s"
        _check(ge is not None, name, ge, must)
    if o.message_channel == "global" and (
        o.message_loss > 0.0 or o.message_loss_model != "bernoulli"
    ):
        raise ConfigError(
            'PatrolConfig.message_loss: message_channel="global" is the exact instantaneous '
            "broadcast (every robot reads every message at once), so it has no message "
            'loss; set message_channel="agent_loop" to lose coordination messages'
        )


def _check_dynamic_anomalies(o: Any) -> None:
    """Dynamic anomalies (sim/anomalies.py): at most MAX_ANOMALY_CHANGES expected changes per
    anomaly in an episode; a schedule or rates, not both, and neither with intermittent
    anomalies or an appear time."""
    rates = ("anomaly_appear_rate", "anomaly_vanish_rate", "anomaly_move_rate")
    for name in rates:
        r = getattr(o, name)
        _check(
            r * o.duration / 3600.0 <= MAX_ANOMALY_CHANGES,
            name,
            r,
            f"at most {MAX_ANOMALY_CHANGES:g} expected changes per anomaly in the "
            f"episode (rate per hour * duration / 3600 with duration = "
            f"{o.duration!r}; each change re-scores every robot's beliefs)",
        )
    sch = o.anomaly_schedule
    rated = any(getattr(o, r) > 0 for r in rates)
    _check(
        not (sch and rated),
        "anomaly_schedule",
        sch,
        "None when a random anomaly rate is set (use one or the other)",
    )
    if sch or rated:
        for name in ("anomaly_on_time", "anomaly_appear_time"):
            _check(
                getattr(o, name) == 0.0,
                name,
                getattr(o, name),
                "0 with dynamic anomalies (anomaly_schedule or a rate; the fidelity "
                'preset "fork" sets anomaly_appear_time = 50: pass 0 explicitly)',
            )


def _check_failures(o: Any, set_: Callable[[Any, str, Any], None]) -> None:
    """Robot failures (sim/failures.py): scheduled robot ids in the team (the schedule stored
    sorted), at most MAX_FAILURES expected random failures per robot, at most MAX_REPEATS
    recoveries."""
    n = o.n_robots
    for k, f in enumerate(o.failures):
        _integer(f"failures[{k}][1]", f[1], 0, n - 1)
    set_(o, "failures", tuple(sorted(o.failures)))
    rate = o.failure_rate
    _check(
        rate * o.duration / 3600.0 <= MAX_FAILURES,
        "failure_rate",
        rate,
        f"at most {MAX_FAILURES:g} expected failures per robot in the episode (rate per "
        f"hour * duration / 3600 with duration = {o.duration!r})",
    )
    rt = o.failure_recovery_time
    if rt is not None:
        _check(
            o.duration / rt <= MAX_REPEATS,
            "failure_recovery_time",
            rt,
            f"None or at least {o.duration / MAX_REPEATS:g} s (at most "
            f"{MAX_REPEATS:g} recoveries in an episode of duration {o.duration!r})",
        )


def check_world(o: Any, names: Any, set_: Callable[[Any, str, Any], None]) -> None:
    """Every world rule: each of ``names`` (the world's flat options) by its own rule, then
    the relations."""
    check_fields(o, names, set_)
    check_relations(o, set_)


# ---- the rules that need the map -------------------------------------------------------------


def check_on_map(o: Any, n_vertices: int, source: str = "map") -> None:
    """Raise ConfigError when a vertex id of the world is not a vertex of the map, when the
    default start rule would have to stack robots (``n_robots`` > vertices and no
    ``start_vertices``: give them explicitly to share vertices on purpose), or when the
    per-vertex noise or the anomaly count does not fit the map."""
    for name in ("start_vertices", "anomalies"):
        vs = getattr(o, name)
        if isinstance(vs, tuple):
            bad = [v for v in vs if v >= n_vertices]
            if bad:
                raise ConfigError(
                    f"PatrolConfig.{name} = {vs!r}: vertex {bad[0]} is not a vertex of "
                    f"{source} (vertices 0..{n_vertices - 1})"
                )
    if o.start_vertices in (None, "random") and o.n_robots > n_vertices:
        raise ConfigError(
            f"PatrolConfig.n_robots = {o.n_robots}: {source} has only {n_vertices} "
            f"vertices, so the default (or random) start rule cannot give each robot its "
            f"own vertex; "
            f"use at most {n_vertices} robots or pass start_vertices explicitly"
        )
    if o.vertex_noise is not None and len(o.vertex_noise) != n_vertices:
        raise ConfigError(
            f"PatrolConfig.vertex_noise has {len(o.vertex_noise)} values: "
            f"{source} has {n_vertices} vertices (give one flip probability "
            f"per vertex)"
        )
    bad = [c for c in o.anomaly_schedule or () if c[1] >= n_vertices]
    if bad:
        raise ConfigError(
            f"PatrolConfig.anomaly_schedule: vertex {bad[0][1]} (change "
            f"{bad[0]}) is not a vertex of {source} (vertices 0..{n_vertices - 1})"
        )
    if o.anomalies == "random" and o.n_anomalies > n_vertices:
        raise ConfigError(
            f"PatrolConfig.n_anomalies = {o.n_anomalies}: {source} has only {n_vertices} vertices"
        )
