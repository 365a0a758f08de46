"""The observation encoder: one description of every observation layout and one writer.

Three arrays are made from the simulator's state at a step: the flat observation (one row per
robot, ``obs_mode="flat"``), the graph observation's node features (``obs_mode="graph"``) and
the centralised state (``env.state()``).  This module holds

* the layouts: :data:`FLAT_FIELDS` (the flat row's blocks, in order, each with its bounds and
  its writer), :data:`NODE_FIELDS` (the graph observation's node columns, likewise; their names
  are :data:`NODE_FEATURES` and :data:`VISIT_STAT_FEATURES`) and :class:`StateLayout`;
* :class:`Snapshot`: what the writers read, taken from B simulators of one shape (n robots,
  m vertices) at once, as arrays with a leading B;
* the writers :func:`write_flat`, :func:`write_nodes` and :func:`write_state`, which fill
  preallocated ``[B, n, ...]`` arrays (padded to V vertices) in a fixed number of whole-array
  numpy operations.

The parallel env (:mod:`patrol_env.env`) is B = 1 of these writers, the batched env
(:mod:`patrol_env.batch`) B episodes at once, the graph observation (:mod:`patrol_env.graph_obs`)
B = 1 of :func:`write_nodes`.  Every rule of the observations is written here once:

* a failed robot (``failures``, ``failure_rate``) reads like an absent one: it counts in no
  intention or position count (:func:`_counts` with ``Snapshot.alive``), its own row counts the
  working robots, and its state block is all zeros;
* a robot's own intention and position are not in its counts (:func:`_minus_own`);
* robots standing at a vertex are those not on a leg (``Snapshot.standing``);
* the honest observation (``obs_knowledge="channels"``): each robot's idleness, intention
  counts and (graph) robots present from what it knows (``Snapshot.known_idle``,
  ``known_goals``, ``known_present``, taken from the simulator's
  :mod:`~patrol_env.sim.knowledge`): a failed robot is then counted at the last goal heard
  from it, and a robot only where it is seen; ``obs_idleness="known"``: the idleness column
  alone from each robot's own table;
* the visit statistics (``obs_visit_stats``) from the broadcast visits.

:data:`LAYOUT_VERSION` names the flat and graph layouts; a saved model records it
(``agents.model_files``), so a model made for another layout is refused when loaded.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

#: the version of the observation layouts below (the flat row's blocks and the graph
#: observation's node columns): a saved model records it and is refused by another version
LAYOUT_VERSION = 1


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
        """The constants of the episodes run with ``configs`` (PatrolConfig)."""
        return cls([c.idleness_scale for c in configs], [c.duration for c in configs])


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
        "idle",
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
    ) -> Snapshot:
        """The snapshot of ``sims`` (B simulators of one shape, all keeping their robots'
        knowledge or none) now, with the episodes' :class:`Constants`; ``knowledge``: take
        what each robot knows (an observation's snapshot; ``sight``: also whom it sees)."""
        s = cls()
        B = len(sims)
        first = sims[0]
        s.B, s.n, s.m = B, first.n, first.m
        if B == 1:  # the parallel env's step: plain copies, arrays made when first written
            s._now = first.now
            s._vertex = list(first.vertex)
            s._goal = list(first.goal)
            s.idle = np.subtract(first.now, first.last_visit)[None, :]
            s.beliefs = first.beliefs[None, :, :].copy()
            failed = first.robot_failures
        else:
            s._now = np.array([sim.now for sim in sims])
            s._vertex = np.array([sim.vertex for sim in sims], dtype=np.intp)
            s._goal = np.array([sim.goal for sim in sims], dtype=np.intp)
            s.idle = s._now[:, None] - np.array([sim.last_visit for sim in sims])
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
            if len(ks):
                starts, ends = starts.copy(), ends.copy()
                edges = []
                for k, i in zip(ks.tolist(), rs.tolist()):
                    sim = sims[k]
                    d = sim.leg_distance_done(i)
                    edges.append(_on_leg(sim.leg[i], d, sim.leg_edge0[i], sim.graph.cost))
                a, b, p = zip(*edges)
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


class Block:
    """One field's entries in every robot row of a C-contiguous output array: ``view``
    (B, n, width) for whole-block writes, and :meth:`put` / :meth:`add` at one vertex per
    robot row through flat indices (``base`` (B, n): each row's flat offset of the field's
    first entry; ``step``: the flat distance of two vertices)."""

    __slots__ = ("view", "flat", "base", "step")

    def __init__(self, view: np.ndarray, flat: np.ndarray, base: np.ndarray, step: int) -> None:
        self.view, self.flat, self.base, self.step = view, flat, base, step

    def put(self, idx: np.ndarray, value) -> None:
        """Set entry ``idx[b, r]`` of every row (b, r) to ``value``."""
        self.flat[self.base + idx * self.step if self.step != 1 else self.base + idx] = value

    def add(self, idx: np.ndarray, value) -> None:
        """Add ``value`` to entry ``idx[b, r]`` of every row (b, r) (one entry per row)."""
        at = self.base + idx * self.step if self.step != 1 else self.base + idx
        self.flat[at] += value


@functools.lru_cache(maxsize=256)
def _row_base(B: int, n: int, row: int, start: int) -> np.ndarray:
    """(B, n) flat offsets ``(b * n + r) * row + start`` (read-only, shared)."""
    base = np.arange(B * n, dtype=np.intp).reshape(B, n) * row + start
    base.flags.writeable = False
    return base


def _flat_of(out: np.ndarray, what: str) -> np.ndarray:
    if not out.flags.c_contiguous:
        raise ValueError(
            f"{what}: the output array must be C-contiguous (got strides {out.strides})"
        )
    return out.reshape(-1)


# ---- the rules, each once -------------------------------------------------------------------
def _counts(snap: Snapshot, where: str, who: np.ndarray | None) -> np.ndarray:
    """(B, m) float32: per episode and vertex, the robots of ``who`` (None: every robot)
    whose ``where`` ("vertex" or "goal") is that vertex."""
    B, m = snap.B, snap.m
    idx = getattr(snap, where)
    if B > 1:
        idx = idx + _row_base(B, 1, m, 0)
    idx = idx.ravel() if who is None else idx[who]
    return np.bincount(idx, minlength=B * m).reshape(B, m).astype(np.float32)


def _minus_own(block: Block, snap: Snapshot, where: str, who: np.ndarray | None) -> None:
    """Take each robot's own ``where`` out of its row's counts (only where it is counted)."""
    block.add(getattr(snap, where), -1.0 if who is None else -who.astype(np.float32))


def _others(block: Block, snap: Snapshot, where: str, who: np.ndarray | None) -> None:
    """Per robot row, the OTHER robots of ``who`` whose ``where`` is each vertex."""
    block.view[:, :, : snap.m] = _counts(snap, where, who)[:, None, :]
    _minus_own(block, snap, where, who)


def _one_hot(block: Block, snap: Snapshot, where: str) -> None:
    block.view[...] = 0.0
    block.put(getattr(snap, where), 1.0)


def _standing(snap: Snapshot) -> np.ndarray:
    """(B, n) the robots standing at their vertex that count (a failed robot does not)."""
    if snap.standing is None:
        raise ValueError("Snapshot.take(..., motion=True) is needed for the position counts")
    return snap.standing if snap.alive is None else snap.standing & snap.alive


# ---- the flat observation -------------------------------------------------------------------
@dataclass(frozen=True)
class Field:
    """One block of the flat row or one column of the graph nodes: its name, its width
    (``"V"``: one entry per vertex, else 1), its bounds (``high=None``: n - 1, the number of
    OTHER robots, in the parallel env's space; unbounded where n varies) and its writer
    ``write(block, snap)`` (block: (B, n, width) for the flat row, (B, n, V) for a node
    column)."""

    name: str
    per_vertex: bool
    low: float
    high: float | None
    write: Callable[[np.ndarray, Snapshot], None]
    doc: str = ""


def _flat_idleness(block: Block, snap: Snapshot) -> None:
    if snap.known_idle is not None:  # the honest observation: each robot's own table
        block.view[:, :, : snap.m] = snap.known_idle * snap.inv_scale[:, None, None]
        return
    block.view[:, :, : snap.m] = (snap.idle * snap.inv_scale[:, None])[:, None, :]


def _beliefs(block: Block, snap: Snapshot) -> None:
    block.view[:, :, : snap.m] = snap.beliefs


def _intentions(block: Block, snap: Snapshot) -> None:
    """The other robots' goals at each vertex: as each robot heard them (the honest
    observation: a silent robot at its last goal heard), else the team's working robots."""
    if snap.known_goals is not None:
        block.view[:, :, : snap.m] = snap.known_goals
    else:
        _others(block, snap, "goal", snap.alive)


def _present(block: Block, snap: Snapshot) -> None:
    """The other robots standing at each vertex: those each robot sees (the honest
    observation), else the team's working robots."""
    if snap.known_present is not None:
        block.view[:, :, : snap.m] = snap.known_present
    elif snap.known_goals is not None:
        raise ValueError("Snapshot.take(..., sight=True) is needed for the honest position counts")
    else:
        _others(block, snap, "vertex", _standing(snap))


def _flat_time(block: Block, snap: Snapshot) -> None:
    block.view[:, :, 0] = (snap.now / snap.duration)[:, None]


#: the flat row, in order: ``observation`` of ``obs_mode="flat"`` (5V + 1 entries)
FLAT_FIELDS = (
    Field("vertex", True, 0.0, 1.0, lambda b, s: _one_hot(b, s, "vertex"), "one-hot"),
    Field("goal", True, 0.0, 1.0, lambda b, s: _one_hot(b, s, "goal"), "one-hot"),
    Field("idleness", True, 0.0, math.inf, _flat_idleness, "t - last_visit / scale"),
    Field("beliefs", True, -1.0, 1.0, _beliefs, "own belief codes"),
    Field("intentions", True, 0.0, None, _intentions, "others"),
    Field("time", False, 0.0, 1.0, _flat_time, "t / duration"),
)


class FlatLayout:
    """The flat row of V-vertex padding as named slices: ``layout.vertex``, ``.goal``,
    ``.idleness``, ``.beliefs``, ``.intentions`` (slices of V entries) and ``.time`` (a
    slice of one entry); ``layout.size`` = 5V + 1 (see :data:`FLAT_FIELDS`)."""

    version = LAYOUT_VERSION

    def __init__(self, V: int) -> None:
        self.V = int(V)
        self.slices: dict[str, slice] = {}
        at = 0
        for f in FLAT_FIELDS:
            width = self.V if f.per_vertex else 1
            self.slices[f.name] = slice(at, at + width)
            at += width
        self.size = at

    def __getattr__(self, name: str) -> slice:
        try:
            return self.__dict__["slices"][name]
        except KeyError:
            raise AttributeError(name) from None

    def bounds(self, n_robots: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 of one row; counts of other robots bounded by n - 1 with
        ``n_robots``, unbounded without."""
        low = np.zeros(self.size, dtype=np.float32)
        high = np.zeros(self.size, dtype=np.float32)
        for f in FLAT_FIELDS:
            sl = self.slices[f.name]
            low[sl] = f.low
            high[sl] = (
                f.high
                if f.high is not None
                else (n_robots - 1 if n_robots is not None else math.inf)
            )
        return low, high

    def patch_intentions(self, vec: np.ndarray, moves, own: int) -> None:
        """Update the intention block of one row ``vec`` in place with goals chosen earlier at
        this instant (``moves``: (robot, old goal, new goal)); robot ``own`` does not count
        itself."""
        col = self.slices["intentions"].start
        for r, old, new in moves:
            if r != own:
                vec[col + old] -= 1.0
                vec[col + new] += 1.0


@functools.lru_cache(maxsize=64)
def flat_layout(V: int) -> FlatLayout:
    """The (shared, read-only) :class:`FlatLayout` of V vertices."""
    return FlatLayout(V)


def write_flat(out: np.ndarray, layout: FlatLayout, snap: Snapshot) -> None:
    """Fill ``out`` (B, n, layout.size) float32 with every robot's flat row; entries of the
    padding vertices (m..V-1) outside the one-hot blocks are left as they are (zero them
    once)."""
    flat = _flat_of(out, "write_flat")
    B, n, size = out.shape
    for f in FLAT_FIELDS:
        sl = layout.slices[f.name]
        f.write(Block(out[:, :, sl], flat, _row_base(B, n, size, sl.start), 1), snap)


# ---- the graph observation's node columns ---------------------------------------------------
def _node_idleness(col: Block, snap: Snapshot) -> None:
    m = snap.m
    if snap.known_idle is not None:  # each robot's own table (obs_knowledge, obs_idleness)
        col.view[:, :, :m] = snap.known_idle / snap.scale[:, None, None]
    else:
        col.view[:, :, :m] = (snap.idle / snap.scale[:, None])[:, None, :]


def _stat(j: int):
    def write(col: Block, snap: Snapshot) -> None:
        col.view[:, :, : snap.m] = snap.stats[j][:, None, :]

    return write


#: the graph observation's node columns, in order (``nodes`` (V, F))
NODE_FIELDS = (
    Field("idleness", True, 0.0, math.inf, _node_idleness, "t - last_visit / scale"),
    Field("belief", True, -1.0, 1.0, _beliefs, "own belief code"),
    Field(
        "robots_present",
        True,
        0.0,
        math.inf,
        _present,
        "other robots standing there",
    ),
    Field("intentions", True, 0.0, math.inf, _intentions, "others"),
    Field("own_vertex", True, 0.0, 1.0, lambda c, s: _one_hot(c, s, "vertex"), "one-hot"),
    Field("own_goal", True, 0.0, 1.0, lambda c, s: _one_hot(c, s, "goal"), "one-hot"),
)
#: the two further columns of ``obs_visit_stats=True`` (after NODE_FIELDS)
VISIT_STAT_FIELDS = (
    Field("mean_interval", True, 0.0, math.inf, _stat(0), "mean revisit interval / scale"),
    Field("interval_weight", True, 0.0, 1.0, _stat(1), "1 / (completed intervals + 1)"),
)
NODE_FEATURES = tuple(f.name for f in NODE_FIELDS)
VISIT_STAT_FEATURES = tuple(f.name for f in VISIT_STAT_FIELDS)
#: column of the intention counts in ``nodes`` (the decision view patches it within an instant)
INTENTION_COL = NODE_FEATURES.index("intentions")


def node_fields(visit_stats: bool) -> tuple[Field, ...]:
    """The node columns with or without the ``obs_visit_stats`` ones."""
    return NODE_FIELDS + (VISIT_STAT_FIELDS if visit_stats else ())


def node_bounds(V: int, visit_stats: bool) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) (V, F) float32 of ``nodes`` (robot counts unbounded: one space for every
    team size)."""
    fields = node_fields(visit_stats)
    low = np.zeros((V, len(fields)), dtype=np.float32)
    high = np.zeros((V, len(fields)), dtype=np.float32)
    for c, f in enumerate(fields):
        low[:, c] = f.low
        high[:, c] = math.inf if f.high is None else f.high
    return low, high


def write_nodes(nodes: np.ndarray, snap: Snapshot) -> None:
    """Fill ``nodes`` (B, n, V, F) float32 (F columns of :func:`node_fields`); the padding
    rows (m..V-1) are left as they are (zero them once)."""
    flat = _flat_of(nodes, "write_nodes")
    B, n, V, F = nodes.shape
    for c, f in enumerate(node_fields(F > len(NODE_FIELDS))):
        f.write(Block(nodes[:, :, :, c], flat, _row_base(B, n, V * F, c), F), snap)


def patch_graph_intentions(obs: dict[str, np.ndarray], moves, own: int) -> None:
    """Update the intention column of ``obs["nodes"]`` in place with goals chosen earlier at
    this instant (``moves``: (robot, old goal, new goal)); robot ``own`` does not count itself."""
    nodes = obs["nodes"]
    for r, old, new in moves:
        if r != own:
            nodes[old, INTENTION_COL] -= 1.0
            nodes[new, INTENTION_COL] += 1.0


# ---- the centralised state ------------------------------------------------------------------
class StateLayout:
    """The state vector of V-vertex, N-robot padding (:mod:`patrol_env.state`): ``idleness``
    (a slice of V), per robot a block of ``block`` = 4V + 1 entries from ``robots`` on, with
    the offsets ``edge_start``, ``edge_end`` (slices of V), ``progress`` (an index), ``goal``
    and ``beliefs`` (slices of V), and ``time`` (the last entry); ``size``."""

    def __init__(self, V: int, N: int) -> None:
        self.V, self.N = int(V), int(N)
        V = self.V
        self.idleness = slice(0, V)
        self.robots = V
        self.block = 4 * V + 1
        self.edge_start = slice(0, V)
        self.edge_end = slice(V, 2 * V)
        self.progress = 2 * V
        self.goal = slice(2 * V + 1, 3 * V + 1)
        self.beliefs = slice(3 * V + 1, 4 * V + 1)
        self.size = V + self.N * self.block + 1
        self.time = self.size - 1

    def bounds(self, idleness_high: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 of the state (the idleness bounded by ``idleness_high``)."""
        low = np.zeros(self.size, dtype=np.float32)
        high = np.ones(self.size, dtype=np.float32)
        high[self.idleness] = idleness_high
        self.robot_blocks(low)[:, self.beliefs] = -1.0
        return low, high

    def robot_blocks(self, state: np.ndarray) -> np.ndarray:
        """The (..., N, 4V + 1) view of the robot blocks of ``state`` (..., size)."""
        part = state[..., self.robots : self.robots + self.N * self.block]
        return part.reshape(*state.shape[:-1], self.N, self.block)


def write_state(out: np.ndarray, layout: StateLayout, snap: Snapshot) -> None:
    """Fill ``out`` (B, layout.size) float32, C-contiguous, with the state (needs
    ``motion``); the blocks of padding robots and the entries of padding vertices are left as
    they are (zero them once); a failed robot's block is all zeros."""
    flat = _flat_of(out, "write_state")
    m, n, V, B = snap.m, snap.n, layout.V, snap.B
    out[:, :m] = np.minimum(snap.idle, snap.duration[:, None]) / snap.scale[:, None]
    rb = layout.robot_blocks(out)[:, :n]
    rb[:, :, : layout.beliefs.start] = 0.0  # the edge and goal one-hots and the progress
    base = _row_base(B, 1, layout.size, layout.robots)
    base = base + _row_base(1, n, layout.block, 0)  # (B, n): each robot block's offset
    starts, ends, progress = snap.edge
    flat[base + starts] = 1.0
    flat[base + (V + ends)] = 1.0
    rb[:, :, layout.progress] = progress
    flat[base + (layout.goal.start + snap.goal)] = 1.0
    rb[:, :, layout.beliefs.start : layout.beliefs.start + m] = snap.beliefs
    if snap.alive is not None:
        rb[~snap.alive] = 0.0
    out[:, layout.time] = snap.now / snap.duration


def state_space(m: int, n: int, duration: float, idleness_scale: float) -> spaces.Box:
    """The parallel env's state Box (finite bounds: the idleness at most
    ``duration / idleness_scale``)."""
    low, high = StateLayout(m, n).bounds(duration / idleness_scale)
    return spaces.Box(low, high, dtype=np.float32)


def build_state(sim, duration: float, idleness_scale: float) -> np.ndarray:
    """The state vector of ``sim`` now (B = 1 of :func:`write_state`, a fresh array)."""
    layout = StateLayout(sim.m, sim.n)
    out = np.zeros((1, layout.size), dtype=np.float32)
    consts = Constants([idleness_scale], [duration])
    write_state(out, layout, Snapshot.take([sim], consts, motion=True))
    return out[0]
