"""The world config: what the simulator reads, grouped by mechanism (docs/architecture.md,
"Config layers").

:class:`WorldConfig` holds the team, the episode length and six frozen sub-configs:
:class:`Motion`, :class:`Interference` (interference and blocking), :class:`Perception`,
:class:`Communication` (with one :class:`LossModel` value for coordination messages and one for
belief exchanges), :class:`Faults` and :class:`Anomalies`.  Nothing of the environment
(observation, action, reward, recording) is in it: :class:`patrol_env.sim.core.PatrolSim` is
built from a ``WorldConfig`` alone, and what it should record is a keyword of its constructor.

A world config is made from a validated :class:`patrol_env.config.PatrolConfig` by its
``world`` property, or by hand.  Each field names the flat option it comes from in its
metadata (``"flat"``; :data:`WORLD_PLACES`, the world's half of
:data:`patrol_env.config_layers.FLAT_TO_LAYER` and of docs/env.md).  Every value is held to the
rules of :mod:`patrol_env.sim.world_checks`, the same rules a PatrolConfig applies: a
sub-config checks each of its values when it is built, a :class:`WorldConfig` the relations
between them (a failure's robot id and ``n_robots``, a period and ``duration``, ...), and
:class:`patrol_env.sim.core.PatrolSim` the values that need the map.  An error is a
:class:`~patrol_env.sim.value_checks.ConfigError` naming the field and its flat option
(``WorldConfig.motion.speed (flat option speed) = -1.0: must be ...``).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field, fields
from typing import Any

from patrol_env.sim.value_checks import ConfigError, _is_int
from patrol_env.sim.world_checks import check_fields, check_on_map, check_relations


def _from(flat: str, **kw: Any) -> Any:
    """A dataclass field made from the flat option ``flat``."""
    return field(metadata={"flat": flat}, **kw)


@dataclass(frozen=True)
class LossModel:
    """One loss process (sim/channel.py): ``kind`` "bernoulli" drops each transmission with
    probability ``p``; "gilbert_elliott" uses ``gilbert_elliott = (loss_good, loss_bad,
    good_to_bad, bad_to_good)`` (``p`` is then 0)."""

    kind: str = "bernoulli"
    p: float = 0.0
    gilbert_elliott: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        _checked(self, _LOSS_PLACES, "LossModel", flat=False)

    @property
    def lossless(self) -> bool:
        """Whether no transmission can be lost (Bernoulli with p = 0)."""
        return self.kind == "bernoulli" and self.p == 0.0


@dataclass(frozen=True)
class Motion:
    """How a robot moves between vertices (sim/motion.py, sim/legs.py) and its body."""

    speed: float = _from("speed")
    accel: float = _from("accel")
    turn_rate: float = _from("turn_rate")
    turn_accel: float = _from("turn_accel")
    goal_tolerance: float = _from("goal_tolerance")
    start_jitter: float = _from("start_jitter")
    decision_delay: float = _from("decision_delay")
    #: the Stage robot's disc (m): stalls, and the bodies of backend="navground"
    stage_radius: float = _from("stage_radius")
    local_planner: str = _from("local_planner")

    def __post_init__(self) -> None:
        _checked(self, _SUB_PLACES[type(self)], type(self).__name__)


@dataclass(frozen=True)
class Interference:
    """Robots in each other's way (sim/contacts.py, sim/apart.py, sim/blocking.py)."""

    mode: str = _from("interference_mode")
    distance: float = _from("interference_distance")
    pause: float = _from("interference_pause")
    cooldown: float = _from("interference_cooldown")
    resend_limit: int = _from("interference_resend_limit")
    blocking: str = _from("blocking")
    blocking_clearance: float = _from("blocking_clearance")
    blocking_resume_delay: float = _from("blocking_resume_delay")
    narrow_passages: bool = _from("narrow_passages")
    lane_widths: str = _from("lane_widths")
    head_on_avoidance: str = _from("head_on_avoidance")
    costmap_robot_radius: float = _from("costmap_robot_radius")
    planner_recovery: bool = _from("planner_recovery")
    planner_patience: float = _from("planner_patience")
    recovery_rotate_time: float = _from("recovery_rotate_time")
    backup_time: float = _from("backup_time")
    stall_probability: float = _from("stall_probability")
    stall_mode: str = _from("stall_mode")
    dead_robot_time: float = _from("dead_robot_time")

    def __post_init__(self) -> None:
        _checked(self, _SUB_PLACES[type(self)], type(self).__name__)


