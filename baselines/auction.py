"""DTAP (Dynamic Task Assignment with partitioning, auctions), as the reference code runs it.

docs/baselines.md, after ROS patrolling_sim ``DTASSIPart_Agent.cpp`` on top of ``SSIPatrolAgent.cpp``
(Morphdust/patrolling_sim d643153; the same code as davidbsp/patrolling_sim, with other
comments).  Line numbers below are Morphdust's (``SSI:`` / ``Part:``); docs/baselines.md lists where the published
description differs.  Goals are travelled by the shortest path without intermediate visits
(``action_mode = "any"``); path costs are ``graph.native_dist`` (pixels for ``.graph`` maps, the
reference's Dijkstra over the file costs; ``native_cost=False``: metres).  No random numbers.

Private state of every robot k (one policy object drives the team; robots learn about each other
ONLY through the messages below, delivered at the sending instant, each robot ignoring its own):

* ``G_k`` (m,): idleness estimates, every entry ``initial_factor * N`` at t = 0 (SSI:188) with
  N = ``scale_n`` or the NUMBER OF VERTICES (the reference's ``dimension``), growing by
  ``growth_rate`` per simulated second (ageing = adding the time since the last update).
* bid records ``(value_k[v], owner_k[v])``, initially (inf, none) (SSI:182; the reference's
  999999 is never reached).  ``update_bids`` (SSI:795): a bid b from s replaces the record only
  when ``value >= b`` (``hist = 0``, DTASSI.params); records are never reset.  ``force`` (SSI:490)
  sets the auctioneer's own bid unconditionally and does NOT refresh its tasks.
* tasks ``{v : owner_k[v] = k}``, refreshed by ``update_tasks`` (Part:177) after every recorded
  bid (SSI:800) and when the auctioneer wins (SSI:570); ``n_active`` = their number (Part:206).  The centre is
  recomputed only when the tasks changed (Part:209): start from ``cur_k`` and its summed path
  cost to the tasks, then each task v in id order EXCEPT the previous centre replaces it when
  its sum is strictly lower (Part:139-155).  Initially the centre is the start vertex (Part:88).
* ``bid_k(v) = pathcost(v, centre_k) * (1 + n_tasks_k)``, 0 when v is k's next or next-next
  vertex (Part:100-131).

Messages (:attr:`msg_count` counts those sent in the current decision, ``messages`` the totals):

* ``TABLE(i, G_i)``: receivers age their table and take the element-wise min (SSI:807).
* ``REQUEST(i, v, b)``: receiver k records it (``update_bids``), computes its own bid, records
  that too, and replies ``BID(k, v, value_k[v])`` only if it then owns v (SSI:857-882): its
  record's value, which may be an older, lower bid than the one just computed.
* ``BID(k, v, b)``: receivers record it (SSI:890).
  Values travel as the reference's Int16 fields (``quantize_messages``): a bid as ``int(b)``, an
  idleness as ``int(10 G) / 10``; a field above 32767 is sent as 32000 (SSI:645, 676, 771).
  All robots receive a request before any reply is sent; replies go out in robot id order.

Decision of robot i (``onGoalComplete``, SSI:50-95), at t = 0 and at each arrival:

* t = 0: ``nxt = auction(cur)``; send TABLE; ``nn = auction(nxt)``; go to nxt.
* arrival at nxt: age ``G_i`` and zero ``G_i`` at the vertex it LEFT (``update_global_idleness``
  still has the old current vertex, SSI:62, 354); ``cur = nxt, nxt = nn``; ``G_i(nxt) = 0``;
  send TABLE (the reached vertex is not zeroed in it); ``nn = auction(nxt)``; go to nxt.  When
  nxt is the vertex just reached (an auction may take back its own cv in its second pass,
  below), the reference's goal is reached at once and the step repeats.

``auction(cv)`` (``compute_next_vertex``, SSI:528-609): age ``G_i`` and zero ``G_i(cur)``;
exclude cur and cv; repeat: if every vertex is excluded, clear the exclusions except cur (SSI:400,
109: cv becomes a candidate again, and its bid is 0 when it is the next vertex); take the
non-excluded v with the largest ``U = G_i(v) - hop_factor hops(cv, v) N`` (SSI:327; ties the
lowest id) and exclude it; force the own bid, send REQUEST, wait ``min(timeout, 1 + 0.1
n_active)`` s (SSI:498); take v if ``owner_i[v] = i`` (then update_tasks), or if ``hops(cv, v) <=
stale_hops``, ``G_i(v) > mean(G_i) + stale_sigmas std(G_i)`` (population) and ``value_i[v] !=
0`` (a record of 0 is a robot heading there: it locks v, SSI:694-732); else go on.  Messages are
instantaneous here, so nothing changes while the reference would wait: when one whole pass over
the candidates leaves every record and centre as the previous pass did, the reference would loop
forever; then (and after ``max_passes`` passes) the robot takes the first candidate of the
first pass (the best U), counted in ``deadlocks``.

The reference's waits.  In the reference the first auction delays the departure at t = 0, and
the next-next auction runs while the robot travels, delaying its next departure only when it
outlasts the leg.  Each decision records ``last_wait[i]`` (the summed waits of its auction
rounds) and ``departure_wait[i]``: how long the reference robot would stay at the vertex before
leaving, from the reference's timeline (its goal-complete step starts when it has arrived and
its previous auction has ended; it departs after every auction of the decision but the last).
With ``apply_waits`` (default: on when the config models the reference agent's loop,
:func:`baselines.delivery.reference_agent_loop`: the ``ros`` and ``fork`` presets; off under
``"graph"``) the robot's
departure waits ``departure_wait[i]`` (``view.wait``) on top of the simulator's ``turn +
decision_delay + message_delay * messages``.  With ``delivery="global"`` (default
without that loop, as under ``"graph"``) messages are instantaneous as above, so the waits move the robots, not the
auctions' outcomes.  With ``delivery="tables"`` (default with that loop, the switch of
:func:`baselines.delivery.resolve_delivery`) every REQUEST, BID and TABLE travels on the
reference's timeline: :mod:`baselines.auction_events`.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.auction_events import AuctionTimeline
from baselines.base import ScriptedPolicy, keep_going
from baselines.delivery import reference_agent_loop, resolve_delivery

INF = math.inf
INT16_MAX = 32767
INT16_OVERFLOW = 32000  # what the reference sends instead of a value above INT16_MAX


def int16_field(x: float) -> int:
    """The reference's ``(int)x`` into an Int16 message field (C truncation, 32000 on overflow)."""
    v = int(x)
    return INT16_OVERFLOW if v > INT16_MAX else v


