"""Ternary beliefs, their fusion, and the noisy binary sensor (docs/model.md, Perception).

Beliefs are stored as int8 *codes*: ``-1`` = belief 0 (no anomaly), ``0`` = belief 1/2
(uncertain), ``+1`` = belief 1 (anomaly).  Fusion ``x (.) y`` is ``clip(x + y, -1, 1)`` on codes:
equal values stay, 1/2 with x gives x, 0 with 1 gives 1/2.  It is symmetric and commutative.

``fusion="fork"`` is the study authors' ``three_val_pairwise_comp`` (Morphdust/patrolling_sim
``src/PatrolAgent.cpp:1087-1107``), called by the initiating robot as ``(own, other)``: where
the two differ and both are decided, own becomes 1/2 and is then replaced by 1 if either *still*
is 1 (only the other can be), else by 0; so the other's decided value wins and own's value
stays only where the other holds 1/2: ``fuse_fork(own, other) = other if other != 1/2 else
own``.  Not symmetric: 0 with 1 gives 1 when the initiator holds 0, and 0 when it holds 1.
"""

from __future__ import annotations

import numpy as np

BELIEF_ZERO = -1
BELIEF_UNCERTAIN = 0
BELIEF_ONE = 1
CODES = (BELIEF_ZERO, BELIEF_UNCERTAIN, BELIEF_ONE)


def fuse(x: int, y: int) -> int:
    """Fuse two belief codes: ``clip(x + y, -1, 1)``."""
    s = x + y
    return 1 if s > 1 else (-1 if s < -1 else s)


def fuse_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Element-wise fusion of two int8 code vectors (a new int8 array)."""
    out = a + b  # int8 + int8 in [-2, 2]: no overflow
    np.clip(out, -1, 1, out=out)
    return out


def fuse_fork(own: int, other: int) -> int:
    """The fork's fusion of one entry, initiator's code ``own`` with the other's ``other``."""
    return other if other != 0 else own


def fuse_vectors_fork(own: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Element-wise :func:`fuse_fork` (a new int8 array)."""
    return np.where(other != 0, other, own).astype(np.int8)


def code_to_value(codes: np.ndarray) -> np.ndarray:
    """Belief values in {0, 0.5, 1} from codes."""
    return (np.asarray(codes, dtype=np.float64) + 1.0) / 2.0


def value_to_code(values: np.ndarray) -> np.ndarray:
    """Codes from belief values in {0, 0.5, 1}."""
    return np.rint(np.asarray(values, dtype=np.float64) * 2.0 - 1.0).astype(np.int8)


def effective_flip(p_vertex: float, p_robot: float) -> float:
    """Flip probability of two independent flips: ``p_w + p_r - 2 p_w p_r``."""
    return p_vertex + p_robot - 2.0 * p_vertex * p_robot


#: the fork's params/anomaly/graph_weightings.txt (Morphdust/patrolling_sim d643153): a flip of
#: 0.05 for every vertex except these (vertex id -> weight; the file lists 200 vertices)
FORK_NOISIER_VERTICES = {16: 0.2, 36: 0.4}
FORK_DEFAULT_WEIGHT = 0.05


def fork_vertex_noise(n_vertices: int) -> tuple[float, ...]:
    """The fork's per-vertex flip weights for a map of ``n_vertices`` vertices (the agents read
    the file's first ``dimension`` lines), for ``PatrolConfig.vertex_noise``; with
    ``robot_noise=(0.05,) * n`` and ``noise=0`` it reproduces the fork's weight files."""
    return tuple(FORK_NOISIER_VERTICES.get(v, FORK_DEFAULT_WEIGHT) for v in range(n_vertices))


def flip_table(noise: float, robot_noise, vertex_noise) -> list:
    """Flip probability per robot (a list of floats), or per robot and vertex (a list of
    lists) when ``vertex_noise`` is given: three independent flips, the sensor's ``noise`` p,
    the vertex's w_v and the robot's p_r, combine as ``effective_flip(effective_flip(p, w_v),
    p_r)`` (the fork's ``truth ^ vertex flip ^ robot flip``, with p as one more flip)."""
    if vertex_noise is None:
        return [effective_flip(noise, r) for r in robot_noise]
    pv = [effective_flip(noise, w) for w in vertex_noise]
    return [[effective_flip(p, r) for p in pv] for r in robot_noise]


class Sensor:
    """Noisy binary reading: ``S*(v)`` flipped with the robot's (and vertex's) flip probability.

    ``flip`` is :func:`flip_table`'s result.  Uniform draws come from the episode generator in
    blocks (a block of 1024 values is drawn when the previous one is used up), and only readings
    with a positive flip probability draw, so the stream of readings is a pure function of the
    seed.
    """

    BLOCK = 1024

    def __init__(self, flip: list, rng: np.random.Generator) -> None:
        self.flip = list(flip)
        self.per_vertex = bool(self.flip) and isinstance(self.flip[0], list)
        self.rng = rng
        self._buf = rng.random(self.BLOCK).tolist()
        self._k = 0

    def read(self, robot: int, truth: int, vertex: int = 0) -> int:
        """One reading (0 or 1) by ``robot`` of ``vertex`` whose ground truth is ``truth``."""
        p = self.flip[robot][vertex] if self.per_vertex else self.flip[robot]
        if p <= 0.0:
            return truth
        if self._k >= self.BLOCK:
            self._buf = self.rng.random(self.BLOCK).tolist()
            self._k = 0
        u = self._buf[self._k]
        self._k += 1
        return 1 - truth if u < p else truth
