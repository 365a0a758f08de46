"""The world config: what the simulator reads, grouped by mechanism (docs/architecture.md,
"Config layers").

:class:`WorldConfig` holds the team, the episode length and six frozen sub-configs:
:class:`Motion`, :class:`Interference` (interference and blocking), :class:`Perception`,
:class:`Communication` (with one :class:`LossModel` value for coordination messages and one for
belief exchanges), :class:`Faults` and :class:`Anomalies`.  Nothing of the environment
(observation, action, reward, recording) is in it: :class:`patrol_env.sim.core.PatrolSim` is
built from a ``WorldConfig`` alone, and what it should record is a keyword of its constructor.

A world config is made from a validated :class:`patrol_env.config.PatrolConfig` by its
``world`` property (every value checked there, errors naming the flat option); each field
names the flat option it comes from in its metadata (``"flat"``), which is the table of
:data:`patrol_env.config_layers.FLAT_TO_LAYER` and of docs/env.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any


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
    costmap_robot_radius: float = _from("costmap_robot_radius")
    planner_recovery: bool = _from("planner_recovery")
    planner_patience: float = _from("planner_patience")
    recovery_rotate_time: float = _from("recovery_rotate_time")
    backup_time: float = _from("backup_time")
    stall_probability: float = _from("stall_probability")
    stall_mode: str = _from("stall_mode")
    dead_robot_time: float = _from("dead_robot_time")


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


@dataclass(frozen=True)
class Faults:
    """Robot failures (sim/failures.py)."""

    schedule: tuple[tuple[float, int], ...] = _from("failures")
    rate: float = _from("failure_rate")
    mode: str = _from("failure_mode")
    recovery_time: float | None = _from("failure_recovery_time")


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

    @property
    def quorum(self) -> int:
        """q = ceil(quorum_fraction * n_robots), at least 1 (7 of 8 robots by default)."""
        return max(1, math.ceil(self.quorum_fraction * self.n_robots - 1e-9))


def flat_names(cls: type) -> dict[str, str]:
    """Field name -> the flat option it comes from, for one world (sub-)config class (the
    sub-config fields of :class:`WorldConfig` are left out)."""
    return {f.name: f.metadata["flat"] for f in fields(cls) if f.metadata.get("flat")}
