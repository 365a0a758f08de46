"""Legs of robot motion: routes, turns, departure waits, rest points (PatrolSim's ``legs``).

A decision gives robot i a *leg*: the shortest path from where it stands (a vertex, or a rest
point ``(a, b, d)`` on edge (a, b), ``d`` metres from a) to its goal.  The departure waits for
the turn (``turn_rate`` / ``turn_accel``), ``decision_delay``, ``message_delay``
per coordination message sent with the decision, and, at the first decision, the robot's start
jitter.  With ``goal_tolerance`` > 0 the goal counts as reached ``goal_tolerance`` metres of path
before it (never before the last vertex passed): the robot stops there, on the last edge.

The part handles the leg events ``ARRIVE``, ``PASS`` and ``ABORT`` and sends ``decided``,
``arrived`` and ``passed``; it listens to ``replanned`` (it issues the leg's events again) and
``lanes_changed`` (new routes go round closed lanes).
"""

from __future__ import annotations

from heapq import heappush

import numpy as np

from patrol_env.maps.graph import _all_pairs
from patrol_env.sim.events import ABORT, ARRIVE, PASS, Signals, SimError
from patrol_env.sim.motion import (
    INF,
    arc_at,
    arc_plan,
    arc_time,
    point_at,
    position,
    speed_at,
    travel_time,
    turn_angle,
    turn_time,
)

#: metres added to a single-lane edge with a halted robot inside when a route is chosen: the
#: planners go round it wherever the map allows (docs/model.md, "Robot failures")
BLOCKED_PENALTY = 1.0e6


def check_goal(rob, i: int, goal: int, m: int, now: float) -> int:
    """Robot i's current vertex, once it is at a decision point and ``goal`` is another
    vertex of the map; else a :class:`SimError` saying which (every motion backend's rule)."""
    if i not in rob.pending:
        raise SimError(f"robot_{i} is not at a decision point at t={now:.3f}")
    cur = rob.vertex[i]
    if not (0 <= goal < m) or goal == cur:
        raise SimError(
            f"robot_{i}: goal {goal} is not another vertex of the map "
            f"(current vertex {cur}, vertices 0..{m - 1})"
        )
    return cur


def rest_at(rob, i: int, s: float) -> tuple[int, int, float]:
    """The rest point ``(a, b, d)`` at path length ``s`` of robot i's current leg."""
    verts, cum = rob.leg[i]
    k = 0
    while k < len(cum) - 2 and cum[k + 1] <= s:
        k += 1
    a, b, d0 = rob.leg_edge0[i] if k == 0 else (verts[k], verts[k + 1], 0.0)
    return a, b, d0 + (s - cum[k])


def brake(rob, cfg, i: int, t: float, s: float) -> tuple[float, float]:
    """Braking of robot i from path length s at time t, at ``accel`` from its true trapezoid
    speed v: (``v / accel`` s, ``v^2 / (2 accel)`` m of path, at most to where its goal counts
    as reached).  Shared by the ros interference stop and the cancel."""
    t_s, _, seg_len, seg_t = rob.seg[i]
    v = speed_at(t - t_s, seg_len, seg_t, cfg.motion.speed, cfg.motion.accel)
    return v / cfg.motion.accel, min(v * v / (2.0 * cfg.motion.accel), rob.leg_end[i] - s)


