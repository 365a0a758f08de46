"""The task-assignment family (docs/baselines.md): DTAG and DTAP, as in ROS patrolling_sim (DTAGreedy,
DTASSIPart).

Both choose a goal anywhere on the graph and travel to it by the shortest path without stopping
in between (``action_mode = "any"``).  Path costs are in the reference simulator's native
units (``graph.native_dist``: pixels for ``.graph`` maps), following the rule of docs/baselines.md that
edge costs keep those units inside formulas that mix units (DTAG's U mixes G in seconds, the path
cost and the start distance in metres); ``native_cost=False`` switches to metres.  Hops are
``graph.hops``; a decision never searches the graph.  Ties go to the lowest vertex id; neither
algorithm draws random numbers.

Messages.  One policy object drives the whole team, but every robot keeps its own private state
(its table ``G``, its bid records, its plan) and learns about the others ONLY through messages
that the policy delivers explicitly on the instantaneous global channel of docs/model.md (delivery at
the sending instant; the sender's state is copied into the message).  Robots that reach goals at
the same instant decide in id order (:meth:`ScriptedPolicy.act`), so a later robot has already
received the earlier robots' messages of that instant.  Message code: DTAG sends in ``decide``
and delivers in :meth:`DynamicTaskAssignmentGreedy.receive` (DTAP: :mod:`baselines.auction`).
Nothing else crosses between robots.

DTAG (Dynamic Task Assignment, Greedy)
    Private: ``G_i`` (m,), every entry ``initial_idleness`` (100) at t = 0 and growing by
    ``growth_rate`` (1) per second of simulated time (ageing = adding the elapsed time since the
    table's last update, done before every read or write).  Decision of robot i at vertex
    ``cur`` (arrival, or t = 0): age, ``G_i(cur) = 0``, goal = its plan if it has one (below),
    else the argmax over ``v != cur`` of ``U = idleness_weight G_i(v) - cost_weight
    pathcost(cur, v) - start_weight |pos(v) - origin_i|`` (1.0, 0.75, 5.0; the last term is
    the Euclidean distance in metres from the robot's initial pose ``origin_i``,
    ``view.initial_pose``: its ``initial_poses.txt`` pose on a patrolling_sim map, as the
    reference's ``getRobotPose`` at init and ``distanceFromOrigin``, DTAGreedy_Agent.cpp:106,
    131-134, 139-142; the start vertex's position elsewhere, or with ``origin="vertex"``).
    Then i broadcasts ``TABLE(i, G_i with G(goal) = 0, goal)`` (its own table keeps ``G_i(goal)``).  Every other
    robot k receives it: ages ``G_k`` to now and takes the element-wise min.  Conflict: if the
    announced goal equals k's effective goal (its plan, else the goal it is travelling to), k
    re-decides "as if at that goal" (``DTAGreedy_Agent.cpp:295-302``): it computes, at the
    instant of the message, the argmax of U with ``cur`` = the contested vertex (excluding it)
    from its own table.  With ``retarget=True`` (default) a travelling k cancels its leg at
    once (``view.cancel``: it brakes to rest, no visit) and, at rest, heads for that goal from
    its rest point without re-deciding and without a TABLE or a declared message (the
    reference sends no broadcast at a re-target); a conflict on the new goal while it brakes
    re-plans again.  A k that is deciding at this instant (already chosen), or, with
    ``retarget=False``, any k, stores the goal as its *plan*: at its arrival (where the env
    makes it visit the contested vertex, which the reference robot would skip) it heads for
    the plan without re-deciding, unless a later announcement conflicts with the plan, which
    re-plans again (from the vertex it travels to).  The plan is announced, zeroed, when the
    robot departs for it.  A robot that is waiting to decide at this instant, without a
    plan, does not re-plan (its own decision will see the zero).  At t = 0 every robot decides
    in id order, each knowing only the announcements of the lower ids.
    Zeroing makes an announced vertex unattractive but does not forbid it: when every other
    vertex is also fresh or far, a robot may still choose it (then the announcer re-plans;
    docs/baselines.md says how often on cumberland).

DTAP (Dynamic Task Assignment with partitioning, auctions)
    In :mod:`baselines.auction` (re-exported here).

Delivery (DTAG's ``delivery``; docs/baselines.md).  ``"global"`` as above.  ``"tables"``
(default when the config models the reference agent's loop, ``baselines.delivery.
reference_agent_loop``: the ``ros`` and ``fork`` presets): a TABLE sent with a decision at t reaches every other robot
at ``t + message_delay`` (``do_send_message`` sleeps before publishing, PatrolAgent.cpp:893);
the receiver ages its table to that instant, takes the minimum and re-plans on a conflict as
above, all at the delivery instant (applied, in time order, before the decisions of the next
``act`` call, which are at or after it).  DTAG applies each message inside its callback
(``DTAGreedy_Agent::receive_results``, DTAGreedy_Agent.cpp:259-303), not through a polled flag,
so no message is lost.  No TABLE is sent after an abandoned leg (``onGoalNotComplete``).
A re-target on a delayed TABLE cancels the receiver's leg at the ``act`` call that applies
the TABLE (the first decision instant at or after the delivery: the env wakes the policy only
at decisions), with the new goal computed from the table as of the delivery.

Neither algorithm draws random numbers, so with the env's deterministic motion the trajectories
(and idleness) do not depend on the seed; the seed changes only the sensor noise.

Counters for diagnostics: DTAG ``redecisions``; DTAP: see :mod:`baselines.auction`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from baselines.auction import DynamicTaskAssignmentAuction
from baselines.base import ScriptedPolicy, keep_going
from baselines.delivery import resolve_delivery

INF = math.inf


class _Table:
    """A robot's private idleness table: values ``g`` valid at time ``stamp``."""

    __slots__ = ("g", "stamp")

    def __init__(self, m: int, value: float) -> None:
        self.g = np.full(m, float(value))
        self.stamp = 0.0

    def age(self, t: float, rate: float) -> np.ndarray:
        """Add the elapsed time (times ``rate``) since the last update; return ``g``."""
        if t != self.stamp:
            self.g += rate * (t - self.stamp)
            self.stamp = t
        return self.g


