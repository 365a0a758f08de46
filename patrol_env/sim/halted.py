"""Blocks by a halted robot (``failure_mode="stop"``) in a single-lane passage: the event
model's pair search asks for them (:mod:`~patrol_env.sim.contacts`) and
:class:`~patrol_env.sim.blocking.Blocking` applies them (docs/model.md, "Robot failures")."""

from __future__ import annotations

from patrol_env.sim.events import BLOCK
from patrol_env.sim.legs import rest_at
from patrol_env.sim.motion import INF, arc_at, first_approach


def search_dead_block(blocking, i: int, j: int, hi: float) -> None:
    """Pair i < j, one of them halted (``failure_mode="stop"``) inside a single-lane passage
    (elsewhere it is passed, docs/model.md "Robot failures"; ``blocking``: the event model's
    :class:`~patrol_env.sim.blocking.Blocking`): the first time the
    other, moving on that passage's edge, comes within ``blocking_clearance`` of the halted
    one's stop pushes a ``BLOCK`` of the mover by the halted robot, whatever their ids (a
    halted robot waits for nobody, so no cycle of waits forms).  A mover already within
    the clearance is blocked only while it gets closer: moving away, it is searched again
    from where it is out."""
    blk, fst, rob = blocking.state, blocking.fst, blocking.rob
    if fst.alive[i] == fst.alive[j]:
        return
    h, d = (i, j) if fst.alive[i] else (j, i)
    lane = fst.halted_lane[d]
    if lane is None or blk.blocked_by[h] >= 0:
        return  # elsewhere the others pass it, as move_base plans round an obstacle
    now = blocking.ev.now
    lo = now if blk.yield_until[h] <= now else blk.yield_until[h]
    if lo > hi:
        return
    x, y = rob.plan[d][0][2], rob.plan[d][0][3]
    plan = rob.plan[h]
    c2 = blocking.c2
    tc = first_approach(plan, x, y, lo, hi, c2)
    while tc is not None:  # a contact counts only on the halted robot's own lane edge
        a, b, _ = rest_at(rob, h, arc_at(rob.leg_arcs[h], tc))
        if ((a, b) if a < b else (b, a)) == lane:
            blocking.ev.push(tc, BLOCK, h, d, blocking.pairs.pair_version[i][j])
            blocking.pairs.pair_pending[i][j] += 1
            blocking.pairs.link(i, j)
            return
        nxt = next((p[1] for p in plan if p[0] <= tc < p[1]), INF)  # the next piece
        tc = first_approach(plan, x, y, nxt, hi, c2) if nxt <= hi else None
