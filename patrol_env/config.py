"""The one configuration object of an episode: frozen, validated, serialisable.

Every option of the model lives in :class:`PatrolConfig`.  Values that can be checked on their
own are checked in ``__post_init__``; values that need the map (start vertices, anomaly vertices)
are checked by :meth:`PatrolConfig.check_against` when the environment is built.  Overrides go
through :meth:`PatrolConfig.replace`, so a misspelt option raises instead of passing unnoticed::

    cfg = PatrolConfig(n_robots=8, noise=0.1)
    cfg2 = cfg.replace(comm_range=3.0)
    PatrolConfig.from_dict(cfg2.to_dict()) == cfg2   # True: every run can be replayed
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields
from typing import Any

ACTION_MODES = ("neighbors", "any")
REWARD_MODES = ("idleness", "visit", "none")
INVALID_ACTION_MODES = ("raise", "keep")
OBS_MODES = ("flat", "graph")


class UnknownOptionError(TypeError):
    """A config option that does not exist (a typo): names the option and the known ones."""


def _check(cond: bool, name: str, value: Any, must: str) -> None:
    if not cond:
        raise ValueError(f"PatrolConfig.{name} = {value!r}: must be {must}")


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class PatrolConfig:
    """All options of a patrol episode (SPEC sections 1-5).  Times in seconds, lengths in metres.

    Team and map
        map: built-in map name or path of a ``.graph`` file (informational when a graph object
            is passed to :func:`patrol_env.make`; replay needs a name or path).
        n_robots: team size n >= 1.
        start_vertices: one vertex per robot, or None for the default rule (patrolling_sim
            ``initial_poses.txt`` entry beside the map when there is one, else farthest-point
            spreading from vertex 0, ties to the lowest id), or "random": distinct vertices
            (with repetition only when n > m) drawn from the episode generator at each reset.
    Ground truth and sensing
        anomalies: anomalous vertices; None = one anomaly at the vertex farthest (path length)
            from vertex 0 (ties lowest id); "random" = ``n_anomalies`` distinct vertices drawn
            from the episode generator at reset.
        n_anomalies: how many vertices ``anomalies="random"`` draws.
        anomaly_appear_time: the anomalies are present from this time on (S* = 0 before).
        anomaly_on_time, anomaly_off_time: intermittent anomalies: from their appearance they
            stay on for ``anomaly_on_time`` s, then off for ``anomaly_off_time`` s, and so on
            (``anomaly_on_time = 0``, the default, means static).
        noise: sensor flip probability p in [0, 1].
        robot_noise: optional per-robot flip probability p_r; the effective flip of robot r is
            ``p + p_r - 2 p p_r``.
    Communication (belief exchange)
        comm_range: exchange range in metres (> 0).
        comm_timeout: minimum time between two exchanges of the same pair (> 0: robots that
            stay in range exchange again every timeout).
    Motion
        duration: episode length (truncation), > 0.
        speed, accel: trapezoidal profile v (m/s) and a (m/s^2).
        turn_rate: w in rad/s for the turn at a goal.
        goal_wait: extra wait at each goal.  decision_delay: coordination delay at each goal.
        interference: mirror patrolling_sim's interference pauses.
        interference_distance, interference_pause, interference_cooldown: 2.0 m, 0.5 s, 10 s.
        visit_on_pass: vertices passed on the way to a goal register visits (and measurements).
    Environment
        action_mode: "neighbors" (the mask allows the current vertex's neighbours) or "any"
            (every other vertex, reached by shortest path).
        invalid_action: "raise" (an invalid action of a deciding robot is an error) or "keep"
            (lenient mode for tools that sample without masks: the invalid action is replaced by
            the lowest valid one and counted in the metrics as ``invalid_actions``).
        obs_mode: "flat" (default: the (5m+1,) vector) or "graph" (per-vertex features, edge
            lengths, validity mask and the robot's index, padded to ``max_vertices``; see
            :mod:`patrol_env.env`).
        max_vertices: padding size of the graph observation and of the action space in graph
            mode (None: the map's m; must be >= m), so one policy fits maps of several sizes.
        reward: "idleness" (team: minus the time integral of the mean instantaneous idleness,
            divided by ``idleness_scale**2``), "visit" (own: idleness of each vertex the robot
            visits, divided by ``idleness_scale``) or "none".
        reward_f_weight: added team term ``w * (F(t) - F(t_prev))`` (pooled F-score change).
        reward_consensus_bonus: added team term, paid once when consensus is first reached.
        idleness_scale: seconds per unit of idleness in observations and rewards.
        quorum_fraction: q = ceil(quorum_fraction * n) robots make a quorum (0.85 -> 7 of 8).
    Recording (for plots; off keeps episodes fast)
        record_series: keep the system-error and consensus-progress time series.
        record_trajectories: keep every robot's vertex-arrival log.
    """

    map: str = "office"
    n_robots: int = 8
    start_vertices: tuple[int, ...] | str | None = None
    anomalies: tuple[int, ...] | str | None = None
    n_anomalies: int = 1
    anomaly_appear_time: float = 0.0
    anomaly_on_time: float = 0.0
    anomaly_off_time: float = 0.0
    noise: float = 0.0
    robot_noise: tuple[float, ...] | None = None
    comm_range: float = 5.0
    comm_timeout: float = 30.0
    duration: float = 3600.0
    speed: float = 1.0
    accel: float = 0.5
    turn_rate: float = 1.0
    goal_wait: float = 0.0
    decision_delay: float = 0.2
    interference: bool = True
    interference_distance: float = 2.0
    interference_pause: float = 0.5
    interference_cooldown: float = 10.0
    visit_on_pass: bool = False
    action_mode: str = "neighbors"
    invalid_action: str = "raise"
    obs_mode: str = "flat"
    max_vertices: int | None = None
    reward: str = "idleness"
    reward_f_weight: float = 0.0
    reward_consensus_bonus: float = 0.0
    idleness_scale: float = 100.0
    quorum_fraction: float = 0.85
    record_series: bool = False
    record_trajectories: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        _check(isinstance(self.map, str) and self.map != "", "map", self.map, "a non-empty string")
        _check(isinstance(self.n_robots, int) and not isinstance(self.n_robots, bool)
               and self.n_robots >= 1, "n_robots", self.n_robots, "an integer >= 1")
        if isinstance(self.start_vertices, str):
            _check(self.start_vertices == "random", "start_vertices", self.start_vertices,
                   'None, "random" or one vertex id per robot')
        elif self.start_vertices is not None:
            sv = tuple(self.start_vertices)
            _check(all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in sv),
                   "start_vertices", self.start_vertices, "non-negative integer vertex ids")
            _check(len(sv) == self.n_robots, "start_vertices", self.start_vertices,
                   f"one vertex per robot ({self.n_robots} robots, got {len(sv)})")
            set_(self, "start_vertices", sv)
        if isinstance(self.anomalies, str):
            _check(self.anomalies == "random", "anomalies", self.anomalies,
                   'None, "random" or a tuple of vertex ids')
        elif self.anomalies is not None:
            an = tuple(self.anomalies)
            _check(all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in an),
                   "anomalies", self.anomalies, "non-negative integer vertex ids")
            _check(len(set(an)) == len(an), "anomalies", self.anomalies, "distinct vertices")
            set_(self, "anomalies", an)
        _check(isinstance(self.n_anomalies, int) and self.n_anomalies >= 1, "n_anomalies",
               self.n_anomalies, "an integer >= 1")
        for name in ("noise", "quorum_fraction"):
            v = getattr(self, name)
            _check(_finite(v) and 0.0 <= v <= 1.0, name, v, "a number in [0, 1]")
        _check(self.quorum_fraction > 0, "quorum_fraction", self.quorum_fraction, "> 0")
        if self.robot_noise is not None:
            rn = tuple(float(x) for x in self.robot_noise)
            _check(len(rn) == self.n_robots and all(0.0 <= x <= 1.0 for x in rn),
                   "robot_noise", self.robot_noise, f"{self.n_robots} numbers in [0, 1]")
            set_(self, "robot_noise", rn)
        for name in ("comm_range", "comm_timeout", "duration", "speed", "accel", "turn_rate",
                     "idleness_scale", "interference_distance", "interference_cooldown"):
            v = getattr(self, name)
            _check(_finite(v) and v > 0, name, v, "a finite number > 0")
        for name in ("goal_wait", "decision_delay", "interference_pause", "anomaly_appear_time",
                     "anomaly_on_time", "anomaly_off_time", "reward_consensus_bonus"):
            v = getattr(self, name)
            _check(_finite(v) and v >= 0, name, v, "a finite number >= 0")
        _check(self.anomaly_on_time == 0.0 or self.anomaly_off_time > 0.0, "anomaly_off_time",
               self.anomaly_off_time, "> 0 when anomaly_on_time > 0 (intermittent anomalies)")
        _check(_finite(self.reward_f_weight), "reward_f_weight", self.reward_f_weight,
               "a finite number")
        for name in ("interference", "visit_on_pass", "record_series", "record_trajectories"):
            v = getattr(self, name)
            _check(isinstance(v, bool), name, v, "True or False")
        _check(self.action_mode in ACTION_MODES, "action_mode", self.action_mode,
               f"one of {ACTION_MODES}")
        _check(self.reward in REWARD_MODES, "reward", self.reward, f"one of {REWARD_MODES}")
        _check(self.obs_mode in OBS_MODES, "obs_mode", self.obs_mode, f"one of {OBS_MODES}")
        if self.max_vertices is not None:
            _check(isinstance(self.max_vertices, int) and not isinstance(self.max_vertices, bool)
                   and self.max_vertices >= 1, "max_vertices", self.max_vertices,
                   "None or an integer >= 1")
        _check(self.invalid_action in INVALID_ACTION_MODES, "invalid_action",
               self.invalid_action, f"one of {INVALID_ACTION_MODES}")

    # ---- derived values -------------------------------------------------------------------
    @property
    def quorum(self) -> int:
        """q = ceil(quorum_fraction * n_robots), at least 1 (7 of 8 robots by default)."""
        return max(1, math.ceil(self.quorum_fraction * self.n_robots - 1e-9))

    def check_against(self, n_vertices: int, source: str = "map") -> None:
        """Raise ValueError when a vertex id in the config is not a vertex of the map."""
        for name in ("start_vertices", "anomalies"):
            vs = getattr(self, name)
            if isinstance(vs, tuple):
                bad = [v for v in vs if v >= n_vertices]
                if bad:
                    raise ValueError(
                        f"PatrolConfig.{name} = {vs!r}: vertex {bad[0]} is not a vertex of "
                        f"{source} (vertices 0..{n_vertices - 1})")
        if self.max_vertices is not None and self.max_vertices < n_vertices:
            raise ValueError(f"PatrolConfig.max_vertices = {self.max_vertices}: {source} has "
                             f"{n_vertices} vertices (the graph observation pads up to "
                             f"max_vertices, so it must be >= {n_vertices})")
        if self.anomalies == "random" and self.n_anomalies > n_vertices:
            raise ValueError(f"PatrolConfig.n_anomalies = {self.n_anomalies}: {source} has only "
                             f"{n_vertices} vertices")

    # ---- overrides and serialisation -------------------------------------------------------
    def replace(self, **changes: Any) -> PatrolConfig:
        """A copy with ``changes`` applied; an unknown option raises TypeError naming it."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise UnknownOptionError(f"unknown PatrolConfig option(s) {unknown}; "
                                     f"known: {sorted(known)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PatrolConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise TypeError naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise UnknownOptionError(f"unknown PatrolConfig option(s) {unknown}")
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
        return cls(**kw)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> PatrolConfig:
        return cls.from_dict(json.loads(text))