def _first_max(u: np.ndarray) -> int:
    """Index of the largest value, ties (within 1e-9 relative) to the lowest index."""
    top = u.max()
    return int(np.flatnonzero(u >= top - 1e-9 * max(1.0, abs(top)))[0])


class DynamicTaskAssignmentGreedy(ScriptedPolicy):
    """DTAG (docs/baselines.md): greedy utility over a shared, ageing idleness table (module docstring)."""

    name = "DTAG"
    messages_per_decision = 1  # DTAGreedy_Agent::send_results (DTAGreedy_Agent.cpp:220)
    action_mode = "any"
    defaults = {
        "initial_idleness": 100.0,  # G(v) at t = 0
        "growth_rate": 1.0,  # G grows by this much per second of simulated time
        "idleness_weight": 1.0,  # weight of G(v) in U
        "cost_weight": 0.75,  # weight of pathcost(cur, v) in U
        "start_weight": 5.0,  # weight of |pos(v) - origin| (metres) in U
        # origin of that distance: "pose" (view.initial_pose, DTAGreedy_Agent.cpp:106) or
        # "vertex" (the robot's start vertex)
        "origin": "pose",
        "native_cost": True,  # pathcost in the map's native units (docs/baselines.md); else metres
        # "global": a TABLE reaches the others at once; "tables": after the sender's
        # message_delay; None: "tables" with the reference agent's loop (module docstring)
        "delivery": None,
        # a conflict on a travelling robot's goal cancels its leg (view.cancel) and sends it to
        # the re-planned goal from its rest point (DTAGreedy_Agent.cpp:295-302); False: it
        # travels on to the contested vertex and leaves for the plan on arrival
        "retarget": True,
        # the first decisions at each robot's start jitter time (view.start_wait), in that
        # order, as the reference; False: all at t = 0 in id order
        "first_at_jitter": True,
    }

    def on_reset(self) -> None:
        g = self.graph
        self._cost = np.asarray(g.native_dist if self.native_cost else g.dist)
        pos = np.asarray(g.pos)
        starts = self.view.start_vertex
        if self.origin not in ("pose", "vertex"):
            raise ValueError(f"DTAG: origin={self.origin!r}; one of ('pose', 'vertex')")
        origins = (
            self.view.initial_pose if self.origin == "pose" else [tuple(pos[s]) for s in starts]
        )
        self._start_term = [self.start_weight * np.hypot(*(pos - np.asarray(o)).T) for o in origins]
        self.tables = [_Table(self.m, self.initial_idleness) for _ in range(self.n)]
        self.heading = [int(s) for s in starts]  # private: the goal each robot travels to
        self.plan: list[int | None] = [None] * self.n
        self.announcements: list[tuple[float, int, int]] = []  # (t, sender, goal) sent
        self.redecisions = 0
        self.retargets = 0  # legs cancelled on a conflict (retarget)
        self._cancelled = [False] * self.n  # cancelled: the next decision takes the plan
        self.delivery_used = resolve_delivery(self.delivery, self.view.world)
        self._tables = self.delivery_used == "tables"
        self._delay = float(self.view.world.comm.message_delay)
        # sent, not delivered: (delivery, sender, table, goal, receivers that lost it)
        self._queue: deque[tuple[float, int, np.ndarray, int, frozenset[int]]] = deque()
        self._lossy = self._tables and self.view.message_loss_on  # "Under message loss"
        self._first = True  # the next act is the t = 0 one
        self._undecided: set[int] = set()  # robots whose first decision is still to come

    def act(self, observations, infos):
        self._chosen = {}
        if self.first_at_jitter and self._first:
            self._first = False
            return self._first_act(infos)
        self._first = False
        if self._tables:  # deliver, in time order, every TABLE due by now (before deciding)
            self._deliver(self.view.time)
        return super().act(observations, infos)

    def utility(self, i: int, cv: int) -> np.ndarray:
        """Robot i's U(cv, v) for every v from its own table (U(cv, cv) = -inf)."""
        u = (
            self.idleness_weight * self.tables[i].g
            - self.cost_weight * self._cost[cv]
            - self._start_term[i]
        )
        u[cv] = -INF
        return u

    def _first_act(self, infos):
        """t = 0: every robot's first decision at its start jitter time ``view.start_wait[i]``
        (the reference's agent sleeps it before its first ``compute_next_vertex``,
        PatrolAgent.cpp:836-846), in time order (ties: id order): its table aged to that time
        from the simulator's start, the TABLEs delivered by then applied first, its own TABLE
        sent then."""
        actions, deciding = keep_going(infos)
        waits = self.view.start_wait
        self._undecided = set(deciding)
        for i in sorted(deciding, key=lambda r: (waits[r], r)):
            t = float(waits[i])
            if self._tables:
                self._deliver(t)
            self._undecided.discard(i)
            g = self._decide_at(i, t)
            if not self.view.leg_abandoned(i):
                self.view.send(i, self.messages_per_decision)
            self._chosen[i] = g
            actions[f"robot_{i}"] = g
        self._undecided = set()
        return actions

    def _deliver(self, t: float) -> None:
        """Apply, in time order, every queued TABLE delivered by time t."""
        while self._queue and self._queue[0][0] <= t:
            d, sender, msg, goal, lost = self._queue.popleft()
            for k in range(self.n):
                if k != sender and k not in lost:
                    self.receive(k, d, sender, msg, goal)

    def decide(self, i: int) -> int:
        return self._decide_at(i, self.view.time)

    def _decide_at(self, i: int, t: float) -> int:
        """Robot i's decision at time t (the current time, or its jitter time at t = 0)."""
        cur = int(self.view.vertex[i])
        tab = self.tables[i]
        tab.age(t, self.growth_rate)
        if self._cancelled[i]:  # at rest after a re-target: head for the plan, no TABLE
            self._cancelled[i] = False
            goal = self.plan[i]
            self.plan[i] = None
            if goal is None or goal == cur:
                goal = _first_max(self.utility(i, cur))
            self.heading[i] = goal
            return goal
        tab.g[cur] = 0.0
        goal = self.plan[i]
        if goal is None or goal == cur:
            goal = _first_max(self.utility(i, cur))
        self.plan[i] = None
        self.heading[i] = goal
        msg = tab.g.copy()
        msg[goal] = 0.0
        self.announcements.append((t, i, goal))
        if self._tables:
            if not self.view.leg_abandoned(i):  # no message after an abandoned leg
                lost = frozenset(
                    k
                    for k in range(self.n)
                    if self._lossy and k != i and not self.view.delivered(i, k, t)
                )
                self._queue.append((t + self._delay, i, msg, goal, lost))
            return goal
        for k in range(self.n):
            if k != i:
                self.receive(k, t, i, msg, goal)
        return goal

    def receive(self, k: int, t: float, sender: int, table: np.ndarray, goal: int) -> None:
        """Deliver ``TABLE(sender, table, goal)`` sent at time t to robot k."""
        tab = self.tables[k]
        np.minimum(tab.age(t, self.growth_rate), table, out=tab.g)
        waiting = (
            t == self.view.time and k in self.view.deciding and k not in self._chosen
        ) or k in self._undecided
        if waiting and self.plan[k] is None:
            return
        effective = self.plan[k] if self.plan[k] is not None else self.heading[k]
        if effective != goal:
            return
        self.redecisions += 1
        travelling = k not in self.view.deciding
        if self.retarget and (self._cancelled[k] or travelling):
            # DTAGreedy_Agent.cpp:295-302: cancelGoal, current_vertex = the contested vertex,
            # next_vertex from it (compute_next_vertex zeroes it: the TABLE already did)
            u = self.utility(k, goal)
            self.plan[k] = _first_max(u) if np.isfinite(u.max()) else None
            if not self._cancelled[k]:
                self._cancelled[k] = True
                self.retargets += 1
                self.view.cancel(k)
            return
        at = self.heading[k]  # where k stands at its next decision
        u = self.utility(k, at)
        u[goal] = -INF
        self.plan[k] = _first_max(u) if np.isfinite(u.max()) else None


__all__ = ["DynamicTaskAssignmentAuction", "DynamicTaskAssignmentGreedy"]
