"""DTAP's messages on the reference's timeline (``delivery="tables"``, default under ``ros``).

Used by :mod:`baselines.auction` when its ``delivery`` resolves to ``"tables"`` (the switch
:func:`baselines.delivery.resolve_delivery` that GBS, SEBS, CBLS and DTAG use).  Each robot's
``onGoalComplete`` thread of ``SSIPatrolAgent.cpp`` (the main loop, ``PatrolAgent.cpp``
359-397) is a generator that sleeps on the reference's timeline; the other robots' callbacks
(``ros::AsyncSpinner``, PatrolAgent.cpp:353) run at each message's delivery instant.  One event
queue orders everything by time (ties: the order the events were scheduled in); nothing is
sampled.  With ``d = message_delay``:

* every message waits ``d`` in the sender before it is published (``do_send_message``,
  PatrolAgent.cpp:893-905) and then reaches every other robot at that instant; its content is
  fixed before the sleep (``send_target`` / ``send_bid`` / ``send_results`` fill the message,
  SSIPatrolAgent.cpp 629-649, 661-680, 757-787).
* an auction round of robot i (SSIPatrolAgent.cpp 528-609) starting at s: select the candidate
  with i's table as it is at s, force the own bid, REQUEST published at ``s + d``; then
  ``wait()`` sleeps ``W = min(timeout, 1 + 0.1 n_active)`` (n_active at ``s + d``), so the
  round ends at ``s + d + W`` and decides with the records as they are then: a BID counts only
  if it was delivered by then.  The greedy override reads i's table at that instant.
* a receiver handles a REQUEST in its callback at the delivery instant (record, own bid,
  record; SSIPatrolAgent.cpp 857-882); its BID reply leaves ``d`` later (the callback sleeps in
  ``do_send_message``).  A BID is recorded by every other robot at its delivery
  (SSIPatrolAgent.cpp 890); a TABLE is aged-and-merged by every other robot at its delivery
  (``idleness_msg_handler``, SSIPatrolAgent.cpp 807-821).
* the goal-complete step starts when the robot has arrived and its previous auction has ended
  (the main loop is blocked in it); the robot departs when its thread calls ``sendGoal``: the
  policy declares the thread's own sends (``view.send``) and the rest of the time until then
  (``view.wait``) with the decision.

Not exact (counted, not hidden): the env needs a robot's goal at its decision instant.  Usually
it is known then (the next-next vertex, auctioned while the robot travelled; the thread then
sends its TABLE and the goal d later, on the timeline).  When the goal is the result of an
auction still to run or to finish (the first decision at t = 0, a "stay", an abandoned leg, or
a previous auction that outlasted the leg), the thread is FORCED: its rounds up to
``sendGoal`` run at the decision instant with the messages delivered at once (as under
``delivery="global"``), their sleeps only counted (the departure waits them, and the thread
goes on at the time they would have ended).  ``forced_decisions`` and ``forced_rounds``
count them.  Exact handling needs the env to let a robot postpone its decision (a "decide
again at t" request), which the view does not offer.  Also not modelled: the AsyncSpinner's
two callback threads (a third simultaneous callback would wait), and the 1/30 s tick between
the end of an auction and the next goal-complete step.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

ARRIVAL = "arrival"  # what a robot's thread yields to wait for the simulator's next arrival


class AuctionTimeline:
    """The event queue and the per-robot threads of one DTAP team (module docstring)."""

    def __init__(self, pol, delay: float) -> None:
        n = pol.n
        self.pol = pol
        self.d = float(delay)
        self.heap: list = []
        self.seq = 0
        self.now = 0.0
        self.threads = [self._thread(i) for i in range(n)]
        self.started = [False] * n
        self.waiting = [False] * n  # blocked at ARRIVAL
        self.signal: list[tuple | None] = [None] * n  # an arrival not yet taken by the thread
        self.goal: list[int | None] = [None] * n  # set by sendGoal, taken by the policy
        self.goal_time = [0.0] * n
        self.own = [0] * n  # own messages (TABLE, REQUEST) of the current decision so far
        self.own_at_goal = [0] * n
        self.round_waits = [0.0] * n  # the summed W of the current decision's rounds
        self.goal_taken: list[int | None] = [None] * n
        self.predicted = [False] * n  # the current goal was known at the decision
        self.forced = [False] * n  # running its rounds at the decision instant (see below)
        self.lag = [0.0] * n  # the time those rounds would have taken
        self.pending: list[int | None] = [None] * n  # seq of the thread's queued resume
        self.pending_time = [0.0] * n
        self.cancelled: set[int] = set()
        self.forced_decisions = 0
        self.forced_rounds = 0

    # -- the queue ---------------------------------------------------------------------------
    def push(self, t: float, fn, *args) -> int:
        heapq.heappush(self.heap, (t, self.seq, fn, args))
        self.seq += 1
        return self.seq - 1

    def run_until(self, t: float) -> None:
        """Every event at or before t."""
        heap = self.heap
        while heap and heap[0][0] <= t:
            tt, seq, fn, args = heapq.heappop(heap)
            if seq in self.cancelled:
                self.cancelled.discard(seq)
                continue
            self.now = tt
            fn(*args)
        self.now = max(self.now, t)

    def decide(
        self,
        robots: list[int],
        t: float,
        abandoned: list[bool],
        vertex: list[int],
        starts: dict[int, float] | None = None,
    ):
        """The simulator's decision instant t for ``robots``: each one's ``(goal, time of its
        sendGoal, own messages before it)``, in order.  ``starts``: the time each first
        decision starts at (its start jitter; the events up to it run first), default t."""
        self.run_until(t)
        p = self.pol
        starts = starts or {}
        for i, ab, v in zip(robots, abandoned, vertex):
            self.own[i] = 0
            self.round_waits[i] = 0.0
            if not self.started[i]:
                self.started[i] = True
                self.run_until(starts.get(i, t))
                self._force(i, None, 0.0)
            elif self.waiting[i] and not ab and p.nn[i] != p.nxt[i]:
                # the usual case: its goal is the next-next vertex, sent after one TABLE
                self.waiting[i] = False
                self.predicted[i] = True
                self.goal[i] = int(p.nn[i])
                self.goal_time[i] = self.now + self.d
                self.own_at_goal[i] = 1
                p.last_wait[i] = 0.0
                self.pending[i] = self.push(t, self._step, i, (ab, v))
            elif self.waiting[i]:  # abandoned leg, or it stays: the goal needs an auction
                self.waiting[i] = False
                self._force(i, (ab, v), 0.0)
            else:  # its previous auction outlasted the leg: it takes the arrival at its end
                self.signal[i] = (ab, v)
                self.cancelled.add(self.pending[i])
                self._force(i, None, self.pending_time[i] - t)
        out = []
        for i in robots:
            out.append((self.goal[i], self.goal_time[i], self.own_at_goal[i]))
            self.goal_taken[i] = self.goal[i]
            self.goal[i] = None
        return out

    def _force(self, i: int, value, lag: float) -> None:
        """Run robot i's thread at once up to its sendGoal (module docstring, "Not exact")."""
        self.forced[i] = True
        self.lag[i] = lag
        self.forced_decisions += 1
        self._step(i, value)

    def _step(self, i: int, value) -> None:
        thread = self.threads[i]
        y = thread.send(value)
        while y == ARRIVAL:
            s = self.signal[i]
            if s is None:
                self.waiting[i] = True
                self.pending[i] = None
                return
            self.signal[i] = None
            y = thread.send(s)
        self.pending_time[i] = y
        self.pending[i] = self.push(y, self._step, i, None)

    def _sleep(self, i: int, dt: float):
        """The thread sleeps dt (forced: the time is only counted)."""
        if self.forced[i]:
            self.lag[i] += dt
            return
        yield self.now + dt

    # -- a robot's main thread ---------------------------------------------------------------
    def _send_goal(self, i: int):
        """``sendGoal``: the policy takes the goal; a forced thread goes on at its own time."""
        at = self.now + self.lag[i] if self.forced[i] else self.now
        if self.predicted[i]:
            self.predicted[i] = False
            if (self.goal_time[i], self.pol.nxt[i]) != (at, self.goal_taken[i]):
                raise RuntimeError(
                    f"DTAP: robot_{i}'s goal at t={at} differs from the one "
                    f"predicted at its decision"
                )  # pragma: no cover
        else:
            self.goal[i] = int(self.pol.nxt[i])
            self.goal_time[i] = at
            self.own_at_goal[i] = self.own[i]
            self.pol.last_wait[i] = self.round_waits[i]
        if self.forced[i]:
            self.forced[i] = False
            if at > self.now:
                yield at

    def _thread(self, i: int):
        p = self.pol
        p.nxt[i] = yield from self._auction(i, p.cur[i])
        yield from self._send_table(i)
        yield from self._send_goal(i)
        p.nn[i] = yield from self._auction(i, p.nxt[i])
        while True:
            abandoned, vertex = yield ARRIVAL
            if abandoned:  # onGoalNotComplete: no table (PatrolAgent.cpp:370)
                p.cur[i] = int(vertex)
                p.nxt[i] = yield from self._auction(i, p.cur[i])
                yield from self._send_goal(i)
                p.nn[i] = yield from self._auction(i, p.nxt[i])
                continue
            while True:  # onGoalComplete; repeated while the next vertex is where it stands
                g = p.age(i, self.now)
                g[p.cur[i]] = 0.0
                p.cur[i] = int(p.nxt[i])
                p.nxt[i] = p.nn[i]
                p.nn[i] = None
                g[p.nxt[i]] = 0.0
                yield from self._send_table(i)
                stay = p.nxt[i] == p.cur[i]
                if not stay:
                    yield from self._send_goal(i)
                p.nn[i] = yield from self._auction(i, p.nxt[i])
                if not stay:
                    break

    def _send_table(self, i: int):
        p = self.pol
        msg = p.table_message(i)  # filled before the sleep
        self.own[i] += 1
        yield from self._sleep(i, self.d)
        p.messages["table"] += 1
        p.merge_table(i, msg, self.now)

    def _auction(self, i: int, cv: int):
        """``compute_next_vertex(cv)`` on the timeline (module docstring of baselines.auction
        for the rule; here the table and the records are read as they are at each instant)."""
        p = self.pol
        g = p.age(i, self.now)
        cur = p.cur[i]
        g[cur] = 0.0
        pen = p._hop_pen[cv]
        hops = p._hops[cv]
        excluded = np.zeros(p.m, dtype=bool)
        excluded[cur] = excluded[cv] = True
        n_excluded = 1 if cur == cv else 2
        first = None
        before = None
        passes = 1
        while True:
            if n_excluded == p.m:  # a pass is over: reset_selected_vertices (SSI:400, 109)
                snap = p._snapshot()
                if snap == before or passes >= p.max_passes:
                    p.deadlocks += 1
                    return int(first)
                before = snap
                passes += 1
                excluded[:] = False
                excluded[cur] = True
                n_excluded = 1
            u = p.tables[i] - pen
            u[excluded] = -math.inf
            v = int(np.argmax(u))  # the first maximum: ties to the lowest id
            excluded[v] = True
            n_excluded += 1
            if first is None:
                first = v
            p.auction_rounds += 1
            b = p.bid(i, v)
            p.force(i, v, b)
            self.own[i] += 1
            yield from self._sleep(i, self.d)  # do_send_message sleeps, then publishes
            p.messages["request"] += 1
            forced = self.forced[i]
            self.forced_rounds += forced
            for k, r in p.receive_request(i, v, p._field(b)):
                if forced:
                    self._bid(k, v, r)
                else:
                    self.push(self.now + self.d, self._bid, k, v, r)
            w = min(p.timeout, 1.0 + 0.1 * p.n_active[i])
            self.round_waits[i] += w
            yield from self._sleep(i, w)
            if p.owner[i][v] == i:
                p.update_tasks(i)
                return v
            if hops[v] <= p.stale_hops and p.value[i][v] != 0.0:
                t = p.tables[i]
                mean = float(t.sum()) / p.m
                std = math.sqrt(max(0.0, float(t @ t) / p.m - mean * mean))
                if t[v] > mean + p.stale_sigmas * std:
                    return v

    def _bid(self, k: int, v: int, r: float) -> None:
        self.pol.messages["bid"] += 1
        self.pol.receive_bid(k, v, r)
