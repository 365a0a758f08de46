"""Contacts and meetings of the navground backend, read from the bodies' positions.

After every control step :func:`contacts` finds the pairs of robots within ``comm_range``
(belief exchanges whose timer has run out), closer than two robot radii (near-contacts) and
within ``interference_distance`` (the controller rule of ``interference_mode``: :func:`meet`
and :func:`interference_stop`); a pair that collided during the step (navground's
``World.collisions``: the two discs overlapped, and the world separated them) stalls both
with ``stall_probability``, one draw per collision (``NavgroundMotion.collide``).  These are methods of
:class:`~patrol_env.sim.navground_backend.NavgroundMotion`, kept in their own module.
"""

from __future__ import annotations

import math

import numpy as np

from patrol_env.sim.motion import INF


def contacts(self, t: float) -> None:
    """Belief exchanges and the interference count from the positions at t."""
    rob = self.rob
    xs, ys = np.array(self.xs), np.array(self.ys)
    pi, pj = self.pair_i, self.pair_j
    dx = xs[pi] - xs[pj]
    dy = ys[pi] - ys[pj]
    d2 = dx * dx + dy * dy
    alive = self.sim.failures.state.alive
    inside = np.flatnonzero(d2 <= self.r2)
    if inside.size:
        exchanges = self.sim.exchanges
        le = self.pairs.last_exchange
        to = self.cfg.comm.timeout
        one_sided = exchanges.one_sided
        li, lj = self.pair_list
        for k in inside.tolist():
            i, j = li[k], lj[k]
            if not (alive[i] and alive[j]):
                continue
            if (le[i][j] + to <= t or le[j][i] + to <= t) if one_sided else le[i][j] + to <= t:
                self.publish()  # a distance-dependent loss reads the positions
                exchanges.exchange(i, j, t)
    touch = d2 < self.touch2
    self.near_contacts += int(np.count_nonzero(touch & ~self.touching))
    self.touching = touch
    if self.stall_rng is not None:  # collisions: stalls (NavgroundMotion.collide)
        ids = self.agent_ids
        now = sorted(
            (min(ids[id(a)], ids[id(b)]), max(ids[id(a)], ids[id(b)]))
            for a, b in self.world.collisions
            if id(a) in ids and id(b) in ids
        )
        for i, j in now:
            if (i, j) in self.colliding or not (alive[i] and alive[j]):
                continue
            if self.stall_until[i] == self.stall_until[j] == -INF:
                self.collide(i, j, t)
        self.colliding = set(now)
    near = d2 <= self.d2
    new = np.flatnonzero(near & ~self.near)
    self.near = near
    if self.intf in ("pause", "ros"):
        hits = np.flatnonzero(near)
        if hits.size:
            lj = self.pair_list[1]
            cool = self.cfg.interference.cooldown
            for k in hits.tolist():
                h = lj[k]
                if (
                    self.way[h]
                    and alive[h]
                    and rob.depart[h] <= t
                    and not rob.cancelling[h]
                    and not self.stopping[h]
                    and self.hold_until[h] == -INF
                    and self.backup_until[h] == -INF
                    and self.stall_until[h] == -INF
                    and t >= rob.last_pause[h] + cool
                    and h not in rob.pending
                ):
                    self._meet(h, t)
    elif self.intf == "until_apart" and new.size:
        lj = self.pair_list[1]
        for k in new.tolist():
            h = lj[k]
            if self.way[h] and rob.depart[h] <= t and alive[h]:
                rob.interference[h] += 1


def meet(self, h: int, t: float) -> None:
    """Robot h (travelling) comes within ``interference_distance`` of a lower-id robot after
    its cooldown: one interference; under "pause" it stops at once for
    ``interference_pause`` s, under "ros" it cancels (brakes to rest under its
    acceleration limit), waits ``interference_pause`` s and resends its goal, abandoning
    the leg after ``interference_resend_limit`` resends (contacts.py, ``ros_stop``)."""
    rob = self.rob
    rob.last_pause[h] = t
    rob.interference[h] += 1
    self.agents[h].behavior.target = self.core.Target.Stop()
    self.targeted[h] = False
    self.stop_from[h] = t
    if self.intf == "pause":
        self.agents[h].twist = self.core.Twist2((0.0, 0.0), 0.0)
        self.hold_until[h] = t + self.cfg.interference.pause
    else:
        self.stopping[h] = True


def interference_stop(self, i: int, t: float) -> None:
    """Robot i's interference stop after a step: braking, then waiting, then on."""
    rob = self.rob
    if self.stopping[i]:
        if math.hypot(*self.agents[i].velocity.tolist()) >= 1e-3:
            return
        self.stopping[i] = False
        rob.leg_stops[i] += 1
        if rob.leg_stops[i] > self.cfg.interference.resend_limit:
            self.sim.blocking.lose(i, self.stop_from[i], t)
            rob.aborted[i] += 1
            self._abandon(i, t)
            return
        self.hold_until[i] = t + self.cfg.interference.pause
    if t >= self.hold_until[i]:
        self.sim.blocking.lose(i, self.stop_from[i], t)
        self.hold_until[i] = -INF
        self.mark[i] = (t, self.xs[i], self.ys[i], self.mark[i][3])
        self.stage[i] = 0  # the goal is resent: move_base's recovery cycle starts again
        self.due[i] = t + self.cfg.interference.planner_patience
