"""The controller layer of the navground backend under ``recovery`` (docs/model.md, "The
navground backend"): move_base's recovery cycle on a stuck body, the abort, PatrolAgent's
back-up and the resent goal, and stalls after a collision.  These are methods of
:class:`~patrol_env.sim.navground_backend.NavgroundMotion`, kept in their own module.

Reference: up: = davidbsp/patrolling_sim 560839a, nav: = ros-planning/navigation 9ad6441.
move_base runs its default recovery behaviours, each followed by a new plan and another
``planner_patience`` (nav:move_base/src/move_base.cpp:952-978, 1105-1137), then aborts the
goal (:980-995); PatrolAgent's ``goalDoneCallback`` backs up (``backup()``, up:src/PatrolAgent.cpp:
536-542, 625-665) and sets ``ResendGoal``; the main loop resends while
``resend_goal_count < 3``, else calls ``onGoalNotComplete`` (up:src/PatrolAgent.cpp:311-322).
"""

from __future__ import annotations

from patrol_env.sim.motion import INF

#: move_base's default recovery behaviours before an abort (conservative reset, rotate,
#: aggressive reset, rotate; nav:move_base/src/move_base.cpp:1105-1137)
RECOVERY_BEHAVIOURS = 4


def recovery_step(self, i: int, t: float) -> None:
    """Robot i has made no progress for ``planner_patience`` s (again): move_base's next
    recovery behaviour (conservative reset, rotate, aggressive reset, rotate: each a new
    global plan from where it stands, the rotations ``recovery_rotate_time`` s), or, after
    the four, the abort: PatrolAgent's back-up (``backup_time`` s standing), one of the
    leg's ``interference_resend_limit`` resends (docs/model.md, "Meetings in narrow
    passages"; :func:`backed_up`)."""
    cfg = self.cfg
    k = self.stage[i]
    due = self.due[i]  # the times run on from the stuck spell's start, not the steps
    if k < RECOVERY_BEHAVIOURS:
        self._new_plan(i, t)
        self.stage[i] = k + 1
        rotate = cfg.interference.recovery_rotate_time if k % 2 else 0.0
        self.due[i] = due + cfg.interference.planner_patience + rotate
        return
    blk = self.sim.blocking.state
    blk.recoveries[i] += 1
    self.rob.leg_stops[i] += 1
    self.agents[i].behavior.target = self.core.Target.Stop()
    self.agents[i].twist = self.core.Twist2((0.0, 0.0), 0.0)
    self.targeted[i] = False
    self.backup_until[i] = due + cfg.interference.backup_time
    self.stop_from[i] = self.mark[i][0]  # the stuck spell and the back-up are time lost
    self._backed_up(i, t)


def backed_up(self, i: int, t: float) -> None:
    """Robot i backing up after an abort: at the end it resends its goal (a new plan from
    where it stands, the recovery cycle from the start), or past the leg's resends it
    abandons the leg."""
    end = self.backup_until[i]
    if t < end:
        return
    self.backup_until[i] = -INF
    self.sim.blocking.lose(i, self.stop_from[i], end)
    rob = self.rob
    if rob.leg_stops[i] > self.cfg.interference.resend_limit:
        rob.aborted[i] += 1
        self._abandon(i, t)
        return
    self._new_plan(i, t)
    self.mark[i] = (end, self.xs[i], self.ys[i], float(self.agents[i].orientation))
    self.stage[i] = 0
    self.due[i] = end + self.cfg.interference.planner_patience


def collide(self, i: int, j: int, t: float) -> None:
    """Bodies i and j collided in the step to t (navground's ``World.collisions``): with
    ``stall_probability`` (one draw of the event model's stall stream) both stall where
    they are for the stall time (``stall_mode``: one recovery cycle and the back-up, or
    ``dead_robot_time``), then abandon their legs."""
    blk = self.sim.blocking.state
    blk.stall_draws += 1
    if self.stall_rng.random() >= self.cfg.interference.stall_probability:
        return
    blk.stalls += 1
    until = t + self.stall_for
    for r in (i, j):
        self.agents[r].behavior.target = self.core.Target.Stop()
        self.agents[r].twist = self.core.Twist2((0.0, 0.0), 0.0)
        self.targeted[r] = False
        self.stopping[r] = False
        self.hold_until[r] = -INF
        self.backup_until[r] = -INF
        self.stall_until[r] = until
        self.sim.blocking.lose(r, t, until)


def stalled(self, i: int, t: float) -> None:
    """Robot i stalled by a collision: at the end of the stall it abandons its leg."""
    if t < self.stall_until[i]:
        return
    self.stall_until[i] = -INF
    self.rob.aborted[i] += 1
    self._abandon(i, t)


def new_plan(self, i: int, t: float) -> bool:
    """A new global plan for robot i from where it stands to its goal through the
    costmap (move_base after a recovery behaviour, or a resent goal); False (the plan
    kept) when there is none."""
    x, y = self.xs[i], self.ys[i]
    way = self.replanner.way(x, y, self.rob.goal[i])
    if way is None:
        return False
    self.way[i] = way
    self.way_vertex[i] = {}
    self.way_k[i] = 1
    last = len(way) == 2
    self.agents[i].behavior.target = self.core.Target.Point(way[1], self.tol if last else 0.0)
    self.targeted[i] = True
    return True


def replan(self, i: int, t: float) -> bool:
    """Without ``recovery``: robot i, stuck on its leg, gets one new global plan from where
    it stands to its goal through the costmap (one per leg).  False when there is none."""
    if not self._new_plan(i, t):
        return False
    self.replanned[i] = True
    self.sim.blocking.state.recoveries[i] += 1
    self.mark[i] = (t, self.xs[i], self.ys[i], float(self.agents[i].orientation))
    return True
