"""The centralised state of the parallel env (``env.state()`` / ``env.state_space``).

For centralised critics (MAPPO and the like): the ground-truth quantities no single robot sees.
A flat float32 vector, with m vertices and n robots:

=======================================  =====================================================
slice                                    content
=======================================  =====================================================
[0, m)                                   every vertex's true idleness ``t - last_visit(v)`` /
                                         ``idleness_scale`` (in [0, duration / scale])
then, per robot i (blocks of 4m + 1):
``[0, m)`` of the block                  one-hot of the edge's start: the vertex the robot
                                         is at, or the last vertex of its path it passed
``[m, 2m)``                              one-hot of the edge's end (the next vertex of its
                                         path; = the start while standing)
``2m``                                   progress along that edge in [0, 1] (0 while standing)
``[2m+1, 3m+1)``                         one-hot of its goal
``[3m+1, 4m+1)``                         its belief codes (-1 = 0, 0 = 1/2, +1 = 1)
last entry                               t / ``duration``
=======================================  =====================================================

Positions come from the simulator's current leg (path vertices and cumulative lengths) and the
distance covered on it, so a robot paused by interference keeps its place on the edge; a leg
that starts at a rest point on an edge (``goal_tolerance``, an abandoned leg) covers the rest
of that edge first, given as the edge (its end towards the goal) and the fraction from its
other end; progress is always a fraction of the whole edge (also on a last edge that a goal
tolerance cuts short).

A failed robot (``failures``, ``failure_rate``; docs/model.md, "Robot failures") reads like an
absent one: its block is all zeros (no position, goal or beliefs) while it is failed.
"""

from __future__ import annotations

from patrol_env.encode import StateLayout, build_state, robot_edge, state_space


def state_size(m: int, n: int) -> int:
    """The length of the state of m vertices and n robots."""
    return StateLayout(m, n).size


__all__ = ["build_state", "robot_edge", "state_size", "state_space"]
