"""navground's side of the navground backend: the world, the robots' bodies, replanning.

:func:`make_world` builds navground 0.7's ``navground.sim.World`` (``World.add_wall``,
``World.add_agent``; stepped with ``World.update(dt)``, navground_sim/src/world.cpp:100-126:
every agent senses, computes its command when its control period is due, and is actuated
through its kinematics' ``feasible_from_current``) with the walls as line obstacles and one
agent per robot (:func:`make_agent`).  :class:`Replanner` plans a stuck robot's way again on
the walls rasterised and inflated like the global costmap (:mod:`patrol_env.maps.plans`).
"""

from __future__ import annotations

import math

import numpy as np

from patrol_env.sim.events import SimError

#: seconds per world step: move_base's controller_frequency 5 Hz (params/move_base)
CONTROL_PERIOD = 0.2
#: seconds the velocity-obstacle behaviours look ahead: the reference DWA's sim_time
#: (base_local_planner_params.yaml; navground's default 10 s slows a robot to d / 10 before
#: any wall d metres ahead)
SIM_TIME = 1.5
#: metres within which the other robots are sensed: the costmap's obstacle_range
SENSING_RANGE = 2.5
#: metres from a waypoint at which the robot steers for the next one
WAYPOINT_SWITCH = 0.5
#: metres a travelling robot must move within ``planner_patience`` s not to abandon its leg
PROGRESS = 0.25
#: radians a robot turning in place must turn within ``planner_patience`` s (turning is progress)
TURN_PROGRESS = 0.5
#: metres per cell of the grid a stuck robot plans again on (the walls rasterised)
REPLAN_RESOLUTION = 0.1
#: the smallest goal tolerance (m) a body can meet (``goal_tolerance`` 0 asks for exactness)
MIN_GOAL_TOLERANCE = 0.05
#: wheel axis (m) of the differential drive: the wheel speed limit leaves ``speed`` at
#: ``turn_rate``, so the two limits act independently as in the reference's DWA
WHEEL_AXIS = 0.2


def navground():
    """The ``navground.core`` and ``navground.sim`` modules, or a clear error without them."""
    try:
        import navground.core as core
        import navground.sim as nsim
    except ImportError as exc:  # the optional extra
        raise SimError(
            "backend='navground' needs the navground package (the optional extra 'nav': "
            "pip install 'patrol_env[nav]')"
        ) from exc
    return core, nsim


def make_agent(core, nsim, cfg, i: int, x: float, y: float):
    """Robot i's body at rest at (x, y) heading 0 (the navground backend's module docstring)."""
    kin = core.kinematics.DynamicTwoWheelsDifferentialDriveKinematics(
        max_speed=cfg.motion.speed + 0.5 * WHEEL_AXIS * cfg.motion.turn_rate,
        wheel_axis=WHEEL_AXIS,
        max_angular_speed=cfg.motion.turn_rate,
        max_forward_speed=cfg.motion.speed,
        max_backward_speed=0.0,
        max_acceleration=cfg.motion.accel,
    )
    if cfg.motion.turn_accel > 0.0:
        kin.max_angular_acceleration = cfg.motion.turn_accel
    beh = core.Behavior.make_type(cfg.motion.local_planner)
    beh.optimal_speed = cfg.motion.speed
    beh.safety_margin = max(0.0, cfg.interference.costmap_robot_radius - cfg.motion.stage_radius)
    if cfg.motion.turn_accel > 0.0:  # no overshoot of the heading under the angular limit
        beh.rotation_tau = max(beh.rotation_tau, 0.5 / cfg.motion.turn_accel)
    if cfg.motion.local_planner in ("ORCA", "HRVO") and beh.has("time_horizon"):
        beh.set("time_horizon", SIM_TIME)
    if cfg.motion.local_planner == "ORCA":
        beh.set("static_time_horizon", SIM_TIME)
    sensing = nsim.state_estimations.BoundedStateEstimation(range=SENSING_RANGE)
    sensing.update_static_obstacles = True
    agent = nsim.Agent(
        radius=cfg.motion.stage_radius,
        behavior=beh,
        kinematics=kin,
        state_estimations=[sensing],
        control_period=CONTROL_PERIOD,
        id=i,
    )
    agent.pose = core.Pose2((x, y), 0.0)
    return agent


def make_world(nsim, walls, agents):
    """A navground world with the wall segments ``(x0, y0, x1, y1)`` and the agents."""
    world = nsim.World()
    for x0, y0, x1, y1 in walls:
        world.add_wall(nsim.Wall((x0, y0), (x1, y1)))
    for a in agents:
        world.add_agent(a)
    return world


def start_points(pos, vertices, radius: float) -> list[tuple[float, float]]:
    """Each robot's start position: its start vertex; robots that share one (two bodies
    cannot stand in one place) after the first, in id order, on a circle of two diameters
    round it, evenly spaced."""
    out, seen = [], {}
    for v in vertices:
        x, y = (float(c) for c in pos[v])
        k = seen.get(v, 0)
        seen[v] = k + 1
        if k:
            share = sum(1 for w in vertices if w == v) - 1
            a = 2.0 * math.pi * (k - 1) / share
            r = 4.0 * radius
            x, y = x + r * math.cos(a), y + r * math.sin(a)
        out.append((x, y))
    return out


class Replanner:
    """Global plans from anywhere to a vertex on the walls rasterised at ``REPLAN_RESOLUTION``
    and inflated like the global costmap; the grid is built at the first call, one search per
    goal vertex is kept."""

    def __init__(self, walls, pos) -> None:
        self.walls, self.pos = walls, pos
        self._grid = None
        self._trees: dict[int, np.ndarray] = {}

    def _costmap(self):
        if self._grid is None:
            from patrol_env.maps.plans import GridPlanner, inflated_costs, mask_from_walls

            occ, res, origin = mask_from_walls(self.walls, REPLAN_RESOLUTION)
            cost, _ = inflated_costs(occ, res)
            self._grid = (GridPlanner(cost), res, origin, occ.shape[0])
        return self._grid

    def way(self, x: float, y: float, g: int) -> list[tuple[float, float]] | None:
        """Waypoints from (x, y) to vertex g (both ends included), or None without a path."""
        from patrol_env.maps.walls import _simplify

        planner, res, (ox, oy), h = self._costmap()

        def cell(px, py):
            return planner.nearest_free(
                h - 1 - int(math.floor((py - oy) / res)), int(math.floor((px - ox) / res))
            )

        gx, gy = (float(c) for c in self.pos[g])
        root = cell(gx, gy)
        pred = self._trees.get(g)
        if pred is None:
            _, pred = planner.search(root)
            self._trees[g] = pred
        route = planner.path(pred, root, cell(x, y))
        if route is None:
            return None
        route.reverse()
        pts = [(x, y)] + [(ox + (c + 0.5) * res, oy + (h - 1 - r + 0.5) * res) for r, c in route]
        pts.append((gx, gy))
        return [pts[k] for k in _simplify(np.array(pts) / res, 1.0)]
