"""The encoder's per-step snapshot: what the writers read from B simulators of one shape, as
arrays with a leading B (:class:`Snapshot`), the per-episode constants (:class:`Constants`) and
the robots' positions on their edges (:func:`robot_edge`)."""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np

from patrol_env.encode.leg_table import LegTable
from patrol_env.sim.motion import arc_at


def robot_edge(sim, i: int) -> tuple[int, int, float]:
    """(edge start, edge end, progress in [0, 1]) of robot i now; (v, v, 0) while standing."""
    now = sim.now
    v = sim.vertex[i]
    if not (sim.depart[i] <= now < sim.arrival[i]) or sim.travel[i] <= 0:
        return v, v, 0.0
    return _on_leg(sim.leg[i], sim.leg_distance_done(i), sim.leg_edge0[i], sim.graph.cost)


def _on_leg(leg, d: float, edge0, cost: np.ndarray) -> tuple[int, int, float]:
    """(edge start, edge end, progress) of a robot that has covered ``d`` of its leg
    ``(vertices, cumulative lengths)`` (``edge0``: the leg's first edge when it starts from a
    rest point on an edge, marked by a negative first vertex)."""
    verts, cum = leg
    k = bisect.bisect_right(cum, d) - 1
    last = len(verts) - 2
    k = 0 if k < 0 else (last if k > last else k)
    if k == 0 and verts[0] < 0:  # a leg from a rest point: its first stretch is on edge0
        a, b, d0 = edge0
        c = cost.item(a, b)
        prog = (d0 + d - cum[0]) / c if c > 0 else 0.0
    else:
        a, b = verts[k], verts[k + 1]
        c = cost.item(a, b)  # the edge (a goal tolerance cuts the last stretch)
        prog = (d - cum[k]) / c if c > 0 else 0.0
    prog = float(prog)
    return int(a), int(b), (1.0 if prog > 1.0 else prog) if prog > 0.0 else 0.0


def _travelling_edges(
    sims: Sequence, nows: list[float], ks: np.ndarray, rs: np.ndarray, deps: np.ndarray
) -> tuple[list[int], list[int], list[float]]:
    """(edge starts, edge ends, progresses) of the travelling robots ``(ks, rs)`` (on a leg
    of positive length, ``depart <= now < arrival``; ``deps`` their departures), robot by
    robot: :func:`robot_edge`'s values.  A robot with one covered-path piece on a leg that
    starts at a vertex (the common case) is located inline, with the operations of
    ``arc_at`` and :func:`_on_leg` in their order; any other through those functions."""
    starts: list[int] = []
    ends: list[int] = []
    progress: list[float] = []
    k_prev = -1
    bisect_right = bisect.bisect_right
    for k, i, dep in zip(ks.tolist(), rs.tolist(), deps.tolist()):
        if k != k_prev:
            k_prev = k
            sim = sims[k]
            t = nows[k]
            legs, arcs_of, item = sim.leg, sim.leg_arcs, sim.graph.cost.item
        arcs = arcs_of[i]
        verts, cum = legs[i]
        if len(arcs) != 1 or verts[0] < 0:
            d = 0.0 if t <= dep else arc_at(arcs, t)
            a, b, pr = _on_leg(legs[i], d, sim.leg_edge0[i], sim.graph.cost)
            starts.append(a)
            ends.append(b)
            progress.append(pr)
            continue
        if t <= dep:
            d = 0.0
        else:  # arc_at of one piece
            t0, t1, s0, s1 = arcs[0]
            if t <= t0:
                d = s0
            elif t <= t1:
                d = s0 + (s1 - s0) * ((t - t0) / (t1 - t0) if t1 > t0 else 1.0)
            else:
                d = s1
        j = bisect_right(cum, d) - 1
        last = len(verts) - 2
        j = 0 if j < 0 else (last if j > last else j)
        a, b = verts[j], verts[j + 1]
        c = item(a, b)
        pr = float((d - cum[j]) / c if c > 0 else 0.0)
        starts.append(a)
        ends.append(b)
        progress.append((1.0 if pr > 1.0 else pr) if pr > 0.0 else 0.0)
    return starts, ends, progress


