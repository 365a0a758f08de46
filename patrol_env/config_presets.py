"""The fidelity presets of :class:`patrol_env.config.PatrolConfig` (docs/model.md, "Fidelity"):
the values each preset gives to the fields of ``PRESET_FIELDS`` left unset."""

from __future__ import annotations

from typing import Any

#: the fidelity presets (docs/model.md, "Fidelity"): the values they give to the fields below
#: when those are not set explicitly.  "graph" is the graph-level model; "ros" adds the
#: mechanisms of the reference ROS/Stage simulator with its constants (patrolling_sim
#: params/move_base/base_local_planner_params.yaml: acc_lim_th 0.75, xy_goal_tolerance 0.40;
#: src/PatrolAgent.cpp: cancel, wait, resend the goal on interference); "fork" is "ros" plus
#: the belief and sensing code of the study authors' fork (Morphdust/patrolling_sim d643153:
#: 4 m / 5 s exchanges with one-sided per-robot timers, the next goal measured, a measurement
#: overwrites, its fusion, the anomaly from 50 s; docs/model.md cites file:line for each);
#: "ros_2014" is the 2014 version of the reference (patrolling_sim 5eb6f95, docs/model.md
#: "The ros_2014 preset"): its move_base parameters (robot_radius 0.16), no message delay, no
#: resend limit, and its interference rule ("until_apart": counted, no stop).  Every preset
#: gives every field of ``PRESET_FIELDS``.
_GRAPH_BELIEFS = {
    "comm_range": 5.0,
    "comm_timeout": 30.0,
    "exchange_timers": "pair",
    "sense_at": "arrival",
    "measurement_update": "fuse",
    "fusion": "clip",
    "anomaly_appear_time": 0.0,
    "reading_before_appear": "sensor",
}
#: the motion and timing constants every preset shares (max_vel_x 1.0, acc_lim_x 0.5,
#: max_rot_vel 1.0; INTERFERENCE_DISTANCE 2 m)
_COMMON_MOTION = {
    "speed": 1.0,
    "accel": 0.5,
    "turn_rate": 1.0,
    "start_jitter": 1.0,
    "decision_delay": 0.0,
    "interference_distance": 2.0,
    "interference_pause": 0.5,
    "interference_cooldown": 10.0,
    "blocking_resume_delay": 0.2,
}
_ROS_MOTION = {
    **_COMMON_MOTION,
    "turn_accel": 0.75,
    "goal_tolerance": 0.40,
    "interference_mode": "ros",
    "interference_resend_limit": 3,
    "message_delay": 0.2,
    "message_channel": "agent_loop",
    "blocking": "yield",
    "blocking_clearance": 0.66,
    "narrow_passages": True,
    "planner_recovery": True,
    "costmap_robot_radius": 0.33,
}
FIDELITY_PRESETS: dict[str, dict[str, Any]] = {
    "graph": {
        **_COMMON_MOTION,
        "turn_accel": 0.0,
        "goal_tolerance": 0.0,
        "interference_mode": "pause",
        "interference_resend_limit": 3,
        "message_delay": 0.2,
        "message_channel": "global",
        "blocking": "none",
        "blocking_clearance": 0.66,
        "narrow_passages": False,
        "planner_recovery": False,
        "costmap_robot_radius": 0.33,
        **_GRAPH_BELIEFS,
    },
    "ros": {**_ROS_MOTION, **_GRAPH_BELIEFS},
    "fork": {
        **_ROS_MOTION,
        "comm_range": 4.0,
        "comm_timeout": 5.0,
        "exchange_timers": "robot",
        "sense_at": "next_goal",
        "measurement_update": "overwrite",
        "fusion": "fork",
        "anomaly_appear_time": 50.0,
        "reading_before_appear": "zero",
    },
    "ros_2014": {
        **_COMMON_MOTION,
        "turn_accel": 0.75,
        "goal_tolerance": 0.40,
        "interference_mode": "until_apart",
        "interference_resend_limit": 10**6,
        "message_delay": 0.0,
        "message_channel": "agent_loop",
        "blocking": "yield",
        "blocking_clearance": 0.32,
        "narrow_passages": True,
        "planner_recovery": True,
        "costmap_robot_radius": 0.16,
        **_GRAPH_BELIEFS,
    },
}
PRESET_FIELDS = tuple(FIDELITY_PRESETS["graph"])
assert all(set(p) == set(PRESET_FIELDS) for p in FIDELITY_PRESETS.values())
