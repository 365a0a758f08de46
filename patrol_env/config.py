"""The one configuration object of an episode: frozen, validated, serialisable.

Every option of the model lives in :class:`PatrolConfig`.  Values that can be checked on their
own are checked in ``__post_init__``; values that need the map (start vertices, anomaly vertices)
are checked by :meth:`PatrolConfig.check_against` when the environment is built.  Overrides go
through :meth:`PatrolConfig.replace`, so a misspelt option raises instead of passing unnoticed::

    cfg = PatrolConfig(n_robots=8, noise=0.1)
    cfg2 = cfg.replace(comm_range=3.0)
    PatrolConfig.from_dict(cfg2.to_dict()) == cfg2   # True: every run can be replayed

It stays flat (what users write and files store) and derives the two layers
(:mod:`patrol_env.config_layers`): ``cfg.world``, what the simulator reads, and ``cfg.env``,
what only the env reads.  Options renamed since earlier versions (``RENAMED_OPTIONS``) load
under their former names, and an error about one names it as written.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any

from patrol_env.config_checks import (
    MAX_GRAPH_VERTICES,
    MAX_SCALE,
    MAX_WEIGHT,
    MIN_SCALE,
    ConfigError,
    UnknownOptionError,
    _choice,
    _flag,
    _integer,
    _number,
)
from patrol_env.config_layers import env_of, world_of
from patrol_env.config_legacy import (
    LEGACY_OPTIONS,
    RENAMED,
    as_written,
    from_legacy,
    modern_names,
)
from patrol_env.config_presets import FIDELITY_PRESETS, PRESET_FIELDS
from patrol_env.sim.world_checks import (  # noqa: F401  (the world's choices, re-exported)
    BACKENDS,
    BLOCKING_MODES,
    COMM_MODELS,
    EXCHANGE_TIMERS,
    FAILURE_MODES,
    FUSIONS,
    INTERFERENCE_MODES,
    LOCAL_PLANNERS,
    LOSS_MODELS,
    MAX_ANOMALY_CHANGES,
    MAX_FAILURES,
    MAX_GE_RATE,
    MAX_LENGTH,
    MAX_RATE,
    MAX_REPEATS,
    MAX_RESENDS,
    MAX_ROBOTS,
    MAX_TIME,
    MAX_VERTEX_ID,
    MEASUREMENT_UPDATES,
    MESSAGE_CHANNELS,
    MIN_RATE,
    MIN_REPEAT_TIME,
    READINGS_BEFORE_APPEAR,
    SENSE_AT,
    STALL_MODES,
    WORLD_FLAGS,
    WORLD_NUMBERS,
    check_on_map,
    check_world,
)
from patrol_env.sim.world_config import WORLD_PLACES

if TYPE_CHECKING:
    from patrol_env.config_layers import EnvConfig
    from patrol_env.sim.world_config import WorldConfig

ACTION_MODES = ("neighbors", "any")
REWARD_MODES = ("idleness", "visit", "none")
INVALID_ACTION_MODES = ("raise", "keep")
OBS_MODES = ("flat", "graph")
#: what the idleness column of the graph observation is built from (docs/env.md)
OBS_IDLENESS = ("shared", "known")
#: where the observation's team columns come from: the simulator ("team", the oracle) or what
#: each robot learnt over the coordination channel and its own sensing ("channels", honest)
OBS_KNOWLEDGE = ("team", "channels")

#: Every plain number option of the env layer: name -> (lo, hi, lo_open, zero allowed); the
#: world's are :data:`patrol_env.sim.world_checks.WORLD_NUMBERS` (docs/robustness.md).
_ENV_NUMBERS: dict[str, tuple[float, float, bool, bool]] = {
    "reward_f_weight": (-MAX_WEIGHT, MAX_WEIGHT, False, False),
    "reward_consensus_bonus": (0.0, MAX_WEIGHT, False, False),
    "reward_interval_weight": (0.0, MAX_WEIGHT, False, False),
    "idleness_scale": (MIN_SCALE, MAX_SCALE, False, False),
}
#: Every plain number option: world and env.
_NUMBERS = {**WORLD_NUMBERS, **_ENV_NUMBERS}
_ENV_FLAGS = ("obs_visit_stats", "record_series", "record_trajectories")
#: Every True/False option.
_FLAGS = WORLD_FLAGS + _ENV_FLAGS


@dataclass(frozen=True)
class PatrolConfig:
    """All options of a patrol episode (docs/model.md, docs/env.md).  Times in seconds, lengths in metres.

    Fidelity
        fidelity: "graph", "ros", "fork" or "ros_2014": the preset for ``PRESET_FIELDS``
            (the motion, timing, interference and blocking constants and the belief-exchange
            and sensing options; fields left None take the preset's value, explicit values
            win).  The resolved values are stored, so a config replays exactly from JSON.
            docs/model.md tabulates the presets.
        backend: "events" (the exact event simulator, the default) or "navground" (robots as
            discs moved by navground's world through the map's walls, stepped at the 0.2 s
            control period; needs the optional extra ``nav`` and a map with a floor plan;
            docs/model.md, "The navground backend").  Under "navground" the bodies replace the
            event model's motion, interference and blocking options (speed and acceleration
            come from ``speed``, ``accel``, ``turn_rate``, ``turn_accel``; the goal counts as
            reached within ``goal_tolerance``; a leg without progress for
            ``planner_patience`` s runs move_base's recovery cycle under ``planner_recovery``, then
            the back-up and the resends; stalls follow ``stall_probability``); perception,
            exchanges, visits, anomalies, message loss and metrics are shared.
        local_planner: the navground behaviour driving each body under ``backend="navground"``:
            "ORCA" (default), "HL", "HRVO" or "SocialForce" (docs/model.md: HL is several times
            slower than ORCA, SocialForce some hundred times).
    Team and map
        map: built-in map name or path of a ``.graph`` file (informational when a graph object
            is passed to :func:`patrol_env.make`; replay needs a name or path).
        n_robots: team size n >= 1.
        start_vertices: one vertex per robot, or None for the default rule (patrolling_sim
            ``initial_poses.txt`` entry beside the map when there is one, else farthest-point
            spreading from vertex 0, ties to the lowest id), or "random": distinct vertices
            drawn from the episode generator at each reset.
    Ground truth and sensing
        anomalies: anomalous vertices; None = one anomaly at the vertex farthest (path length)
            from vertex 0 (ties lowest id); "random" = ``n_anomalies`` distinct vertices drawn
            from the episode generator at reset.
        n_anomalies: how many vertices ``anomalies="random"`` draws.
        anomaly_appear_time: the anomalies are present from this time on (S* = 0 before).
            Preset: graph and ros 0, fork 50 (the fork's params/anomaly/anomaly_params.txt).
        anomaly_on_time, anomaly_off_time: intermittent anomalies: from their appearance they
            stay on for ``anomaly_on_time`` s, then off for ``anomaly_off_time`` s, and so on
            (``anomaly_on_time = 0``, the default, means static).
        anomaly_schedule, anomaly_appear_rate, anomaly_vanish_rate, anomaly_move_rate:
            dynamic anomalies (:mod:`patrol_env.sim.anomalies`): explicit changes
            ``((time, vertex, on), ...)`` with time > 0 and on in {0, 1}, or random rates per
            hour (new anomalies appear at random vertices; each anomaly vanishes / moves to a
            random neighbour).  Either the schedule or the rates; not with intermittent
            anomalies or an appear time.  The initial anomalies are ``anomalies``.
        noise: sensor flip probability p in [0, 1].
        robot_noise: optional per-robot flip probability p_r; the effective flip of robot r is
            ``p + p_r - 2 p p_r``.
        vertex_noise: optional per-vertex flip probability w_v (one per vertex of the map): a
            third independent flip, so the reading is truth XOR flip(p) XOR flip(w_v) XOR
            flip(p_r) (the fork's per-vertex ``graph_weightings.txt`` combined with the
            robot's ``agent_weightings.txt``).  None (every preset) = no per-vertex flip.
        sense_at: "arrival" (a robot measures the vertex it reaches) or "next_goal" (it
            measures the goal it chooses, at the moment it chooses it, as the fork's
            ``call_anomaly_service(next_vertex)``; the start vertex is then not measured at
            t = 0, and no measurement follows an abandoned leg).  Preset: fork "next_goal".
        reading_before_appear: "sensor" (before ``anomaly_appear_time`` the sensor reads
            S* = 0 with its noise) or "zero" (every reading before it is 0, noise-free and
            drawing nothing: the fork's anomaly service leaves its response at the default
            false until the appearance time).  Preset: fork "zero".
        measurement_update: "fuse" (the reading is fused into the belief with ``fusion``) or
            "overwrite" (the belief becomes the reading, as the fork).  Preset: fork
            "overwrite".
        fusion: belief fusion in exchanges (and measurements under "fuse"): "clip" =
            ``clip(x + y, -1, 1)`` on codes (symmetric; 0 with 1 gives 1/2); "fork" = the
            fork's ``three_val_pairwise_comp``: the other robot's decided value wins, the
            initiator's own value stays only where the other's is 1/2 (so 0 with 1 gives 1
            when the initiator holds 0, and 0 when it holds 1).  Preset: fork "fork".
    Communication (belief exchange)
        comm_range: exchange range in metres (> 0).  Preset: graph and ros 5, fork 4.
        comm_timeout: minimum time between two exchanges of the same pair (> 0: robots that
            stay in range exchange again every timeout).  Preset: graph and ros 30, fork 5.
        exchange_timers: "pair" (one timer per pair; both robots end with the fused vector)
            or "robot" (the fork's one-sided exchange: each robot keeps its own clock per
            other robot; when its clock has run ``comm_timeout`` and the other is in range it
            initiates an exchange, both robots end with the fused vector and only the
            initiator's clock restarts; each initiated exchange counts).  Preset: fork
            "robot".
    Motion
        duration: episode length (truncation), > 0.
        speed, accel: trapezoidal profile v (m/s) and a (m/s^2).
        turn_rate: w in rad/s for the turn at a goal.
        turn_accel: angular acceleration limit (rad/s^2) of the turn at a goal: the turn takes
            the triangle/trapezoid time of the angle under ``turn_rate`` and ``turn_accel``;
            0 = no limit (the turn takes ``angle / turn_rate``).  Preset: graph 0, ros 0.75.
        goal_tolerance: a goal counts as reached once the robot is within this path length of
            it; the robot stops there, on the last edge, and its next leg starts from that
            point.  Preset: graph 0, ros 0.40.
        start_jitter: robot i's first departure waits U(0, start_jitter) s, drawn from the
            episode generator at reset (0 draws nothing).
        message_delay: departure waits this long per coordination message the policy sends
            with the decision (``CoordinationView.send``).  Preset: 0.2, ros_2014 0.
        message_channel: how the scripted policies' coordination messages travel (read by
            ``baselines.delivery``): "global" (every robot reads every message at once) or
            "agent_loop" (as in the reference agent: each robot keeps its own tables, updated
            when a message reaches it ``message_delay`` after it was sent, and DTAP's
            departures wait its auction rounds).  Preset: graph "global", the others
            "agent_loop".
        decision_delay: plain extra wait at each goal (a saved config's ``goal_wait`` is
            added to it: the two were summed).
        interference_mode: "none" (no interference), "pause" (the higher-id robot stops in
            place for ``interference_pause`` and resumes), "ros" (it cancels its goal,
            decelerates to rest at ``accel``, waits ``interference_pause`` and re-accelerates
            toward the same goal; after ``interference_resend_limit`` resends on one leg it
            abandons the leg and decides again, no visit registered) or "until_apart" (the
            2014 rule: one interference is counted when the robot, with a goal, comes within
            ``interference_distance`` of a lower-id robot, and none again until it is farther
            than that from every lower-id robot or has a new goal; its motion is unchanged).
            Preset: graph "pause", ros and fork "ros", ros_2014 "until_apart".  A saved
            config's ``interference_mode="none"`` loads as "none".
        interference_distance, interference_pause, interference_cooldown: 2.0 m, 0.5 s, 10 s.
        interference_resend_limit: resends per leg before the leg is abandoned ("ros"; 3;
            ros_2014 ``MAX_RESENDS``: that version resends an aborted goal without limit).
        blocking: "none" (robots pass through each other) or "yield" (robots as obstacles: a
            moving robot whose centre comes within ``blocking_clearance`` of a lower-id robot
            stops there and waits until that robot is farther than the clearance, then
            ``blocking_resume_delay`` more, and re-accelerates from rest toward its goal).
            Preset: graph "none", ros "yield".
        blocking_clearance: 0.66 m = two reference robot radii (costmap robot_radius 0.33);
            ros_2014 0.32 (that version's robot_radius 0.16).
        blocking_resume_delay: 0.2 s = one period of the reference local planner (5 Hz).
        narrow_passages: robots as obstacles in single-lane passages (docs/model.md,
            "Meetings in narrow passages"): an edge whose passage width (from the map's
            occupancy image, :mod:`patrol_env.maps.passages`; wide when unknown) is below
            ``3 costmap_robot_radius + stage_radius`` is single-lane; on a head-on meeting there
            the robot nearer the passage end behind it (ties: the higher id) turns, drives back
            to that end, waits until the other has passed it, turns and goes on; the other
            waits where it met it until the yielder is out.  Needs ``blocking="yield"``:
            True with another blocking mode is a ConfigError naming the fix; not given, it is
            the preset's value when blocking is "yield", else False (also after
            ``replace(blocking=...)``).  Preset: graph False, ros True.
        lane_widths: the widths that decide which edges are single-lane under
            ``narrow_passages``: "chord" (default, every preset), the width table of the
            straight segment (:func:`patrol_env.maps.passages.edge_widths`), or "plans", the
            width along the edge's global plan through the costmap, the narrower of its two
            directions (:func:`patrol_env.maps.plans.plan_widths`; a map without an occupancy
            image is a MapError).  Bodies meeting head-on pass each other where the planned
            width admits two (docs/model.md, "Scripted encounters per edge").
        head_on_avoidance: a head-on meeting on a wide edge under ``interference_mode="ros"``:
            "none" (default, every preset), the interference stop alone, or "orca", the stop
            plus ``10.2 s m / L`` (L the edge's length) of extra wait for the robot that stops,
            the time two bodies under ORCA lose beyond the stop by turning aside and slowing
            (:mod:`patrol_env.sim.head_on`; docs/model.md, "Head-on meetings on wide edges").
        costmap_robot_radius: move_base's costmap robot_radius (costmap_common_params): the
            single-lane threshold above.  Preset: 0.33 m; ros_2014 0.16 (that version's
            costmap_common_params).
        stage_radius: 0.225 m, the Stage robot's disc (crobot.inc); stalls below 2x this
            (a saved config's ``robot_radius``).
        planner_recovery: move_base's recovery on a blocked path: a robot blocked for
            ``5 planner_patience + 2 recovery_rotate_time`` (four recovery behaviours, each
            after the planner's patience, then the abort) backs up for ``backup_time`` and
            resends its goal (one of ``interference_resend_limit`` resends on the leg; after
            them it abandons the leg and decides again).  Preset: graph False, ros True
            (a saved config's ``recovery``).
        planner_patience: 5 s (move_base default).  recovery_rotate_time: 0.05 s (one 20 Hz
            cycle of rotate_recovery, which stops at once under yaw_goal_tolerance 6.28).
        backup_time: 1.01 s (PatrolAgent::backup(): 101 cycles at 100 Hz).
        stall_probability: chance that a collision (a robot moving closer than
            ``2 stage_radius`` to one it blocked) stalls both, drawn from the episode's own
            stall stream; 0 (default) = never.  No reference pins it.
        stall_mode: "recover" (both robots stay put for one recovery cycle, the abort and the
            backup, then abandon their legs) or "dead_robot" (they stay put for
            ``dead_robot_time``, then abandon their legs).
        dead_robot_time: 300 s (the monitor's DEAD_ROBOT_TIME).
    Message loss and radio (docs/model.md, "Message loss and radio models"; sim/channel.py)
        message_loss: Bernoulli drop probability in [0, 1] of each coordination message per
            receiver on ``message_channel="agent_loop"`` (refused under "global").
        exchange_loss: Bernoulli drop probability in [0, 1] of each belief-exchange attempt (a
            lost attempt fuses nothing and restarts the pair's timer like an exchange).
        message_loss_model, exchange_loss_model: "bernoulli" (the probability above) or
            "gilbert_elliott" (bursty: the matching ``*_gilbert_elliott`` tuple; the Bernoulli
            probability must then be 0).
        message_gilbert_elliott, exchange_gilbert_elliott: None, or ``(loss_good, loss_bad,
            good_to_bad, bad_to_good)``: the loss probability in each state (in [0, 1]) and the
            switching rates per second (in (0, 1000]); given iff the model is
            "gilbert_elliott".
        comm_model: "disc" (delivered iff in range: exchanges within ``comm_range``, messages
            everywhere) or "exponential" (delivery also needs a draw with probability
            ``exp(-d / comm_decay_length)``, d the robots' distance).
        comm_decay_length: metres, in (0, MAX_LENGTH] (10); read only by "exponential".
        visit_on_pass: vertices passed on the way to a goal register visits (and measurements).
    Robot failures (docs/model.md, "Robot failures"; all off by default)
        failures: a schedule of ``(time s, robot id)`` failures, ids 0-based (robot_2 is 2);
            times finite and >= 0, ids in [0, n_robots); a list of lists (JSON, TOML) is
            accepted and stored as a sorted tuple of tuples.  A failure of a robot already
            failed then does nothing.
        failure_rate: random failures per robot per hour (exponential lifetimes of mean
            ``3600 / failure_rate`` s, drawn from the failures' own child stream of the episode
            generator; a recovered robot draws a new lifetime); 0 (default) = none.
            Scheduled and random failures combine.
        failure_mode: "stop" (the robot halts where it is and stays an obstacle, but senses,
            decides and exchanges nothing) or "vanish" (it leaves the world: no obstacle, no
            contacts).
        failure_recovery_time: None (default): a failed robot never comes back; else it comes
            back this many seconds after failing, where it halted, with unknown beliefs, and
            decides again (a saved config's ``recovery_time``).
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
            mode (None: the map's m; must be >= m and <= 4096), so one policy fits maps of
            several sizes.
        obs_visit_stats: graph mode only: two more per-vertex columns, the mean of v's completed
            revisit intervals so far / ``idleness_scale`` (0 before the first) and ``1 / (c_v +
            1)`` for its c_v completed intervals (the weight of v's next interval in that mean),
            from the broadcast visits; the state that the paper's average idleness (and the
            ``reward_interval_weight`` term) depends on.
        obs_idleness: graph mode only: what the idleness column [0] is built from.
            "shared" (default): the simulator's team-wide last visits (every robot knows every
            visit at once, whatever the message channel does).  "known": each robot's own
            table: its own visits, plus each visit of another robot whose visit message the
            message channel delivers to it (``sim.message_delivered(sender, receiver, t)``, one
            draw per visit and working receiver; with no message loss every visit arrives and
            the two coincide).  Meant for learned policies: the draws come from the message
            channel's stream, which scripted policies' messages also use.
        obs_knowledge: where the observation's columns about the team come from (flat and
            graph modes, the batched env; :mod:`patrol_env.sim.knowledge`).  "team"
            (default, the oracle observation): the simulator's idleness, every robot's goal
            and position, a failure known at once.  "channels" (the honest observation):
            robot i's own tables, fed only by the coordination messages the classics use
            (each visit and each decision is a message to every other robot, delivered
            ``message_delay`` later under ``message_channel="agent_loop"``, at once under
            "global", each delivery drawn with the message channel's loss and radio model
            from its own stream), and by seeing the robots within ``comm_range``; a failed
            robot is only silent.  ``state()`` keeps the full state either way.  It includes
            what ``obs_idleness="known"`` does (the idleness column is then the same either
            way).
        reward: "idleness" (team: minus the time integral of the mean instantaneous idleness,
            divided by ``idleness_scale**2``), "visit" (own: idleness of each vertex the robot
            visits, divided by ``idleness_scale``) or "none".
        reward_f_weight: added team term ``w * (F(t) - F(t_prev))`` (pooled F-score change).
        reward_consensus_bonus: added team term, paid once when consensus is first reached.
        reward_interval_weight: w >= 0, added team term: per registered visit that closes a
            revisit interval, ``-w * duration / (m * idleness_scale**2)`` times the change of
            the sum over vertices of the mean revisit interval, so an episode's terms sum to
            ``-w * duration / idleness_scale**2`` times the average idleness (a vertex with no
            interval yet counting 0); patrol_env/reward.py.
        idleness_scale: seconds per unit of idleness in observations and rewards.
        quorum_fraction: q = ceil(quorum_fraction * n) robots make a quorum (0.85 -> 7 of 8).
    Recording (for plots; off keeps episodes fast)
        record_series: keep the system-error and consensus-progress time series.
        record_trajectories: keep every robot's vertex-arrival log.
        Either flag also keeps the whole visit and exchange logs; with neither they keep only
        their latest entries (``patrol_env.sim.core.LOG_WINDOW``), so memory stays flat.
    """

    fidelity: str = "graph"
    backend: str = "events"
    local_planner: str = "ORCA"
    map: str = "office"
    n_robots: int = 8
    start_vertices: tuple[int, ...] | str | None = None
    anomalies: tuple[int, ...] | str | None = None
    n_anomalies: int = 1
    anomaly_appear_time: float | None = None
    anomaly_on_time: float = 0.0
    anomaly_off_time: float = 0.0
    anomaly_schedule: tuple[tuple[float, int, int], ...] | None = None  # dynamic anomalies
    anomaly_appear_rate: float = 0.0
    anomaly_vanish_rate: float = 0.0
    anomaly_move_rate: float = 0.0
    noise: float = 0.0
    robot_noise: tuple[float, ...] | None = None
    vertex_noise: tuple[float, ...] | None = None
    sense_at: str | None = None
    reading_before_appear: str | None = None
    measurement_update: str | None = None
    fusion: str | None = None
    comm_range: float | None = None
    comm_timeout: float | None = None
    exchange_timers: str | None = None
    duration: float = 3600.0
    speed: float | None = None
    accel: float | None = None
    turn_rate: float | None = None
    turn_accel: float | None = None
    goal_tolerance: float | None = None
    start_jitter: float | None = None
    message_delay: float | None = None
    message_channel: str | None = None
    decision_delay: float | None = None
    interference_mode: str | None = None
    interference_resend_limit: int | None = None
    blocking: str | None = None
    blocking_clearance: float | None = None
    blocking_resume_delay: float | None = None
    interference_distance: float | None = None
    interference_pause: float | None = None
    interference_cooldown: float | None = None
    narrow_passages: bool | None = None
    lane_widths: str = "chord"
    head_on_avoidance: str = "none"
    costmap_robot_radius: float | None = None
    stage_radius: float = 0.225
    planner_recovery: bool | None = None
    planner_patience: float = 5.0
    recovery_rotate_time: float = 0.05
    backup_time: float = 1.01
    stall_probability: float = 0.0
    stall_mode: str = "recover"
    dead_robot_time: float = 300.0
    message_loss: float = 0.0
    exchange_loss: float = 0.0
    message_loss_model: str = "bernoulli"
    exchange_loss_model: str = "bernoulli"
    message_gilbert_elliott: tuple[float, float, float, float] | None = None
    exchange_gilbert_elliott: tuple[float, float, float, float] | None = None
    comm_model: str = "disc"
    comm_decay_length: float = 10.0
    visit_on_pass: bool = False
    failures: tuple[tuple[float, int], ...] = ()
    failure_rate: float = 0.0
    failure_mode: str = "stop"
    failure_recovery_time: float | None = None
    action_mode: str = "neighbors"
    invalid_action: str = "keep"
    obs_mode: str = "flat"
    max_vertices: int | None = None
    obs_visit_stats: bool = False
    obs_idleness: str = "shared"
    obs_knowledge: str = "team"
    reward: str = "idleness"
    reward_f_weight: float = 0.0
    reward_consensus_bonus: float = 0.0
    reward_interval_weight: float = 0.0
    idleness_scale: float = 100.0
    quorum_fraction: float = 0.85
    record_series: bool = False
    record_trajectories: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        _choice("fidelity", self.fidelity, tuple(FIDELITY_PRESETS))
        narrow_given = self.narrow_passages is not None
        for name, value in FIDELITY_PRESETS[self.fidelity].items():
            if getattr(self, name) is None:
                set_(self, name, value)
        if not narrow_given and self.blocking != "yield":
            set_(self, "narrow_passages", False)  # a preset's narrow passages need its blocking
        check_world(self, WORLD_PLACES, set_)  # the world's rules (sim/world_checks.py)
        for name, (lo, hi, lo_open, zero) in _ENV_NUMBERS.items():
            set_(self, name, _number(name, getattr(self, name), lo, hi, lo_open=lo_open, zero=zero))
        for name in _ENV_FLAGS:
            set_(self, name, _flag(name, getattr(self, name)))
        _choice("action_mode", self.action_mode, ACTION_MODES)
        _choice("reward", self.reward, REWARD_MODES)
        _choice("invalid_action", self.invalid_action, INVALID_ACTION_MODES)
        _choice("obs_mode", self.obs_mode, OBS_MODES)
        if self.max_vertices is not None:
            set_(
                self,
                "max_vertices",
                _integer("max_vertices", self.max_vertices, 1, MAX_GRAPH_VERTICES),
            )
        _choice("obs_idleness", self.obs_idleness, OBS_IDLENESS)
        if self.obs_idleness != "shared" and self.obs_mode != "graph":
            raise ConfigError(
                f"PatrolConfig.obs_idleness = {self.obs_idleness!r}: the per-robot idleness "
                f"tables belong to the graph observation, but obs_mode = {self.obs_mode!r} "
                f"(set obs_mode='graph')"
            )
        _choice("obs_knowledge", self.obs_knowledge, OBS_KNOWLEDGE)
        if self.obs_knowledge == "channels" and self.obs_visit_stats:
            raise ConfigError(
                "PatrolConfig.obs_visit_stats = True: the visit-statistics columns are built "
                "from the team-wide visits, which obs_knowledge = 'channels' does not give a "
                "robot (set obs_visit_stats=False or obs_knowledge='team')"
            )
        if self.obs_visit_stats and self.obs_mode != "graph":
            raise ConfigError(
                f"PatrolConfig.obs_visit_stats = True: the visit-statistics "
                f"columns belong to the graph observation, but obs_mode = "
                f"{self.obs_mode!r} (set obs_mode='graph')"
            )

    # ---- derived values -------------------------------------------------------------------
    @property
    def quorum(self) -> int:
        """q = ceil(quorum_fraction * n_robots), at least 1 (7 of 8 robots by default)."""
        return self.world.quorum

    @cached_property
    def world(self) -> WorldConfig:
        """What the simulator reads, grouped by mechanism
        (:class:`patrol_env.sim.world_config.WorldConfig`; docs/env.md, "Config layers")."""
        return world_of(self)

    @cached_property
    def env(self) -> EnvConfig:
        """What only the env layer reads: observation, action, reward, recording
        (:class:`patrol_env.config_layers.EnvConfig`)."""
        return env_of(self)

    def check_against(self, n_vertices: int, source: str = "map") -> None:
        """Raise ConfigError when a vertex id in the config is not a vertex of the map, or when
        the default start rule would have to stack robots (``n_robots`` > vertices and no
        ``start_vertices``: give them explicitly to share vertices on purpose)."""
        check_on_map(self, n_vertices, source)  # the world's (sim/world_checks.py)
        if self.max_vertices is not None and self.max_vertices < n_vertices:
            raise ConfigError(
                f"PatrolConfig.max_vertices = {self.max_vertices}: {source} has "
                f"{n_vertices} vertices (the graph observation pads up to "
                f"max_vertices, so it must be >= {n_vertices})"
            )

    # ---- overrides and serialisation -------------------------------------------------------
    def replace(self, **changes: Any) -> PatrolConfig:
        """A copy with ``changes`` applied; an unknown option raises TypeError naming it.

        Changing ``fidelity`` re-applies the preset to every preset field not in ``changes``.
        """
        changes, renamed = modern_names(changes)
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise UnknownOptionError(unknown_options_message(unknown, known))
        if "fidelity" in changes:
            changes = {**{k: None for k in PRESET_FIELDS}, **changes}
        elif "blocking" in changes and "narrow_passages" not in changes:
            changes = {**changes, "narrow_passages": None}  # follows the new blocking mode
        with as_written(renamed):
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
        if not isinstance(data, Mapping):
            raise ConfigError(
                f"PatrolConfig.from_dict needs a mapping of options, got "
                f"{type(data).__name__}: {data!r}"[:300]
            )
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known - set(LEGACY_OPTIONS) - set(RENAMED))
        if unknown:
            raise UnknownOptionError(unknown_options_message(unknown, known))
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
        return cls(**from_legacy(kw))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> PatrolConfig:
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"PatrolConfig.from_json: not a JSON object: {exc}") from None
        return cls.from_dict(data)


def unknown_options_message(unknown, known) -> str:
    """One short line naming each unknown option with its closest known ones ("did you
    mean"), or what replaced it for an option of an older version (``LEGACY_OPTIONS``); the
    full list of fields is left to the docs, not printed."""
    import difflib

    parts = []
    n_known = len(known)
    known = set(known) | set(RENAMED)
    for k in sorted(map(str, unknown)):
        if k in LEGACY_OPTIONS:
            parts.append(f"{k!r} ({LEGACY_OPTIONS[k]})")
            continue
        close = difflib.get_close_matches(k, sorted(known), n=1, cutoff=0.6)
        parts.append(f"{k!r} (did you mean {close[0]!r}?)" if close else repr(k))
    noun = "option" if len(parts) == 1 else "options"
    return (
        f"unknown PatrolConfig {noun} {', '.join(parts)}; the {n_known} fields are in "
        "help(patrol_env.PatrolConfig) and docs/env.md"
    )


def _checked_init(init):
    """``PatrolConfig.__init__`` that names an unknown keyword with "did you mean" (an
    :class:`UnknownOptionError`, a TypeError) instead of Python's bare message."""
    import functools

    @functools.wraps(init)
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs, renamed = modern_names(kwargs)
        known = {f.name for f in fields(PatrolConfig)}
        unknown = set(kwargs) - known
        if unknown:
            raise UnknownOptionError(unknown_options_message(unknown, known))
        with as_written(renamed):
            init(self, *args, **kwargs)

    return __init__


PatrolConfig.__init__ = _checked_init(PatrolConfig.__init__)  # type: ignore[method-assign]

#: the renamed options (:data:`patrol_env.config_legacy.RENAMED`)
RENAMED_OPTIONS = RENAMED