class DynamicTaskAssignmentAuction(ScriptedPolicy):
    """DTAP (docs/baselines.md): sequential single-item auctions with a dynamic partition (module docstring)."""

    name = "DTAP"
    action_mode = "any"
    defaults = {
        "initial_factor": 2.0,  # G(v) starts at initial_factor * N
        "hop_factor": 2.0,  # U = G - hop_factor * hops * N  (theta_hop = -2)
        "scale_n": None,  # the N of those two formulas; None = number of vertices
        "growth_rate": 1.0,  # G grows by this much per second of simulated time
        "stale_hops": 1,  # override rule: hops(cv, v) <= stale_hops ...
        "stale_sigmas": 2.0,  # ... and G(v) > mean(G) + stale_sigmas * std(G) ...
        "timeout": 3.0,  # an auction round waits min(timeout, 1 + 0.1 * n_active) s
        "quantize_messages": True,  # Int16 message fields as in the reference
        "max_passes": 50,  # bound on passes over all candidates (see deadlocks)
        "native_cost": True,  # pathcost in native units (pixels for .graph maps)
        # the departure waits departure_wait[i] (view.wait); None: only with the reference
        # agent's loop (baselines.delivery.reference_agent_loop)
        "apply_waits": None,
        # "global": messages delivered at once; "tables": on the reference's timeline, each
        # after the sender's message_delay (baselines/auction_events.py); None: "tables"
        # with the reference agent's loop (baselines.delivery.resolve_delivery)
        "delivery": None,
        # the first decisions at each robot's start jitter time (view.start_wait), in that
        # order, as the reference (PatrolAgent.cpp:836-846); False: all at t = 0 in id order
        "first_at_jitter": True,
    }

    def on_reset(self) -> None:
        if (
            isinstance(self.max_passes, bool)
            or not isinstance(self.max_passes, int)
            or self.max_passes < 1
        ):
            raise ValueError(f"DTAP: max_passes must be an integer >= 1, got {self.max_passes!r}")
        n, m, g = self.n, self.m, self.graph
        self._apply_waits = (
            reference_agent_loop(self.view.world)
            if self.apply_waits is None
            else bool(self.apply_waits)
        )
        self.delivery_used = resolve_delivery(self.delivery, self.view.world)
        self.timeline = (
            AuctionTimeline(self, self.view.world.comm.message_delay)
            if self.delivery_used == "tables"
            else None
        )
        # message loss (docs/baselines.md, "Under message loss"): each REQUEST, BID and TABLE
        # is drawn per receiver at its publish time on the timeline
        self._lossy = self.timeline is not None and self.view.message_loss_on
        self._N = float(self.scale_n if self.scale_n is not None else m)
        cost = np.asarray(g.native_dist if self.native_cost else g.dist)
        self._cost = cost
        self._cost_l = cost.tolist()
        self._hops = np.asarray(g.hops)
        self._hops_l = self._hops.tolist()
        self._hop_pen = self.hop_factor * self._N * self._hops.astype(np.float64)
        self._ids = np.arange(m)
        self._others = [[k for k in range(n) if k != i] for i in range(n)]
        # one (n, m) array; tables[k] is a view of its row k
        self._table_array = np.full((n, m), self.initial_factor * self._N)
        self.tables = list(self._table_array)
        self._stamp = [0.0] * n
        self.value = [[INF] * m for _ in range(n)]  # value[k][v]: k's bid record on v
        self.owner = [[-1] * m for _ in range(n)]  # owner[k][v]: its robot (-1 = none)
        self._is_task = [[False] * m for _ in range(n)]  # tasks as of the last update_tasks
        self._dirty: list[set[int]] = [set() for _ in range(n)]
        self.n_active = [0] * n
        self.centre = [int(s) for s in self.view.start_vertex]
        self.cur = [int(s) for s in self.view.start_vertex]
        self.nxt: list[int | None] = [None] * n
        self.nn: list[int | None] = [None] * n
        self._first = [True] * n
        self._first_act = True  # the next act is the t = 0 one
        self._vt: float | None = None  # the clock while a first decision runs at its jitter
        self.msg_count = 0  # messages sent during the current decision
        self.own_count = 0  # of those, the messages robot i itself sent (TABLE, REQUEST)
        self._own_before = 0  # own messages sent before the decision's last auction began
        self.messages = {"table": 0, "request": 0, "bid": 0}
        self.last_wait = [0.0] * n  # the reference's total auction wait of the last decision
        self.departure_wait = [0.0] * n  # how long the reference robot would still wait here
        self._busy_until = [0.0] * n  # when its last auction would end in the reference
        self.auction_waits: list[float] = []  # the wait of each auction of the current decision
        self.auction_rounds = 0
        self.deadlocks = 0

    # -- idleness table --------------------------------------------------------------------
    def age(self, k: int, t: float | None = None) -> np.ndarray:
        """Robot k's table aged to t (default: now)."""
        if t is None:
            t = self._now()
        if t != self._stamp[k]:
            self.tables[k] += self.growth_rate * (t - self._stamp[k])
            self._stamp[k] = t
        return self.tables[k]

    def table_message(self, i: int) -> np.ndarray:
        """The idleness values of ``TABLE(i, G_i)`` as sent (a copy)."""
        g = self.tables[i]
        if self.quantize_messages:  # int(10 G) / 10, G >= 0: truncation is the floor
            q = np.floor(10.0 * g)
            if q.max() > INT16_MAX:
                q[q > INT16_MAX] = INT16_OVERFLOW
            q /= 10.0
            return q
        return g.copy()

    def send_table(self, i: int) -> None:
        """``TABLE(i, G_i)``: every other robot ages its table and keeps the element-wise min."""
        self.merge_table(i, self.table_message(i), self._now())
        self._sent("table")

    def merge_table(self, i: int, msg: np.ndarray, t: float) -> None:
        """Every robot but i ages its table to t and keeps the element-wise min with ``msg``:
        :meth:`age` then ``np.minimum`` per robot, on all rows at once (the same operations;
        a row with nothing to age gets + 0.0; the sender's row is put back)."""
        stamp = self._stamp
        if self._lossy:
            got = set(self._reached(i))
            missed = [k for k in self._others[i] if k not in got]
            if missed:  # those robots keep their table and stamp as they are
                kept = self._table_array[missed].copy(), [stamp[k] for k in missed]
        dt = self.growth_rate * (t - np.array(stamp))  # 0.0 where t equals the stamp
        dt[i] = 0.0
        arr = self._table_array
        arr += dt[:, None]
        row = arr[i].copy()  # the sender keeps its own table
        np.minimum(arr, msg, out=arr)
        arr[i] = row
        own = stamp[i]
        stamp[:] = [t] * self.n
        stamp[i] = own
        if self._lossy and missed:
            arr[missed] = kept[0]
            for k, s0 in zip(missed, kept[1], strict=True):
                stamp[k] = s0

    def _reached(self, i: int) -> list[int]:
        """The other robots that robot i's message published now reaches (the view's draw per
        receiver, in id order, at the timeline's time)."""
        t = self.timeline.now
        return [k for k in self._others[i] if self.view.delivered(i, k, t)]

    def _sent(self, kind: str) -> None:
        self.messages[kind] += 1
        self.msg_count += 1
        if kind != "bid":  # TABLE and REQUEST are the decider's own; replies block their senders
            self.own_count += 1

    # -- bid records -----------------------------------------------------------------------
    def record(self, k: int, v: int, b: float, sender: int) -> None:
        """``update_bids``: robot k records bid b of ``sender`` on v if it is at most the record."""
        if self.value[k][v] >= b:
            self.value[k][v] = b
            if self.owner[k][v] != sender:
                self.owner[k][v] = sender
                self._dirty[k].add(v)
        self.update_tasks(k)

    def force(self, k: int, v: int, b: float) -> None:
        """``force_bid``: robot k sets its own bid on v (its tasks are not refreshed)."""
        self.value[k][v] = b
        if self.owner[k][v] != k:
            self.owner[k][v] = k
            self._dirty[k].add(v)

    def update_tasks(self, k: int) -> None:
        """Tasks from the records; the centre is recomputed only when they changed."""
        dirty = self._dirty[k]
        if not dirty:
            return
        own, is_task = self.owner[k], self._is_task[k]
        changed = False
        for v in dirty:
            now = own[v] == k
            if now != is_task[v]:
                is_task[v] = now
                self.n_active[k] += 1 if now else -1
                changed = True
        dirty.clear()
        if changed:
            self._recentre(k)

    def _recentre(self, k: int) -> None:
        tasks = self.tasks(k)
        best = self.cur[k]
        if tasks:
            cand = [best] + [v for v in tasks if v != self.centre[k]]
            sums = self._cost[np.ix_(cand, tasks)].sum(axis=1)
            best = cand[int(np.argmin(sums))]  # the first minimum: strict improvement only
        self.centre[k] = best

    def tasks(self, k: int) -> list[int]:
        """Robot k's tasks as of its last update_tasks (ascending)."""
        return [v for v, t in enumerate(self._is_task[k]) if t]

    def bid(self, k: int, v: int) -> float:
        """Robot k's bid on v: pathcost(v, centre) (1 + tasks), 0 for its next / next-next."""
        if v == self.nxt[k] or v == self.nn[k]:
            return 0.0
        return self._cost_l[v][self.centre[k]] * (1 + self.n_active[k])

    def _field(self, b: float) -> float:
        return float(int16_field(b)) if self.quantize_messages else b

    def request(self, i: int, v: int, b: float) -> None:
        """``REQUEST(i, v, b)`` to every other robot, then their replies ``BID`` in id order,
        all at once (``delivery="global"``)."""
        self._sent("request")
        for k, r in self.receive_request(i, v, self._field(b)):
            self._sent("bid")
            self.receive_bid(k, v, r)

    def receive_request(self, i: int, v: int, sent: float) -> list[tuple[int, float]]:
        """Every other robot handles ``REQUEST(i, v, sent)``: the replies ``(k, value)`` it
        sends, in id order.  Each delivery is exactly :meth:`record`, each bid :meth:`bid`
        (inlined here: this is DTAP's inner loop)."""
        value, owner, dirty, update = self.value, self.owner, self._dirty, self.update_tasks
        nxt, nn, centre, active, cost_v = (
            self.nxt,
            self.nn,
            self.centre,
            self.n_active,
            self._cost_l[v],
        )
        quantize = self.quantize_messages
        replies = []
        for k in self._reached(i) if self._lossy else self._others[i]:
            vk, ok, dk = value[k], owner[k], dirty[k]
            x, o = vk[v], ok[v]  # update_tasks changes neither
            if x >= sent:  # record(k, v, sent, i)
                vk[v] = x = sent
                if o != i:
                    ok[v] = o = i
                    dk.add(v)
            if dk:
                update(k)
            my = 0.0 if v == nxt[k] or v == nn[k] else cost_v[centre[k]] * (1 + active[k])
            if x >= my:  # record(k, v, my, k)
                vk[v] = x = my
                if o != k:
                    ok[v] = o = k
                    dk.add(v)
            if dk:
                update(k)
            if o == k:
                if quantize:  # _field
                    y = int(x)
                    x = float(INT16_OVERFLOW if y > INT16_MAX else y)
                replies.append((k, x))
        return replies

    def receive_bid(self, k: int, v: int, r: float) -> None:
        """Every robot but k records ``BID(k, v, r)``."""
        value, owner, dirty, update = self.value, self.owner, self._dirty, self.update_tasks
        for j in self._reached(k) if self._lossy else self._others[k]:
            vj, dj = value[j], dirty[j]
            if vj[v] >= r:  # record(j, v, r, k)
                vj[v] = r
                oj = owner[j]
                if oj[v] != k:
                    oj[v] = k
                    dj.add(v)
            if dj:
                update(j)

    # -- auction ---------------------------------------------------------------------------
    def utility(self, i: int, cv: int) -> np.ndarray:
        """Robot i's U(cv, v) = G(v) - hop_factor hops(cv, v) N for every v."""
        return self.tables[i] - self._hop_pen[cv]

    def auction(self, i: int, cv: int) -> int:
        """``compute_next_vertex(cv)`` of robot i: the vertex it takes (module docstring)."""
        g = self.age(i)
        cur = self.cur[i]
        g[cur] = 0.0
        self.auction_waits.append(0.0)
        self._own_before = self.own_count  # own messages sent before this auction began
        # U descending, ties to the lowest id (a stable sort of -U = pen - G)
        order = np.argsort(self._hop_pen[cv] - self.tables[i], kind="stable").tolist()
        mean = float(g.sum()) / self.m
        stale = mean + self.stale_sigmas * math.sqrt(max(0.0, float(g @ g) / self.m - mean * mean))
        hops = self._hops_l[cv]
        excluded = {cur, cv}
        first = None
        before = None
        # the round below is force(i, v, bid(i, v)) then request(i, v, bid), inlined (DTAP's
        # inner loop; tests pin those methods on their own)
        value_i, owner_i, dirty_i = self.value[i], self.owner[i], self._dirty[i]
        centre, active, nxt, nn, cost_l = (
            self.centre,
            self.n_active,
            self.nxt[i],
            self.nn[i],
            self._cost_l,
        )
        messages, quantize, timeout = self.messages, self.quantize_messages, self.timeout
        stale_hops = self.stale_hops
        rounds = 0
        wait = 0.0
        for _ in range(self.max_passes):
            for v in order:
                if v in excluded:
                    continue
                if first is None:
                    first = v
                rounds += 1
                wait += min(timeout, 1.0 + 0.1 * active[i])
                b = 0.0 if v == nxt or v == nn else cost_l[v][centre[i]] * (1 + active[i])
                value_i[v] = b
                if owner_i[v] != i:
                    owner_i[v] = i
                    dirty_i.add(v)
                messages["request"] += 1
                if quantize:
                    x = int(b)
                    b = float(INT16_OVERFLOW if x > INT16_MAX else x)
                replies = self.receive_request(i, v, b)
                messages["bid"] += len(replies)
                for k, r in replies:
                    self.receive_bid(k, v, r)
                self.msg_count += 1 + len(replies)
                self.own_count += 1
                if owner_i[v] == i:
                    self.update_tasks(i)
                    self.auction_rounds += rounds
                    self.auction_waits[-1] += wait
                    return v
                if hops[v] <= stale_hops and g[v] > stale and value_i[v] != 0.0:
                    self.auction_rounds += rounds
                    self.auction_waits[-1] += wait
                    return v
            snap = self._snapshot()
            if snap == before:
                break  # this pass repeated the last one: the reference would loop forever
            before = snap
            excluded = {cur}
        self.auction_rounds += rounds
        self.auction_waits[-1] += wait
        self.deadlocks += 1
        return int(first)

    def _snapshot(self) -> tuple:
        """Every robot's records, tasks and centre (copies: compared by ``==`` after a pass;
        the values are never NaN or -0.0, so ``==`` is the identity of their repr)."""
        return (
            [r[:] for r in self.value],
            [r[:] for r in self.owner],
            [r[:] for r in self._is_task],
            self.n_active[:],
            self.centre[:],
        )

    def _goal_complete(self, i: int) -> None:
        """``onGoalComplete`` after the first: the robot has reached ``nxt``."""
        g = self.age(i)
        g[self.cur[i]] = 0.0
        self.cur[i] = int(self.nxt[i])
        self.nxt[i] = self.nn[i]
        self.nn[i] = None
        g[self.nxt[i]] = 0.0
        self.send_table(i)
        self.nn[i] = self.auction(i, self.nxt[i])

    def _now(self) -> float:
        """The policy's clock: the simulator's time, or a robot's start jitter time while its
        first decision runs (``first_at_jitter``)."""
        return self.view.time if self._vt is None else self._vt

    def _first_order(self, deciding: list[int]) -> tuple[list[int], dict[int, float]]:
        """At the first act with ``first_at_jitter``: the robots in the order of their start
        jitter times (``view.start_wait``; ties: id order) and those times; else as given."""
        if not (self.first_at_jitter and self._first_act):
            return deciding, {}
        self._first_act = False
        waits = self.view.start_wait
        order = sorted(deciding, key=lambda r: (waits[r], r))
        return order, {i: float(waits[i]) for i in order}

    def act(self, observations, infos):
        self._chosen = {}
        actions, deciding = keep_going(infos)
        deciding, starts = self._first_order(deciding)
        if self.timeline is None:
            for i in deciding:  # ScriptedPolicy.act, at each robot's own first-decision time
                self._vt = starts.get(i)
                g = int(self.decide(i))
                self._chosen[i] = g
                actions[f"robot_{i}"] = g
            self._vt = None
            return actions
        t = self.view.time
        view = self.view
        goals = self.timeline.decide(
            deciding,
            t,
            [view.leg_abandoned(i) for i in deciding],
            [int(view.vertex[i]) for i in deciding],
            starts,
        )
        for i, (goal, at, own) in zip(deciding, goals):
            # the own sends before sendGoal block the robot (view.send); the rest of the time
            # until sendGoal is the round waits and the wait for the previous auction (the
            # simulator adds the start jitter to the first departure itself)
            self.view.send(i, own)
            self.departure_wait[i] = max(0.0, at - t - starts.get(i, 0.0) - own * self.timeline.d)
            if self._apply_waits and self.departure_wait[i] > 0.0:
                self.view.wait(i, self.departure_wait[i])
            self._chosen[i] = goal
            actions[f"robot_{i}"] = goal
        return actions

    def decide(self, i: int) -> int:
        self.msg_count = 0
        self.own_count = 0
        self.auction_waits = []
        if self._first[i]:
            self._first[i] = False
            self.nxt[i] = self.auction(i, self.cur[i])
            self.send_table(i)
            self.nn[i] = self.auction(i, self.nxt[i])
        elif self.view.leg_abandoned(i):
            # no goal reached (interference_mode="ros"): onGoalNotComplete auctions a new next
            # vertex from the last vertex reached, and sends no table (PatrolAgent.cpp:370)
            self.cur[i] = int(self.view.vertex[i])
            self.nxt[i] = self.auction(i, self.cur[i])
            self.nn[i] = self.auction(i, self.nxt[i])
        else:
            self._goal_complete(i)
            while self.nxt[i] == self.cur[i]:  # its next vertex is where it stands
                self._goal_complete(i)
        self._account_waits(i)
        # each own message (TABLE, one REQUEST per auction round) sent before the goal delays
        # the departure by message_delay (PatrolAgent::do_send_message blocks the sender); the
        # last auction of a decision (the next-next vertex) runs after sendGoal
        # (SSIPatrolAgent.cpp:82-89), so its requests overlap the travel
        self.view.send(i, self._own_before)
        if self._apply_waits and self.departure_wait[i] > 0.0:
            self.view.wait(i, self.departure_wait[i])
        return int(self.nxt[i])

    def _account_waits(self, i: int) -> None:
        """The reference's timing of this decision (applied with ``apply_waits``, module docstring).
        Its goal-complete step starts when the robot has arrived AND its previous auction has
        ended; it departs after every auction of this decision but the last (at t = 0: after
        the first; after a "stay", after the auction that returned the vertex it stands on)."""
        t = self._now()
        begin = max(t, self._busy_until[i])
        self.last_wait[i] = sum(self.auction_waits)
        self.departure_wait[i] = begin - t + sum(self.auction_waits[:-1])
        self._busy_until[i] = begin + self.last_wait[i]
