"""The centralised state's layout and writer (``env.state()``, the batched env's ``state``;
the layout is described in :mod:`patrol_env.state`)."""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from patrol_env.encode.layout import flat_view, row_base
from patrol_env.encode.snapshot import Constants, Snapshot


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
    flat = flat_view(out, "write_state")
    m, n, V, B = snap.m, snap.n, layout.V, snap.B
    out[:, :m] = np.minimum(snap.idle, snap.duration[:, None]) / snap.scale[:, None]
    rb = layout.robot_blocks(out)[:, :n]
    rb[:, :, : layout.beliefs.start] = 0.0  # the edge and goal one-hots and the progress
    base = row_base(B, 1, layout.size, layout.robots)
    base = base + row_base(1, n, layout.block, 0)  # (B, n): each robot block's offset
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
