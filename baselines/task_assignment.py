"""The task-assignment family (SPEC 6): DTAG and DTAP, as in ROS patrolling_sim (DTAGreedy,
DTASSIPart).

Both choose a goal anywhere on the graph and travel to it by the shortest path without stopping
in between (``action_mode = "any"``).  Path costs are in the reference simulator's native
units (``graph.native_dist``: pixels for ``.graph`` maps), following SPEC 6's notation rule that
edge costs keep those units inside formulas that mix units (DTAG's U mixes G in seconds, the path
cost and the start distance in metres); ``native_cost=False`` switches to metres.  DTAP's bids
are only compared with each other, so their unit does not change its decisions.  Hops are
``graph.hops``; a decision never searches the graph.  Ties go to the lowest vertex id; neither algorithm draws random numbers.

Messages.  One policy object drives the whole team, but every robot keeps its own private state
(its table ``G``, its bid records, its plan) and learns about the others ONLY through messages
that the policy delivers explicitly on the instantaneous global channel of SPEC 3 (delivery at
the sending instant; the sender's state is copied into the message).  Robots that reach goals at
the same instant decide in id order (:meth:`ScriptedPolicy.act`), so a later robot has already
received the earlier robots' messages of that instant.  Message code: DTAG sends in ``decide``
and delivers in :meth:`DynamicTaskAssignmentGreedy.receive`; DTAP delivers ``VISIT`` in
``_deliver_visit``, an announced bid in :meth:`DynamicTaskAssignmentAuction.broadcast_bid` and
the replies of an auction round in ``_deliver_replies``.  Nothing else crosses between robots.

DTAG (Dynamic Task Assignment, Greedy)
    Private: ``G_i`` (m,), every entry ``initial_idleness`` (100) at t = 0 and growing by
    ``growth_rate`` (1) per second of simulated time (ageing = adding the elapsed time since the
    table's last update, done before every read or write).  Decision of robot i at vertex
    ``cur`` (arrival, or t = 0): age, ``G_i(cur) = 0``, goal = its plan if it has one (below),
    else the argmax over ``v != cur`` of ``U = idleness_weight G_i(v) - cost_weight
    pathcost(cur, v) - start_weight |pos(v) - pos(start_i)|`` (1.0, 0.75, 5.0; the last term is
    the Euclidean distance in metres from the robot's own start vertex).  Then i broadcasts
    ``TABLE(i, G_i with G(goal) = 0, goal)`` (its own table keeps ``G_i(goal)``).  Every other
    robot k receives it: ages ``G_k`` to now and takes the element-wise min.  Conflict: if the
    announced goal equals k's effective goal (its plan, else the goal it is travelling to), k
    re-decides "as if at that goal".  In patrolling_sim the receiver recomputes its next vertex
    from its current goal and is sent there at once (it changes goal mid-travel); here a robot
    acts only at arrivals, so k computes, at the instant of the message, the argmax of U with
    ``cur`` = the vertex it is travelling to (excluding that vertex and the announced one) and
    stores it as its *plan*: at its arrival (where the env makes it visit the conflicted vertex,
    which the reference robot would skip) it heads for the plan without re-deciding, unless a
    later announcement conflicts with the plan, which re-plans again.  The re-decision is not
    broadcast (a choice: tables go out only at decisions; the plan is announced, zeroed, when
    the robot departs for it).  A robot that is waiting to decide at this instant, without a
    plan, does not re-plan (its own decision will see the zero).  At t = 0 every robot decides
    in id order, each knowing only the announcements of the lower ids.
    Zeroing makes an announced vertex unattractive but does not forbid it: when every other
    vertex is also fresh or far, a robot may still choose it (then the announcer re-plans;
    measured: 3 of 1657 decisions in a 3600 s cumberland run with 8 robots, 0 on small grids).

DTAP (Dynamic Task Assignment with partitioning, auctions)
    Private: ``G_i`` as above but starting at ``initial_factor * N`` (2N; N = team size, or
    ``scale_n``); the arrival of robot k at v is broadcast as ``VISIT(k, v)`` and every robot sets
    ``G(v) = 0`` (the start vertices at t = 0 too).  All arrivals of an instant are delivered
    before the first decision of that instant.  ``U(cv, v) = G(v) - hop_factor hops(cv, v) N``.
    Bid records: ``R_i[k][v]`` = the latest bid of robot k on v that i received, with its message
    stamp (a global counter: a later message is newer); none = +inf.  i owns v (v is one of its
    tasks) when, in its own records, the best bid on v is its own: lower wins, ties to the newer,
    records are never reset.  ``bid_i(v) = pathcost(v, centre_i) (1 + |tasks_i|)``, 0 if v is
    i's next or next-next vertex; ``centre_i`` = the vertex of ``{cur_i} ∪ tasks_i`` minimising
    the summed path cost to the tasks (ties: cur_i, then the lowest id; no tasks -> cur_i).
    Two-step pipeline: each robot holds ``cur`` (its last vertex), ``nxt`` (the goal it travels
    to) and ``nn`` (the next-next vertex, won in its last auction).  On arrival at ``nxt``:
    ``cur <- nxt, nxt <- nn, nn <- none``; at its decision the robot departs for ``nxt`` and
    auctions the vertex after it, ``nn``, from ``cv = nxt``.  At t = 0 it first auctions ``nxt``
    from ``cv = cur`` (the start vertex), then ``nn`` from ``cv = nxt``.  The reference's ~1 s
    wait for bids at that first auction is not modelled (the env has no per-robot delay).
    Auction by i from cv: candidates ``v != cv`` in decreasing U (ties lowest id); for each:
    i broadcasts ``BID(i, v, bid_i(v))``; every other robot k, having recorded it, replies with
    ``BID(k, v, bid_k(v))`` (replies computed from the state after the announcement, delivered in
    id order, all recorded by every robot); i takes v when its bid is best (strictly below every
    reply: an equal reply is newer and wins), or when ``hops(cv, v) <= stale_hops`` (1),
    ``G_i(v) > mean(G_i) + stale_sigmas std(G_i)`` (2, population std) and the best reply is not
    0; else it tries the next candidate.  If every candidate is lost, it takes the first one
    (the reference does not define this case; counted in ``fallbacks``).  A lone robot gets no
    replies and always takes the best-U vertex.

Neither algorithm draws random numbers, so with the env's deterministic motion the trajectories
(and idleness) do not depend on the seed; the seed changes only the sensor noise.

Counters for diagnostics: DTAG ``redecisions``; DTAP ``auction_rounds``, ``fallbacks``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from baselines.base import ScriptedPolicy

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
    """DTAG (SPEC 6): greedy utility over a shared, ageing idleness table (module docstring)."""

    name = "DTAG"
    messages_per_decision = 1  # DTAGreedy_Agent::send_results (DTAGreedy_Agent.cpp:220)
    action_mode = "any"
    defaults = {
        "initial_idleness": 100.0,  # G(v) at t = 0
        "growth_rate": 1.0,  # G grows by this much per second of simulated time
        "idleness_weight": 1.0,  # weight of G(v) in U
        "cost_weight": 0.75,  # weight of pathcost(cur, v) in U
        "start_weight": 5.0,  # weight of |pos(v) - pos(own start)| (metres) in U
        "native_cost": True,  # pathcost in the map's native units (SPEC 6 notation); else metres
    }

    def on_reset(self) -> None:
        g = self.graph
        self._cost = np.asarray(g.native_dist if self.native_cost else g.dist)
        pos = np.asarray(g.pos)
        starts = self.view.start_vertex
        self._start_term = [self.start_weight * np.hypot(*(pos - pos[s]).T) for s in starts]
        self.tables = [_Table(self.m, self.initial_idleness) for _ in range(self.n)]
        self.heading = [int(s) for s in starts]  # private: the goal each robot travels to
        self.plan: list[int | None] = [None] * self.n
        self.announcements: list[tuple[float, int, int]] = []  # (t, sender, goal) sent
        self.redecisions = 0

    def utility(self, i: int, cv: int) -> np.ndarray:
        """Robot i's U(cv, v) for every v from its own table (U(cv, cv) = -inf)."""
        u = (self.idleness_weight * self.tables[i].g - self.cost_weight * self._cost[cv]
             - self._start_term[i])
        u[cv] = -INF
        return u

    def decide(self, i: int) -> int:
        t = self.view.time
        cur = int(self.view.vertex[i])
        tab = self.tables[i]
        tab.age(t, self.growth_rate)
        tab.g[cur] = 0.0
        goal = self.plan[i]
        if goal is None or goal == cur:
            goal = _first_max(self.utility(i, cur))
        self.plan[i] = None
        self.heading[i] = goal
        msg = tab.g.copy()
        msg[goal] = 0.0
        self.announcements.append((t, i, goal))
        for k in range(self.n):
            if k != i:
                self.receive(k, t, i, msg, goal)
        return goal

    def receive(self, k: int, t: float, sender: int, table: np.ndarray, goal: int) -> None:
        """Deliver ``TABLE(sender, table, goal)`` sent at time t to robot k."""
        tab = self.tables[k]
        np.minimum(tab.age(t, self.growth_rate), table, out=tab.g)
        waiting = k in self.view.deciding and k not in self._chosen
        if waiting and self.plan[k] is None:
            return
        effective = self.plan[k] if self.plan[k] is not None else self.heading[k]
        if effective == goal:
            at = self.heading[k]  # where k stands at its next decision
            u = self.utility(k, at)
            u[goal] = -INF
            self.plan[k] = _first_max(u) if np.isfinite(u.max()) else None
            self.redecisions += 1