@dataclass(frozen=True)
class Perception:
    """Sensing and beliefs (sim/perception.py, sim/visits.py)."""

    noise: float = _from("noise")
    robot_noise: tuple[float, ...] | None = _from("robot_noise")
    vertex_noise: tuple[float, ...] | None = _from("vertex_noise")
    sense_at: str = _from("sense_at")
    reading_before_appear: str = _from("reading_before_appear")
    measurement_update: str = _from("measurement_update")
    fusion: str = _from("fusion")
    visit_on_pass: bool = _from("visit_on_pass")

    def __post_init__(self) -> None:
        _checked(self, _SUB_PLACES[type(self)], type(self).__name__)


@dataclass(frozen=True)
class Communication:
    """Belief exchanges and coordination messages (sim/contacts.py, sim/channel.py)."""

    range: float = _from("comm_range")
    timeout: float = _from("comm_timeout")
    exchange_timers: str = _from("exchange_timers")
    model: str = _from("comm_model")
    decay_length: float = _from("comm_decay_length")
    message_channel: str = _from("message_channel")
    message_delay: float = _from("message_delay")
    #: from message_loss, message_loss_model, message_gilbert_elliott
    message_loss: LossModel = _from("message_loss")
    #: from exchange_loss, exchange_loss_model, exchange_gilbert_elliott
    exchange_loss: LossModel = _from("exchange_loss")

    def __post_init__(self) -> None:
        _checked(self, _SUB_PLACES[type(self)], type(self).__name__)


@dataclass(frozen=True)
class Faults:
    """Robot failures (sim/failures.py)."""

    schedule: tuple[tuple[float, int], ...] = _from("failures")
    rate: float = _from("failure_rate")
    mode: str = _from("failure_mode")
    recovery_time: float | None = _from("failure_recovery_time")

    def __post_init__(self) -> None:
        _checked(self, _SUB_PLACES[type(self)], type(self).__name__)


@dataclass(frozen=True)
class Anomalies:
    """The ground truth and its timing (sim/core.py, sim/anomalies.py)."""

    vertices: tuple[int, ...] | str | None = _from("anomalies")
    count: int = _from("n_anomalies")
    appear_time: float = _from("anomaly_appear_time")
    on_time: float = _from("anomaly_on_time")
    off_time: float = _from("anomaly_off_time")
    schedule: tuple[tuple[float, int, int], ...] | None = _from("anomaly_schedule")
    appear_rate: float = _from("anomaly_appear_rate")
    vanish_rate: float = _from("anomaly_vanish_rate")
    move_rate: float = _from("anomaly_move_rate")

    def __post_init__(self) -> None:
        _checked(self, _SUB_PLACES[type(self)], type(self).__name__)


#: the sub-configs of a WorldConfig: attribute name -> type
GROUPS = {
    "motion": Motion,
    "interference": Interference,
    "perception": Perception,
    "comm": Communication,
    "faults": Faults,
    "anomalies": Anomalies,
}


@dataclass(frozen=True)
class WorldConfig:
    """Everything the simulator reads (module docstring)."""

    fidelity: str = _from("fidelity")
    backend: str = _from("backend")
    map: str = _from("map")
    n_robots: int = _from("n_robots")
    start_vertices: tuple[int, ...] | str | None = _from("start_vertices")
    duration: float = _from("duration")
    quorum_fraction: float = _from("quorum_fraction")
    motion: Motion = _from("")
    interference: Interference = _from("")
    perception: Perception = _from("")
    comm: Communication = _from("")
    faults: Faults = _from("")
    anomalies: Anomalies = _from("")

    def __post_init__(self) -> None:
        for name, cls in GROUPS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(
                    f"WorldConfig.{name} = {value!r:.80}: must be a "
                    f"patrol_env.sim.world_config.{cls.__name__}"
                )
        _checked(self, WORLD_PLACES, "WorldConfig", names=flat_names(WorldConfig).values())

    @property
    def quorum(self) -> int:
        """q = ceil(quorum_fraction * n_robots), at least 1 (7 of 8 robots by default)."""
        return max(1, math.ceil(self.quorum_fraction * self.n_robots - 1e-9))

    def flat_options(self) -> dict[str, Any]:
        """The world's values under their flat PatrolConfig option names (every world option
        once): ``PatrolConfig(**world.flat_options()).world == world``."""
        view = FlatView(self, WORLD_PLACES)
        return {flat: getattr(view, flat) for flat in WORLD_PLACES}


def flat_names(cls: type) -> dict[str, str]:
    """Field name -> the flat option it comes from, for one world (sub-)config class (the
    sub-config fields of :class:`WorldConfig` are left out)."""
    return {f.name: f.metadata["flat"] for f in fields(cls) if f.metadata.get("flat")}