# ---- the per-step snapshot ------------------------------------------------------------------
class Constants:
    """The per-episode constants the writers read, as (B,) float64 arrays: ``scale``
    (``idleness_scale``), ``inv_scale`` (its inverse) and ``duration`` (made once per
    env, not per step)."""

    __slots__ = ("scale", "inv_scale", "duration")

    def __init__(self, scales: Sequence[float], durations: Sequence[float]) -> None:
        self.scale = np.array([float(x) for x in scales])
        self.inv_scale = np.array([1.0 / float(x) for x in scales])
        self.duration = np.array([float(x) for x in durations])

    @classmethod
    def of_configs(cls, configs: Sequence) -> Constants:
        """The constants of the episodes run with ``configs`` (PatrolConfig): the env layer's
        idleness unit and the world's duration."""
        return cls([c.env.idleness_scale for c in configs], [c.world.duration for c in configs])


class Snapshot:
    """What the writers read at one step of B episodes with n robots on m vertices each (all
    arrays copies, so a row written later from the snapshot has the values of its step).

    ``now`` (B,) time; ``vertex``, ``goal`` (B, n) intp; ``idle`` (B, m) float64, the shared
    idleness ``now - last_visit``; ``beliefs`` (B, n, m) int8 codes; ``alive`` (B, n) bool or
    None when no robot of any episode has failed; ``scale``, ``inv_scale``, ``duration`` (B,)
    the episodes' ``idleness_scale``, its inverse and ``duration``.  Taken with ``motion``:
    ``standing`` (B, n) (not on a leg) and ``edge`` = (starts, ends, progress) (B, n) of
    :func:`robot_edge`; with ``knowledge`` and a simulator that keeps its robots' knowledge
    (:mod:`patrol_env.sim.knowledge`, brought up to now): ``known_idle`` (B, n, m) float64,
    robot i's idleness from its own table, and under ``obs_knowledge="channels"`` also
    ``known_goals`` (B, n, m) float32, robot i's counts of the other robots' goals as it heard
    them, and with ``sight`` ``known_present`` (B, n, m) float32, the other robots it sees
    standing at each vertex (None otherwise); with ``visit_stats``: ``stats`` = (mean
    interval / scale, 1 / (count + 1)) (B, m)."""

    __slots__ = (
        "B",
        "n",
        "m",
        "_now",
        "_vertex",
        "_goal",
        "_idle",
        "_last_visit",
        "beliefs",
        "alive",
        "scale",
        "inv_scale",
        "duration",
        "standing",
        "edge",
        "known_idle",
        "known_goals",
        "known_present",
        "stats",
    )

    @classmethod
    def take(
        cls,
        sims: Sequence,
        consts: Constants,
        *,
        motion: bool = False,
        knowledge: bool = False,
        sight: bool = False,
        visit_stats: bool = False,
        legs: LegTable | None = None,
    ) -> Snapshot:
        """The snapshot of ``sims`` (B simulators of one shape, all keeping their robots'
        knowledge or none) now, with the episodes' :class:`Constants`; ``knowledge``: take
        what each robot knows (an observation's snapshot; ``sight``: also whom it sees);
        ``legs``: a :class:`LegTable` kept by the caller across steps, which locates the
        travelling robots in whole-array operations (the same values as without it)."""
        s = cls()
        B = len(sims)
        first = sims[0]
        s.B, s.n, s.m = B, first.n, first.m
        if B == 1:  # the parallel env's step: plain copies, arrays made when first written
            s._now = first.now
            s._vertex = list(first.vertex)
            s._goal = list(first.goal)
            s._idle, s._last_visit = None, first.last_visit.copy()  # idle made when read
            s.beliefs = first.beliefs[None, :, :].copy()
            failed = first.robot_failures
        else:
            s._now = np.array([sim.now for sim in sims])
            s._vertex = np.array([sim.vertex for sim in sims], dtype=np.intp)
            s._goal = np.array([sim.goal for sim in sims], dtype=np.intp)
            s._idle = s._now[:, None] - np.array([sim.last_visit for sim in sims])
            s.beliefs = np.array([sim.beliefs for sim in sims])
            failed = any(sim.robot_failures for sim in sims)
        s.alive = np.array([sim.alive for sim in sims], dtype=bool) if failed else None
        s.scale, s.inv_scale, s.duration = consts.scale, consts.inv_scale, consts.duration
        s.standing = s.edge = s.known_idle = s.known_goals = s.known_present = s.stats = None
        if motion:
            now = s.now[:, None]
            depart = np.array([sim.depart for sim in sims])
            arrival = np.array([sim.arrival for sim in sims])
            travel = np.array([sim.travel for sim in sims])
            on_leg = (depart <= now) & (now < arrival)
            s.standing = ~on_leg
            starts = ends = s.vertex
            progress = np.zeros((B, s.n))
            ks, rs = np.nonzero(on_leg & (travel > 0))  # robot_edge's travelling robots
            if legs is not None and len(ks) >= max(legs.min_robots, 1):
                legs.refresh(sims)
                a, b, p, slow = legs.locate(sims, s.now, depart, ks, rs)
                for j in slow:
                    k, i = int(ks[j]), int(rs[j])
                    sim = sims[k]
                    d = sim.leg_distance_done(i)
                    a[j], b[j], p[j] = _on_leg(sim.leg[i], d, sim.leg_edge0[i], sim.graph.cost)
                starts, ends = starts.copy(), ends.copy()
                starts[ks, rs], ends[ks, rs], progress[ks, rs] = a, b, p
            elif len(ks):
                starts, ends = starts.copy(), ends.copy()
                a, b, p = _travelling_edges(sims, s.now.tolist(), ks, rs, depart[ks, rs])
                starts[ks, rs], ends[ks, rs], progress[ks, rs] = a, b, p
            s.edge = (starts, ends, progress)
        if knowledge and first.knowledge is not None:
            kns = [sim.knowledge for sim in sims]
            for kn in kns:
                kn.update()
            s.known_idle = s.now[:, None, None] - np.array([kn.last_visit for kn in kns])
            if first.knowledge.intentions:
                s.known_goals = np.array([kn.intention_counts() for kn in kns])
                if sight:
                    s.known_present = np.array([kn.presence_counts() for kn in kns])
        if visit_stats:
            total, count = (np.array(x) for x in zip(*(sim.interval_stats() for sim in sims)))
            s.stats = (
                total / np.maximum(count, 1.0) / s.scale[:, None],
                1.0 / (count + 1.0),
            )
        return s

    @property
    def now(self) -> np.ndarray:
        """(B,) float64 the episodes' time."""
        now = self._now
        if type(now) is float:
            now = self._now = np.array([now])
        return now

    @property
    def idle(self) -> np.ndarray:
        """(B, m) float64 the shared idleness ``now - last_visit``."""
        idle = self._idle
        if idle is None:
            idle = self._idle = np.subtract(self._now, self._last_visit)[None, :]
        return idle

    @property
    def vertex(self) -> np.ndarray:
        """(B, n) intp each robot's vertex (the last it reached)."""
        v = self._vertex
        if type(v) is list:
            v = self._vertex = np.array([v], dtype=np.intp)
        return v

    @property
    def goal(self) -> np.ndarray:
        """(B, n) intp each robot's goal."""
        g = self._goal
        if type(g) is list:
            g = self._goal = np.array([g], dtype=np.intp)
        return g