class LegPlanner:
    """Routes and legs: the ``legs`` part of PatrolSim.  It owns the route caches (pure
    functions of the graph and config, kept across episodes) and reads and writes the robots'
    legs and plans (sim/state.py)."""

    def __init__(self, graph, config, signals: Signals) -> None:
        self.graph, self.cfg, self.m = graph, config, graph.n_vertices
        self._decided, self._arrived = signals.decided, signals.arrived
        self._passed, self._cancelled = signals.passed, signals.cancelled
        self.xy = [(float(x), float(y)) for x, y in graph.pos]
        self._paths: dict[tuple[int, int], tuple[list[int], list, list[float], float]] = {}
        self._boxes: dict[tuple[int, int], tuple[float, float, float, float]] = {}
        self._turns: dict[tuple[int, int, int], float] = {}
        self._shapes: dict[tuple, tuple] = {}
        # the routes new legs take: the graph's shortest paths, or round closed passages
        self._route_dist, self._route_hop = graph.dist, graph.next_hop

    def share_caches(self, other: LegPlanner) -> None:
        """Use the route caches of ``other``, a planner on the same graph and config (the
        batched env lets the episodes on one map warm them once); :meth:`reroute` gives this
        planner its own again."""
        self._paths, self._boxes = other._paths, other._boxes
        self._turns, self._shapes = other._turns, other._shapes

    def reroute(self, closed) -> None:
        """The routes every new leg takes (:meth:`route`): the graph's shortest paths, with
        ``BLOCKED_PENALTY`` metres added to each closed lane edge in ``closed`` (edges with a
        halted robot inside, sim/failures.py) for the choice of route only (a leg through one
        still has its true length).  The route caches are replaced by empty ones of this
        simulator's own (the batched env lets episodes on one map share them: their routes
        must not reach the others)."""
        g = self.graph
        if closed:
            cost = np.array(g.cost)
            for a, b in closed:
                cost[a, b] += BLOCKED_PENALTY
                cost[b, a] += BLOCKED_PENALTY
            self._route_dist, _, self._route_hop = _all_pairs(cost, list(g.neighbors))
        else:
            self._route_dist, self._route_hop = g.dist, g.next_hop
        self._paths, self._boxes, self._shapes = {}, {}, {}

    def handles(self) -> dict:
        """The event kinds it applies: the leg events."""
        return {ARRIVE: self.on_arrive, PASS: self.on_pass, ABORT: self.on_abort}

    def listens(self) -> dict:
        """The signals it follows."""
        return {"replanned": self.reissue, "lanes_changed": self.reroute}

    def start(self, events, robots) -> None:
        """A new episode's state (sim/state.py)."""
        self.ev, self.rob = events, robots

    def route(self, u: int, v: int) -> tuple[list[int], list, list[float], float]:
        """Shortest path u -> v: (vertices, positions, cumulative lengths, travel time)."""
        key = (u, v)
        r = self._paths.get(key)
        if r is None:
            hop = self._route_hop  # the graph's next hops, or round closed passages
            verts = [u]
            w = u
            while w != v:
                w = int(hop[w, v])
                verts.append(w)
            cum = [0.0]
            for a, b in zip(verts, verts[1:]):
                cum.append(cum[-1] + float(self.graph.cost[a, b]))
            tt = travel_time(cum[-1], self.cfg.motion.speed, self.cfg.motion.accel)
            xys = [self.xy[w] for w in verts]
            r = (verts, xys, cum, tt)
            self._paths[key] = r
            xs = [p[0] for p in xys]
            ys = [p[1] for p in xys]
            self._boxes[key] = (min(xs), max(xs), min(ys), max(ys))
        return r

    def _turn_time(self, prev: int, cur: int, nxt: int) -> float:
        """Seconds to turn at ``cur`` from the edge prev->cur onto cur->nxt (cached)."""
        key = (prev, cur, nxt)
        t = self._turns.get(key)
        if t is None:
            t = turn_time(
                turn_angle(self.xy[prev] if prev >= 0 else None, self.xy[cur], self.xy[nxt]),
                self.cfg.motion.turn_rate,
                self.cfg.motion.turn_accel,
            )
            self._turns[key] = t
        return t

    def send(self, i: int, count: int = 1) -> None:
        """Robot i (deciding) sends ``count`` coordination messages with its pending decision:
        its departure waits ``message_delay`` per message (the reference blocks before each)."""
        rob = self.rob
        if i not in rob.pending:
            raise SimError(f"robot_{i} sends a message at t={self.ev.now:.3f} but is not deciding")
        if not isinstance(count, int) or count < 0:
            raise SimError(f"robot_{i}: message count {count!r} must be an integer >= 0")
        rob.messages[i] += count

    def wait(self, i: int, seconds: float) -> None:
        """Robot i (deciding) waits ``seconds`` more before departing on its pending decision (a
        policy's own processing time, e.g. DTAP's auction rounds); added to the departure wait."""
        rob = self.rob
        if i not in rob.pending:
            raise SimError(f"robot_{i} asks to wait at t={self.ev.now:.3f} but is not deciding")
        if not (isinstance(seconds, (int, float)) and 0.0 <= seconds < float("inf")):
            raise SimError(f"robot_{i}: wait {seconds!r} must be a finite number of seconds >= 0")
        rob.extra_wait[i] += float(seconds)

    def _route_from_rest(self, rest: tuple[int, int, float], goal: int):
        """The shortest leg from rest point ``(a, b, d)`` to ``goal``: (verts, xys, cum,
        first edge, turn seconds); ``verts[0]`` is -1 (the rest point is no vertex)."""
        a, b, d = rest
        g = self.graph
        c = float(g.cost[a, b])
        dist = self._route_dist  # the graph's, or round closed passages (sim/failures.py)
        fwd = (c - d) + (float(dist[b, goal]) if b != goal else 0.0)
        back = d + (float(dist[a, goal]) if a != goal else 0.0)
        (xa, ya), (xb, yb) = self.xy[a], self.xy[b]
        f = d / c if c > 0 else 0.0
        p = (xa + f * (xb - xa), ya + f * (yb - ya))
        if fwd <= back:
            first, off, edge0 = b, c - d, (a, b, d)
        else:
            first, off, edge0 = a, d, (b, a, c - d)
        if first == goal:
            tv, txy, tcum = [goal], [self.xy[goal]], [0.0]
        else:
            tv, txy, tcum, _ = self.route(first, goal)
        verts = [-1, *tv]
        xys = [p, *txy]
        cum = [0.0] + [off + x for x in tcum]
        if first == a:
            turn = self._turn_time(a, b, a)  # reversal on the edge
        else:
            turn = self._turn_time(a, b, verts[2]) if len(verts) > 2 else 0.0
        return verts, xys, cum, edge0, turn

    def _shape(self, rest: tuple[int, int, float] | None, cur: int, goal: int) -> tuple:
        """The leg from ``rest`` (or vertex ``cur``) to ``goal``, cut where the goal counts as
        reached: (verts, xys, cum, first edge, turn or None, bbox, end, travel time); cached.

        ``xys``/``cum`` end at path length ``end`` (``verts`` keeps the goal as last entry).
        The turn from a vertex depends on the previous vertex, so it is None there.
        """
        key = (cur, goal) if rest is None else (*rest, goal)
        shape = self._shapes.get(key)
        if shape is not None:
            return shape
        cfg = self.cfg
        if rest is None:
            verts, xys, cum, tt = self.route(cur, goal)
            box = self._boxes[(cur, goal)]  # the path's vertices bound the whole plan
            edge0, turn = (cur, verts[1], 0.0), None
        else:
            verts, xys, cum, edge0, turn = self._route_from_rest(rest, goal)
            xs = [q[0] for q in xys]
            ys = [q[1] for q in xys]
            box = (min(xs), max(xs), min(ys), max(ys))
            tt = travel_time(cum[-1], cfg.motion.speed, cfg.motion.accel)
        end = cum[-1]
        if cfg.motion.goal_tolerance > 0.0:
            end = max(cum[-1] - cfg.motion.goal_tolerance, cum[-2])
            if end < cum[-1]:
                xys = [*xys[:-1], point_at(xys, cum, end)]
                cum = [*cum[:-1], end]
                tt = travel_time(end, cfg.motion.speed, cfg.motion.accel)
        # the departure-independent parts of motion.path_pieces: offsets of the vertex times
        # (the same floats: t_dep + tt * (c / L)), each segment's start and displacement, and
        # the pass events (a vertex at the cut point is superseded by the arrival)
        total = cum[-1]
        rel = [tt * (c / total) for c in cum[:-1]] if total > 0 else [0.0] * (len(cum) - 1)
        segs = [
            (*xys[k - 1], xys[k][0] - xys[k - 1][0], xys[k][1] - xys[k - 1][1])
            for k in range(1, len(xys))
        ]
        passes = [(k, verts[k]) for k in range(1, len(verts) - 1) if cum[k] < end]
        shape = (verts, xys, cum, edge0, turn, box, end, tt, rel, segs, passes)
        self._shapes[key] = shape
        return shape

    def decide(self, i: int, goal: int) -> None:
        """Robot i (at a decision point) heads for ``goal`` by the shortest path."""
        rob = self.rob
        cur = check_goal(rob, i, goal, self.m, self.ev.now)
        if self._decided.listeners:
            self._decided.send(i, goal, self.ev.now)
        cfg = self.cfg
        shape = self._shapes.get((cur, goal) if rob.rest[i] is None else (*rob.rest[i], goal))
        if shape is None:
            shape = self._shape(rob.rest[i], cur, goal)
        verts, xys, cum, edge0, turn, box, end, tt, rel, segs, passes = shape
        if turn is None:
            turn = self._turns.get((rob.prev[i], cur, verts[1]))
            if turn is None:
                turn = self._turn_time(rob.prev[i], cur, verts[1])
        t = self.ev.now
        wait = (
            turn
            + cfg.motion.decision_delay
            + cfg.comm.message_delay * rob.messages[i]
            + rob.extra_wait[i]
        )
        if rob.decisions[i] == 0:
            wait += rob.start_wait[i]
        rob.messages_sent[i] += rob.messages[i]
        rob.messages[i] = 0
        rob.extra_wait[i] = 0.0
        t_dep = t + wait
        # motion.path_pieces from the cached template (identical floats)
        times = [t_dep + r for r in rel]
        t_arr = t_dep + tt
        times.append(t_arr)
        x, y = xys[0]
        plan = [(t, t_dep, x, y, 0.0, 0.0)] if t_dep > t else []
        t0 = times[0]
        for t1, (x0, y0, dx, dy) in zip(times[1:], segs):
            dt = t1 - t0
            if dt > 0.0:
                plan.append((t0, t1, x0, y0, dx / dt, dy / dt))
            t0 = t1
        plan.append((t_arr, INF, *xys[-1], 0.0, 0.0))
        rob.plan[i] = plan
        rob.boxes[i] = box
        if rob.box_cols is not None:
            rob.box_cols[:, i] = box
        rob.depart[i] = t_dep
        rob.arrival[i] = t_arr
        rob.travel[i] = end
        rob.leg[i] = (verts, cum)
        rob.leg_xys[i] = xys
        rob.leg_edge0[i] = edge0
        rob.leg_end[i] = end
        rob.leg_arcs[i] = [(t_dep, t_arr, 0.0, end)]
        rob.seg[i] = (t_dep, 0.0, end, tt)
        rob.leg_stops[i] = 0
        rob.goal[i] = goal
        ver = rob.version[i] + 1
        rob.version[i] = ver
        heap, seq = self.ev.heap, self.ev.seq
        for k, v in passes:
            heappush(heap, (times[k], PASS, i, v, next(seq), ver))
        heappush(heap, (t_arr, ARRIVE, i, goal, next(seq), ver))
        rob.decisions[i] += 1
        rob.pending.remove(i)
        rob.dirty.add(i)

    def rest_at(self, i: int, s: float) -> tuple[int, int, float]:
        """The rest point ``(a, b, d)`` at path length ``s`` of robot i's current leg."""
        return rest_at(self.rob, i, s)

    def cancel(self, i: int) -> None:
        """Robot i (travelling) cancels its goal: it brakes at ``accel`` to rest (``v^2 / (2
        accel)`` of path in ``v / accel`` s at a constant rate, ``v`` its true trapezoid speed
        now, at most to where the goal counts as reached), then decides again from that rest
        point like after an abandoned leg (ABORT; no visit, no interference counted).

        Already at rest (an interference pause or stop, blocked) it decides again at once;
        braking (a "ros" interference stop) it finishes that braking first; still in its
        departure wait it decides again at once from where it stands.  While braking after a
        cancel it ignores interference; a block on the way abandons at the block's end.  A
        failed robot ignores it (docs/model.md, "Robot failures": its software is down, the
        request is lost; :meth:`PatrolSim.cancel` drops it).
        """
        rob = self.rob
        t = self.ev.now
        if i in rob.pending or t >= rob.arrival[i]:
            raise SimError(
                f"robot_{i} cannot cancel at t={t:.3f}: it is not travelling "
                f"(it is deciding or has reached its goal)"
            )
        if rob.cancelling[i]:
            return  # already stopping for a cancel
        rob.cancelling[i] = True
        self._cancelled.send(i, t)  # resting behind a blocker: it abandons now (Blocking)
        x, y = position(rob.plan[i], t)
        if t < rob.depart[i]:  # departure wait: decide again from the same place
            rob.leg_arcs[i] = []
            rob.arrival[i] = t
            rob.plan[i] = [(t, INF, x, y, 0.0, 0.0)]
            self.reissue(i, t, 0.0, ABORT)
            return
        arcs = rob.leg_arcs[i]
        s = arc_at(arcs, t)
        piece = next((p for p in arcs if p[0] <= t < p[1]), None)
        if piece is None or piece[2] == piece[3]:
            kept = [(t, t, s, s)]  # at rest
        elif piece == rob.braking[i]:
            kept = [(t, piece[1], s, piece[3])]  # already braking: finish it
        else:
            tb, brake = self.brake(i, t, s)
            kept = [(t, t + tb, s, s + brake)] if tb > 0.0 else [(t, t, s, s)]
            rob.braking[i] = kept[0]
        s_stop = kept[-1][3]
        rob.leg_arcs[i] = kept
        rob.arrival[i] = kept[-1][1]
        xys, cum = rob.leg_xys[i], rob.leg[i][1]
        plan = arc_plan(kept, xys, cum)
        plan.append((rob.arrival[i], INF, *point_at(xys, cum, s_stop), 0.0, 0.0))
        rob.plan[i] = plan
        self.reissue(i, t, s_stop, ABORT)

    def brake(self, i: int, t: float, s: float) -> tuple[float, float]:
        """Braking of robot i from path length s at time t (:func:`brake`)."""
        return brake(self.rob, self.cfg, i, t, s)

    def reissue(self, h: int, t: float, reach: float, kind: int) -> None:
        """Re-issue robot h's pass events (path points in (arc now, ``reach``)) and its end
        event (ARRIVE or ABORT) for its new plan (the ``replanned`` signal)."""
        rob = self.rob
        rob.version[h] += 1
        ver = rob.version[h]
        verts, cum = rob.leg[h]
        arcs = rob.leg_arcs[h]
        s_now = arc_at(arcs, t)  # the arc pieces may start at t: earlier vertices are passed
        for k in range(1, len(verts) - 1):
            if s_now < cum[k] < reach or (kind == ABORT and cum[k] == reach > s_now):
                tk = arc_time(arcs, cum[k])
                if tk > t:
                    self.ev.push(tk, PASS, h, verts[k], ver)
        self.ev.push(rob.arrival[h], kind, h, rob.goal[h], ver)
        rob.dirty.add(h)

    def on_arrive(self, i: int, g: int, t: float, ver: int) -> None:
        """ARRIVE: robot i reaches its goal g (visit, measurement): it must decide."""
        rob = self.rob
        if ver != rob.version[i]:
            return
        end = rob.leg_end[i]
        rob.rest[i] = None
        rob.abandoned[i] = False
        if self.cfg.motion.goal_tolerance > 0.0:  # reached within the tolerance: on the last edge?
            a, b, d = rest_at(rob, i, end)
            if d < float(self.graph.cost[a, b]) - 1e-9:
                rob.rest[i] = (a, b, d)
        rob.prev[i] = rob.vertex[i]
        rob.vertex[i] = g
        rob.distance[i] += rob.travel[i]
        rob.travel[i] = 0.0
        self._arrived.send(i, g, t)
        rob.pending.append(i)
        rob.pending.sort()

    def on_pass(self, i: int, v: int, t: float, ver: int) -> None:
        """PASS: robot i passes vertex v on a multi-edge path."""
        rob = self.rob
        if ver == rob.version[i]:
            rob.prev[i] = rob.vertex[i]
            rob.vertex[i] = v
            if self._passed.listeners:
                self._passed.send(i, v, t)

    def on_abort(self, i: int, g: int, t: float, ver: int) -> None:
        """ABORT: robot i abandons its leg (:meth:`abort`)."""
        if ver == self.rob.version[i]:
            self.abort(i, t)

    def abort(self, i: int, t: float) -> None:
        """Robot i abandons its leg where it stopped: it decides again, no visit registered."""
        rob = self.rob
        rob.abandoned[i] = True
        if rob.cancelling[i]:
            rob.cancelling[i] = False
            rob.cancels[i] += 1
            if not rob.leg_arcs[i]:  # cancelled in its departure wait: stands where it was
                rob.travel[i] = 0.0
                rob.pending.append(i)
                rob.pending.sort()
                return
        else:
            rob.aborted[i] += 1
        s = rob.leg_arcs[i][-1][3]
        rob.rest[i] = rest_at(rob, i, s)
        rob.distance[i] += s
        rob.travel[i] = 0.0
        rob.pending.append(i)
        rob.pending.sort()