#: the three flat options of a loss model (``message_`` or ``exchange_`` before each) -> its
#: attribute
LOSS_PARTS = {"loss": "p", "loss_model": "kind", "gilbert_elliott": "gilbert_elliott"}
_LOSS_PLACES = {f"message_{part}": attr for part, attr in LOSS_PARTS.items()}


def _places(cls: type, prefix: str = "") -> dict[str, str]:
    """Flat option -> its dotted place in ``cls`` (a loss model's three options each at its
    attribute: ``comm.message_loss.p``)."""
    out = {}
    for name, flat in flat_names(cls).items():
        if cls.__dataclass_fields__[name].type == "LossModel":
            kind = flat.split("_")[0]
            for part, attr in LOSS_PARTS.items():
                out[f"{kind}_{part}"] = f"{prefix}{name}.{attr}"
        else:
            out[flat] = f"{prefix}{name}"
    return out


_SUB_PLACES = {cls: _places(cls) for cls in GROUPS.values()}
#: every world option (flat PatrolConfig name) -> its place in a WorldConfig ("comm.range")
WORLD_PLACES: dict[str, str] = {
    **_places(WorldConfig),
    **{k: v for group, cls in GROUPS.items() for k, v in _places(cls, f"{group}.").items()},
}


class FlatView:
    """A world config (or one of its sub-configs) read and written under the flat option
    names, the names the rules of :mod:`patrol_env.sim.world_checks` use: ``view.speed`` is
    ``world.motion.speed``.  :meth:`set` stores a clean value in the frozen config."""

    __slots__ = ("_root", "_places")

    def __init__(self, root: Any, places: dict[str, str]) -> None:
        self._root = root
        self._places = places

    def __getattr__(self, flat: str) -> Any:
        obj = self._root
        for part in _path(self._places[flat]):
            obj = getattr(obj, part)
        return obj

    @staticmethod
    def set(view: FlatView, flat: str, value: Any) -> None:
        *path, last = _path(view._places[flat])
        obj = view._root
        for part in path:
            obj = getattr(obj, part)
        if getattr(obj, last) is not value:
            object.__setattr__(obj, last, value)


@functools.cache
def _path(place: str) -> tuple[str, ...]:
    return tuple(place.split("."))


_FLAT_NAME = re.compile(r"PatrolConfig\.(\w+)((?:\[\d+\])*)")


def _renamed(exc: ConfigError, places: dict[str, str], owner: str, flat: bool) -> ConfigError:
    """``exc`` (a rule's error, naming ``PatrolConfig.<flat option>``) naming the field in
    ``owner`` instead, and its flat option when ``flat``."""

    def name(m: re.Match) -> str:
        place = places.get(m.group(1))
        if place is None:
            return m.group(0)
        at = m.group(2)
        return f"{owner}.{place}{at}" + (f" (flat option {m.group(1)}{at})" if flat else "")

    return ConfigError(_FLAT_NAME.sub(name, str(exc)))


def _checked(
    obj: Any, places: dict[str, str], owner: str, *, names: Any = None, flat: bool = True
) -> None:
    """Apply the world's rules to ``obj`` (through its flat view): each of ``names`` (default:
    every option ``places`` holds) by its own rule and, for a WorldConfig, the relations; an
    error names the field in ``owner`` and its flat option."""
    view = FlatView(obj, places)
    try:
        check_fields(view, places if names is None else names, FlatView.set)
        if owner == "WorldConfig":
            check_relations(view, FlatView.set)
    except ConfigError as exc:
        raise _renamed(exc, places, owner, flat) from None


def check_on_graph(world: WorldConfig, graph: Any, starts: Any, anomalies: Any) -> None:
    """The world's rules that need the map (:func:`patrol_env.sim.world_checks.check_on_map`),
    and the start vertices and anomalies a simulator is placed with: one vertex of the map per
    robot, distinct vertices of the map (or None)."""
    m, source = graph.n_vertices, getattr(graph, "name", "map")
    try:
        check_on_map(FlatView(world, WORLD_PLACES), m, source)
    except ConfigError as exc:
        raise _renamed(exc, WORLD_PLACES, "WorldConfig", True) from None
    for name, vs, count in (
        ("start_vertices", starts, world.n_robots),
        ("anomalies", anomalies, None),
    ):
        if vs is None and count is None:
            continue
        ok = isinstance(vs, (tuple, list)) and all(_is_int(v) and 0 <= v < m for v in vs)
        if count is None:
            ok = ok and len(set(vs)) == len(vs)
            must = f"None or distinct vertex ids of {source} (0..{m - 1})"
        else:
            ok = ok and len(vs) == count
            must = f"{count} vertex ids of {source} (0..{m - 1}), one per robot"
        if not ok:
            raise ConfigError(f"PatrolSim {name} = {vs!r:.80}: must be {must}")
