"""The observation layouts and their writers: the flat row's blocks (:data:`FLAT_FIELDS`,
:class:`FlatLayout`, :func:`write_flat`) and the graph observation's node columns
(:data:`NODE_FIELDS`, :func:`write_nodes`), each column one :class:`Field` entry with its
bounds and its writer, and the rules they share (written once, below)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from patrol_env.encode.snapshot import Snapshot

#: the version of the observation layouts below (the flat row's blocks and the graph
#: observation's node columns): a saved model records it and is refused by another version
LAYOUT_VERSION = 1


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
def row_base(B: int, n: int, row: int, start: int) -> np.ndarray:
    """(B, n) flat offsets ``(b * n + r) * row + start`` (read-only, shared)."""
    base = np.arange(B * n, dtype=np.intp).reshape(B, n) * row + start
    base.flags.writeable = False
    return base


def flat_view(out: np.ndarray, what: str) -> np.ndarray:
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
        idx = idx + row_base(B, 1, m, 0)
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
    flat = flat_view(out, "write_flat")
    B, n, size = out.shape
    for f in FLAT_FIELDS:
        sl = layout.slices[f.name]
        f.write(Block(out[:, :, sl], flat, row_base(B, n, size, sl.start), 1), snap)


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
    flat = flat_view(nodes, "write_nodes")
    B, n, V, F = nodes.shape
    for c, f in enumerate(node_fields(F > len(NODE_FIELDS))):
        f.write(Block(nodes[:, :, :, c], flat, row_base(B, n, V * F, c), F), snap)


def patch_graph_intentions(obs: dict[str, np.ndarray], moves, own: int) -> None:
    """Update the intention column of ``obs["nodes"]`` in place with goals chosen earlier at
    this instant (``moves``: (robot, old goal, new goal)); robot ``own`` does not count itself."""
    nodes = obs["nodes"]
    for r, old, new in moves:
        if r != own:
            nodes[old, INTENTION_COL] -= 1.0
            nodes[new, INTENTION_COL] += 1.0
