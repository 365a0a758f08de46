"""What each robot knows about the team: the ``knowledge`` part of PatrolSim (docs/env.md,
"The honest observation").

Kept only when the env layer's observation asks for it (``PatrolSim(..., knowledge=mode)``:
"channels" for ``obs_knowledge="channels"``, "known" for ``obs_idleness="known"``, the
idleness table alone), as tables with one row per robot:

* ``last_visit[i, v]``: the latest visit of vertex v that robot i knows of;
* ``goal[i, j]``: robot j's goal (its announced intention) as robot i last heard it;

and, computed when asked (:meth:`sight`), who robot i sees now: the robots within
``comm_range`` of it, and the vertex each stands at.

They are fed only by the channels the classic baselines use:

* every registered visit ``(t, j, v)`` (``PatrolSim.visit_log``) is a message of robot j, and
  every decision of robot j at t (its new goal g, the ``decided`` signal) is a message carrying
  that intention (what SEBS, CBLS and DTAG broadcast with each decision);
* robot j's own rows take its own messages at once; to each other robot k the message is
  delivered or lost by one draw ``delivered(j, k, t)`` of the message channel's model (loss,
  Gilbert-Elliott states, radio model: :mod:`patrol_env.sim.channel`), and a delivered one
  arrives ``delay`` later: ``message_delay`` under ``message_channel="agent_loop"``, 0 under
  "global" (the exact broadcast: no loss, no delay);
* positions only by sight: robot i sees the robots within ``comm_range`` of it (walls do not
  block, as for the belief exchange).  Out of sight a robot is known only by its messages.

:meth:`update` brings the tables up to now; the observation encoder's snapshot calls it
whenever observations are built (:mod:`patrol_env.encode`: every ``reset`` and ``step`` of the
parallel and the batched env, ``observe``); a run that builds none (``patrol_env.rollout`` of
a scripted policy) draws nothing.  It
draws for the messages registered since the last update, in time order (visits before
decisions at equal times, else as registered), receivers in id order, skipping receivers
that are failed at the update; then it applies, in arrival order, every message that has
arrived by now (a visit raises ``last_visit`` to its time, an intention replaces ``goal``).
Under a distance-dependent radio model the distance of a draw is the robots' distance at the
update.

At reset every robot knows the last visits (the start vertices, at t = 0) and every robot's
start vertex as its goal: the start vertices are part of the configuration every robot has.

A failure is known only as silence: a failed robot visits and decides no more, so it sends
nothing, and the others keep its last goal; the messages it sent before failing still
arrive.  No message is drawn for a receiver that is failed at the update (the messages drawn
for it before it failed still arrive in its tables; after a recovery it takes in the messages
drawn from then on).  Seen within range, a failed robot halted at a vertex is standing
there.

The draws of ``obs_knowledge="channels"`` come from the knowledge's own child stream of the
episode generator (:mod:`patrol_env.sim.streams`), with the message channel's parameters, so
building observations never changes a scripted policy's draws.  ``obs_idleness="known"``
draws from the message channel itself (``PatrolSim.message_delivered``), without delay and
without intentions, as it always has.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from patrol_env.sim.channel import LossProcess
from patrol_env.sim.motion import position
from patrol_env.sim.streams import KNOWLEDGE, child_stream

VISIT, INTENT = 0, 1


def intentions_at_once(sim) -> bool:
    """Whether a goal chosen at an instant is in the other robots' intention counts at that
    same instant (the policies that serve the robots deciding together one after another
    patch it in): always in the oracle observation, and in the honest one only when the
    intention messages arrive at once and are never lost (no ``message_delay`` under
    "agent_loop", or the "global" broadcast); otherwise the goal reaches the others' tables
    as every message does, at a later update."""
    kn = sim.knowledge
    return kn is None or not kn.intentions or (kn.delay == 0.0 and not kn.lossy)


class Knowledge:
    """The per-robot team knowledge of one simulator (module docstring)."""

    def __init__(self, config, n: int, m: int, mode: str, keep_logs: bool) -> None:
        """``config``: the simulator's world config (:mod:`patrol_env.sim.world_config`)."""
        self.n, self.m, self.mode = n, m, mode
        comm = config.comm
        self.intentions = mode == "channels"
        self.delay = (
            float(comm.message_delay)
            if mode == "channels" and comm.message_channel == "agent_loop"
            else 0.0
        )
        self.range2 = float(comm.range) ** 2
        off = ~np.eye(n, dtype=bool)
        #: each sender's receivers when every robot works; the (i, j != i) entries' row offsets
        self._receivers = [np.flatnonzero(off[r]) for r in range(n)]
        self._off = off.ravel()
        self._row_offset = np.repeat(np.arange(n) * m, n)
        self.vanish = config.faults.mode == "vanish"
        self._keep = keep_logs
        decay = comm.decay_length if comm.model == "exponential" else None
        ml = comm.message_loss  # a LossModel
        ge = ml.gilbert_elliott if ml.kind != "bernoulli" else None
        self._loss_args = (ml.p, ge, decay)
        self.lossy = comm.message_channel == "agent_loop" and (
            ml.p > 0.0 or ge is not None or decay is not None
        )
        #: the loss process of the knowledge's own stream (mode "channels" with a loss on)
        self.loss: LossProcess | None = None

    def start(self, sim, rng) -> None:
        """A new episode of ``sim`` (after its start visits): fresh tables (module doc)."""
        n = self.n
        self.sim = sim
        self.now = 0.0
        self.last_visit = np.tile(np.asarray(sim.last_visit, dtype=np.float64), (n, 1))
        self.goal = np.tile(np.asarray(sim.start_vertices, dtype=np.int64), (n, 1))
        #: the decisions announced so far and not yet drawn: ``(t, robot, goal)`` (all of them
        #: when the episode keeps its logs)
        self.intent_log: list[tuple[float, int, int]] = []
        self._intent_read = 0
        self._visit_read = sim.visit_base + len(sim.visit_log)
        #: messages drawn, not arrived yet: (arrival, kind, sender, vertex, send time, the
        #: receivers it is delivered to)
        self._inbox: deque = deque()
        self.loss = None
        if self.mode == "channels":
            self._delivered = None
            if self.lossy:
                self.loss = LossProcess(
                    child_stream(rng, KNOWLEDGE), *self._loss_args, keep=self._keep
                )
                self._delivered = self._draw
        else:
            self._delivered = sim.message_delivered

    def handles(self) -> dict:
        return {}

    def listens(self) -> dict:
        """The signals it follows: every decision is an intention message."""
        return {"decided": self.announce} if self.intentions else {}

    def announce(self, i: int, goal: int, t: float) -> None:
        """Robot i decided ``goal`` at t: its intention message (drawn at the next update)."""
        self.intent_log.append((t, i, int(goal)))

    def _draw(self, sender: int, receiver: int, t: float) -> bool:
        loss = self.loss
        d = 0.0
        if loss.decay is not None:
            sim = self.sim
            (xs, ys), (xr, yr) = sim.position(sender), sim.position(receiver)
            d = float(np.hypot(xs - xr, ys - yr))
        return loss.draw((sender, receiver), t, d)

    def _new_messages(self) -> list[tuple[float, int, int, int]]:
        """The messages registered since the last update, ``(t, kind, sender, vertex)`` in
        order (vertex: the one visited, or the goal announced)."""
        sim = self.sim
        base, log = sim.visit_base, sim.visit_log
        end = base + len(log)
        if self._visit_read < base:
            raise RuntimeError(
                f"the robots' knowledge tables: visits from index {self._visit_read} were "
                f"trimmed from the visit log before the tables took them in"
            )
        msgs = [(t, VISIT, r, v) for t, r, v in log[self._visit_read - base :]]
        self._visit_read = end
        if self.intentions:
            new = self.intent_log[self._intent_read :]
            if new:
                msgs.extend((t, INTENT, r, g) for t, r, g in new)
                msgs.sort(key=lambda e: (e[0], e[1]))  # stable: registration order kept
            if self._keep:
                self._intent_read = len(self.intent_log)
            else:
                self.intent_log.clear()
        return msgs

    def update(self) -> None:
        """Bring the tables up to the simulator's time (module docstring)."""
        sim = self.sim
        now = sim.now
        last, goal, inbox = self.last_visit, self.goal, self._inbox
        msgs = self._new_messages()
        if msgs:
            n, delay, delivered = self.n, self.delay, self._delivered
            alive = sim.alive
            working = None
            if delivered is None and not all(alive):
                working = np.flatnonzero(alive)
            for t, kind, r, a in msgs:
                if kind == VISIT:
                    if t > last[r, a]:
                        last[r, a] = t
                else:
                    goal[r, r] = a
                if delivered is None:
                    rcv = self._receivers[r] if working is None else working[working != r]
                else:
                    rcv = [q for q in range(n) if q != r and alive[q] and delivered(r, q, t)]
                if len(rcv):
                    inbox.append((t + delay, kind, r, a, t, rcv))
        while inbox and inbox[0][0] <= now:
            _, kind, r, a, t, rcv = inbox.popleft()
            if kind == VISIT:
                last[rcv, a] = np.maximum(last[rcv, a], t)
            else:
                goal[rcv, r] = a
        self.now = now

    def sight(self) -> tuple[np.ndarray, np.ndarray]:
        """``(near, at_vertex)`` now: ``near[i, j]`` robot j is within ``comm_range`` of robot
        i (i != j; a failed robot that vanished is nowhere), ``at_vertex[j]`` the vertex robot
        j stands at, -1 while it travels (or after it halted on an edge)."""
        sim, n = self.sim, self.n
        now = sim.now
        xy = np.array([position(sim.plan[j], now) for j in range(n)])
        diff = xy[:, None, :] - xy[None, :, :]
        near = np.einsum("ijk,ijk->ij", diff, diff) <= self.range2
        np.fill_diagonal(near, False)
        depart, arrival = np.asarray(sim.depart), np.asarray(sim.arrival)
        standing = ~((depart <= now) & (now < arrival))
        if sim.robot_failures and not all(sim.alive):  # halted: at a vertex unless on an edge
            for j in np.flatnonzero(~np.asarray(sim.alive, dtype=bool)):
                standing[j] = sim.rest[j] is None
                if self.vanish:
                    near[:, j] = near[j, :] = False
        at = np.where(standing, np.asarray(sim.vertex), -1)
        return near, at

    # -- what the observation reads --------------------------------------------------------
    def intention_counts(self) -> np.ndarray:
        """(n, m) float32: row i counts, per vertex, the OTHER robots whose goal robot i knows
        to be that vertex (a silent robot keeps its last goal)."""
        n, m = self.n, self.m
        idx = (self._row_offset + self.goal.ravel())[self._off]
        return np.bincount(idx, minlength=n * m).reshape(n, m).astype(np.float32)

    def presence_counts(self) -> np.ndarray:
        """(n, m) float32: row i counts, per vertex, the OTHER robots robot i sees standing
        there (within ``comm_range`` now: :meth:`sight`)."""
        near, at = self.sight()
        n, m = self.n, self.m
        i, j = np.nonzero(near & (at >= 0)[None, :])
        return np.bincount(i * m + at[j], minlength=n * m).reshape(n, m).astype(np.float32)
