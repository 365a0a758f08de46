"""The extra delay of a head-on meeting on a wide edge (``head_on_avoidance="orca"``).

Under the "ros" interference rule a head-on meeting stops the higher id (brake, pause,
restart) while the lower id drives through it.  Bodies steered by ORCA lose more: both turn
aside and slow down, and the closer to a vertex they meet (the shorter the edge), the less
run-up there is for the sidestep, so the larger the velocity change ORCA's time horizon
demands and the more both slow.  The scripted head-on encounters of cumberland (44 edges, 5
seeds, docs/results/encounters-per-edge.md) give the bodies' summed excess over the stop as
``HEAD_ON_SECOND_METRES / L`` (L the edge length): a one-parameter least-absolute-deviations
fit of the per-edge excess (a free intercept fits to 0.02 s); it is booked as an extra wait of
the robot that stops.
"""

from __future__ import annotations

from patrol_env.sim.legs import rest_at
from patrol_env.sim.motion import arc_at

#: s * m: the summed extra time two bodies lose per head-on meeting on an edge of length L is
#: this over L (fit on cumberland's scripted head-on encounters)
HEAD_ON_SECOND_METRES = 10.2


def head_on_extra(rob, cost, lane_edges, h: int, l_: int, t: float) -> float:
    """Extra wait (s) of robot h's interference stop at t against robot l: on a wide edge
    (not in ``lane_edges``) that both robots' current legs cross in opposite directions,
    ``HEAD_ON_SECOND_METRES / L``; else 0 (l at rest after its leg, a crossing or a
    following meeting)."""
    if t >= rob.arrival[l_] or len(rob.leg[l_][0]) < 2 or len(rob.leg[h][0]) < 2:
        return 0.0
    a, b, _ = rest_at(rob, h, arc_at(rob.leg_arcs[h], t))
    c, d, _ = rest_at(rob, l_, arc_at(rob.leg_arcs[l_], t))
    if (a, b) != (d, c) or (min(a, b), max(a, b)) in lane_edges:
        return 0.0
    return HEAD_ON_SECOND_METRES / float(cost[a, b])
