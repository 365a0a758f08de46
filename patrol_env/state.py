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

import bisect

import numpy as np
from gymnasium import spaces


def state_size(m: int, n: int) -> int:
    return m + n * (4 * m + 1) + 1


def state_space(m: int, n: int, duration: float, idleness_scale: float) -> spaces.Box:
    """The Box of :func:`build_state` (finite bounds)."""
    size = state_size(m, n)
    low = np.zeros(size, dtype=np.float32)
    high = np.ones(size, dtype=np.float32)
    high[:m] = duration / idleness_scale
    for i in range(n):
        b = m + i * (4 * m + 1)
        low[b + 3 * m + 1 : b + 4 * m + 1] = -1.0
    return spaces.Box(low, high, dtype=np.float32)


def robot_edge(sim, i: int) -> tuple[int, int, float]:
    """(edge start, edge end, progress in [0, 1]) of robot i now; (v, v, 0) while standing."""
    now = sim.now
    v = sim.vertex[i]
    if not (sim.depart[i] <= now < sim.arrival[i]) or sim.travel[i] <= 0:
        return v, v, 0.0
    verts, cum = sim.leg[i]
    d = sim.leg_distance_done(i)
    k = min(max(bisect.bisect_right(cum, d) - 1, 0), len(verts) - 2)
    if k == 0 and verts[0] < 0:  # a leg from a rest point: its first stretch is on edge0
        a, b, d0 = sim.leg_edge0[i]
        c = float(sim.graph.cost[a, b])
        prog = (d0 + d - cum[0]) / c if c > 0 else 0.0
        return int(a), int(b), float(min(1.0, max(0.0, prog)))
    a, b = int(verts[k]), int(verts[k + 1])
    seg = float(sim.graph.cost[a, b])  # the edge (a goal tolerance cuts the last stretch)
    prog = (d - cum[k]) / seg if seg > 0 else 0.0
    return a, b, float(min(1.0, max(0.0, prog)))


def build_state(sim, duration: float, idleness_scale: float) -> np.ndarray:
    """The state vector of ``sim`` now (see the module docstring)."""
    m, n = sim.m, sim.n
    s = np.zeros(state_size(m, n), dtype=np.float32)
    s[:m] = np.minimum(sim.now - np.asarray(sim.last_visit), duration) / idleness_scale
    alive = sim.alive
    for i in range(n):
        if not alive[i]:  # a failed robot reads like an absent one: an all-zero block
            continue
        b = m + i * (4 * m + 1)
        a, z, prog = robot_edge(sim, i)
        s[b + a] = 1.0
        s[b + m + z] = 1.0
        s[b + 2 * m] = prog
        s[b + 2 * m + 1 + sim.goal[i]] = 1.0
        s[b + 3 * m + 1 : b + 4 * m + 1] = sim.beliefs[i]
    s[-1] = sim.now / duration
    return s