class DynamicTaskAssignmentAuction(ScriptedPolicy):
    """DTAP (SPEC 6): sequential single-item auctions with a dynamic partition (module docstring)."""

    name = "DTAP"
    #: the idleness message sent before each goal (SSIPatrolAgent.cpp:683); the first
    #: auction's task requests also precede the first goal (decide)
    messages_per_decision = 1
    action_mode = "any"
    defaults = {
        "initial_factor": 2.0,  # G(v) starts at initial_factor * N
        "hop_factor": 2.0,  # U = G - hop_factor * hops * N
        "scale_n": None,  # the N of those two formulas; None = team size
        "growth_rate": 1.0,  # G grows by this much per second of simulated time
        "stale_hops": 1,  # override rule: hops(cv, v) <= stale_hops ...
        "stale_sigmas": 2.0,  # ... and G(v) > mean(G) + stale_sigmas * std(G) ...
        "native_cost": True,  # pathcost in native units (bids compare only with bids)
    }

    def on_reset(self) -> None:
        n, m, g = self.n, self.m, self.graph
        self._N = float(self.scale_n if self.scale_n is not None else n)
        cost = np.asarray(g.native_dist if self.native_cost else g.dist)
        self._cost = cost
        self._cost_l = cost.tolist()
        self._hops = np.asarray(g.hops)
        self._hop_pen = self.hop_factor * self._N * self._hops.astype(np.float64)
        self._ids = np.arange(m)
        self.tables = [_Table(m, self.initial_factor * self._N) for _ in range(n)]
        # bid records of holder h: bids[h][v][k], stamps[h][v][k], owner[h][v].  Every robot
        # receives every BID message (the sender included), so all holders' records are equal
        # at all times; one set of lists serves as every holder's copy (updated once per
        # message instead of n times).  Each robot still reads only its own entry, owner[k].
        bids = [[INF] * n for _ in range(m)]
        stamps = [[-1] * n for _ in range(m)]
        owner = [-1] * m
        self.bids = [bids] * n
        self.stamps = [stamps] * n
        self.owner = [owner] * n
        self.n_tasks = [0] * n
        self._centre: list[int | None] = [None] * n
        self.cur = [int(s) for s in self.view.start_vertex]
        self.nxt: list[int | None] = [None] * n
        self.nn: list[int | None] = [None] * n
        self._arrived = [-1.0] * n  # time of each robot's last processed arrival
        self._seq = itertools.count()
        self.auction_rounds = 0
        self.fallbacks = 0

    # -- channel ---------------------------------------------------------------------------
    def broadcast_bid(self, sender: int, v: int, value: float) -> None:
        """Deliver ``BID(sender, v, value)`` to every robot (the sender included)."""
        stamp = next(self._seq)
        row = self.bids[0][v]
        st = self.stamps[0][v]
        row[sender] = value
        st[sender] = stamp
        old = self.owner[0][v]
        if old == sender:  # the owner bid again: rescan (lower wins, ties to the newer)
            new, bb, bs = sender, value, stamp
            for k in range(self.n):
                b = row[k]
                if b < bb or (b == bb and st[k] > bs):
                    new, bb, bs = k, b, st[k]
            if new == old:
                return
        elif old < 0 or value <= row[old]:
            new = sender  # lower wins, ties to the newer (this message)
        else:
            return
        self._set_owner(v, old, new)

    def _deliver_replies(self, v: int, values: list[float | None]) -> None:
        """Deliver the replies ``BID(k, v, values[k])`` (k in id order, None = no reply) to
        every robot; the same records as one :meth:`broadcast_bid` per reply, in one pass."""
        row = self.bids[0][v]
        st = self.stamps[0][v]
        for k in range(self.n):
            if values[k] is not None:
                row[k] = values[k]
                st[k] = next(self._seq)
        new, bb, bs = -1, INF, -1
        for k in range(self.n):
            b = row[k]
            if b < bb or (b == bb and b < INF and st[k] > bs):
                new, bb, bs = k, b, st[k]
        old = self.owner[0][v]
        if new != old:
            self._set_owner(v, old, new)

    def _set_owner(self, v: int, old: int, new: int) -> None:
        """Every holder's records now give v to ``new``: the old and new owners' task counts
        (as each holds them for itself) and centres change."""
        self.owner[0][v] = new
        if old >= 0:
            self.n_tasks[old] -= 1
            self._centre[old] = None
        if new >= 0:
            self.n_tasks[new] += 1
            self._centre[new] = None

    def _deliver_visit(self, k: int, v: int, t: float) -> None:
        """Deliver ``VISIT(k, v)`` sent at time t to every robot."""
        for tab in self.tables:
            tab.age(t, self.growth_rate)[v] = 0.0

    def _process_arrivals(self, t: float) -> None:
        for k in self.view.deciding:
            if self._arrived[k] != t:
                self._arrived[k] = t
                v = int(self.view.vertex[k])
                if self.view.leg_abandoned(k):
                    # no goal reached: auction a new one from the last vertex, as the
                    # reference's onGoalNotComplete -> compute_next_vertex (PatrolAgent.cpp:370)
                    self.cur[k] = v
                    self.nxt[k] = self.nn[k] = self._centre[k] = None
                    continue
                self._deliver_visit(k, v, t)
                self.cur[k] = v
                self.nxt[k] = self.nn[k]
                self.nn[k] = None
                self._centre[k] = None

    # -- private computations of robot k ---------------------------------------------------
    def tasks(self, k: int) -> list[int]:
        """Robot k's tasks: vertices where its own records give k the best bid."""
        own = self.owner[k]
        return [v for v in range(self.m) if own[v] == k]

    def centre(self, k: int) -> int:
        """Robot k's centre: argmin over {cur} ∪ tasks of the summed path cost to its tasks."""
        c = self._centre[k]
        if c is None:
            tasks = self.tasks(k)
            c = self.cur[k]
            if tasks:
                cand = [c] + [v for v in tasks if v != c]
                sums = self._cost[np.ix_(cand, tasks)].sum(axis=1)
                c = cand[int(np.argmin(sums))]
            self._centre[k] = c
        return c

    def bid(self, k: int, v: int) -> float:
        """Robot k's bid on v: pathcost(v, centre) (1 + |tasks|), 0 for its next / next-next."""
        if v == self.nxt[k] or v == self.nn[k]:
            return 0.0
        return self._cost_l[v][self.centre(k)] * (1 + self.n_tasks[k])

    def utility(self, i: int, cv: int) -> np.ndarray:
        """Robot i's U(cv, v) = G(v) - hop_factor hops(cv, v) N (U(cv, cv) = -inf)."""
        u = self.tables[i].g - self._hop_pen[cv]
        u[cv] = -INF
        return u

    def auction(self, i: int, cv: int) -> int:
        """Robot i auctions the vertex to visit after ``cv`` and returns the one it takes."""
        g = self.tables[i].age(self.view.time, self.growth_rate)
        u = self.utility(i, cv)
        order = np.lexsort((self._ids, -u)).tolist()
        mean = float(g.sum()) / self.m
        stale = mean + self.stale_sigmas * math.sqrt(max(0.0, float(g @ g) / self.m - mean * mean))
        hops = self._hops[cv]
        first = None
        for v in order:
            if v == cv:
                continue
            if first is None:
                first = v
            self.auction_rounds += 1
            own = self.bid(i, v)
            self.broadcast_bid(i, v, own)
            replies = [self.bid(k, v) if k != i else None for k in range(self.n)]
            best = min((b for b in replies if b is not None), default=INF)
            self._deliver_replies(v, replies)
            if own < best:
                return v
            if hops[v] <= self.stale_hops and g[v] > stale and best != 0.0:
                return v
        self.fallbacks += 1
        return int(first)

    def decide(self, i: int) -> int:
        self._process_arrivals(self.view.time)
        if self.nxt[i] is None:
            rounds = self.auction_rounds
            self.nxt[i] = self.auction(i, self.cur[i])
            # one task request per round before the first goal (SSIPatrolAgent.cpp:53, 473, 519)
            self.view.send(i, self.auction_rounds - rounds)
        self.nn[i] = self.auction(i, self.nxt[i])
        return int(self.nxt[i])
