"""Metrics of docs/metrics.md: exact reference functions and the incremental trackers.

The reference functions take whole arrays and are what the tests compute by hand against.  The
trackers keep the same quantities up to date as beliefs change and visits happen, so that every
metric is available live at every step at small cost; the tests check tracker == reference.

Belief arrays hold int8 codes (-1 = 0, 0 = 1/2, +1 = 1); ``truth`` is a 0/1 vector over vertices.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# ---------------------------------------------------------------------------------------------
# reference functions


def belief_counts(beliefs: np.ndarray, truth: np.ndarray) -> tuple[int, int, int, int, int]:
    """(tp, tn, fp, fn, u) pooled over all robot-vertex beliefs."""
    b = np.asarray(beliefs)
    t = np.asarray(truth).astype(bool)
    t2 = np.broadcast_to(t, b.shape)
    tp = int(np.count_nonzero((b == 1) & t2))
    fp = int(np.count_nonzero((b == 1) & ~t2))
    tn = int(np.count_nonzero((b == -1) & ~t2))
    fn = int(np.count_nonzero((b == -1) & t2))
    u = int(np.count_nonzero(b == 0))
    return tp, tn, fp, fn, u


def f_score_from_counts(tp: int, tn: int, fp: int, fn: int, u: int) -> float:
    """``F = 2(tp+tn) / (2(tp+tn) + fp + fn + u/2)``."""
    num = 2.0 * (tp + tn)
    den = num + fp + fn + u / 2.0
    return num / den if den > 0 else 0.0


def f_score(beliefs: np.ndarray, truth: np.ndarray) -> float:
    """Pooled F-score over the n*m robot-vertex beliefs."""
    return f_score_from_counts(*belief_counts(beliefs, truth))


def quorum_labels(beliefs: np.ndarray, q: int) -> np.ndarray:
    """Per-vertex team label code: +1 / -1 where >= q robots hold 1 / 0, else 0 (uncertain)."""
    b = np.asarray(beliefs)
    ones = np.count_nonzero(b == 1, axis=0)
    zeros = np.count_nonzero(b == -1, axis=0)
    out = np.zeros(b.shape[1], dtype=np.int8)
    out[zeros >= q] = -1
    out[ones >= q] = 1  # q > n/2 makes the two exclusive; with a small q "1" wins
    return out


def f_score_quorum(beliefs: np.ndarray, truth: np.ndarray, q: int) -> float:
    """F-score over the m quorum labels."""
    return f_score(quorum_labels(beliefs, q)[None, :], truth)


def system_error(beliefs: np.ndarray, truth: np.ndarray) -> float:
    """``E = (1/(n m)) sum_i sum_v |B_i(v) - S*(v)|`` with beliefs in {0, 1/2, 1}."""
    b = (np.asarray(beliefs, dtype=np.float64) + 1.0) / 2.0
    return float(np.mean(np.abs(b - np.asarray(truth, dtype=np.float64)[None, :])))


def robots_in_consensus(beliefs: np.ndarray, truth: np.ndarray) -> int:
    """Number of robots whose whole belief vector equals S*."""
    code = np.where(np.asarray(truth).astype(bool), 1, -1).astype(np.int8)
    return int(np.count_nonzero(np.all(np.asarray(beliefs) == code[None, :], axis=1)))


def positive_consensus(beliefs: np.ndarray, q: int) -> np.ndarray:
    """Boolean per vertex: >= q robots hold belief 1 there."""
    return np.count_nonzero(np.asarray(beliefs) == 1, axis=0) >= q


def laplacian(weights: np.ndarray, normalized: bool = False) -> np.ndarray:
    """``L = D - W`` (or ``I - D^-1/2 W D^-1/2``, rows of isolated robots all zero)."""
    w = np.asarray(weights, dtype=np.float64)
    w = w - np.diag(np.diag(w))
    deg = w.sum(axis=1)
    if not normalized:
        return np.diag(deg) - w
    inv = np.zeros_like(deg)
    nz = deg > 0
    inv[nz] = 1.0 / np.sqrt(deg[nz])
    lap = -(inv[:, None] * w * inv[None, :])
    lap[np.diag_indices_from(lap)] = nz.astype(np.float64)
    return lap


def _connected(w: np.ndarray) -> bool:
    n = w.shape[0]
    seen = {0}
    stack = [0]
    while stack:
        i = stack.pop()
        for j in np.flatnonzero(w[i] > 0):
            if int(j) not in seen:
                seen.add(int(j))
                stack.append(int(j))
    return len(seen) == n


def algebraic_connectivity(
    weights: np.ndarray, normalized: bool = False, connected: bool | None = None
) -> float:
    """Second-smallest Laplacian eigenvalue of the exchange-count network; 0 when disconnected.

    Every robot is a vertex of the network, including one that never exchanged (which makes it
    disconnected).  A team of one robot has connectivity 0.  ``connected`` skips the
    connectivity check when the caller already knows the answer.
    """
    w = np.asarray(weights, dtype=np.float64)
    if connected is None:
        connected = _connected(w)
    if w.shape[0] < 2 or not connected:
        return 0.0
    ev = np.linalg.eigvalsh(laplacian(w, normalized))
    return float(max(0.0, ev[1]))


# ---------------------------------------------------------------------------------------------
# incremental trackers


class BeliefTracker:
    """Keeps F-score counts, system error, consensus and positive-consensus counts up to date.

    Call :meth:`changed` after a robot's belief vector changed (or :meth:`changed_one` after one
    entry changed), with the time; :meth:`retruth` after the ground truth changed.  Team totals
    are kept as plain integers so every read-out is O(1) (the quorum F-score is cached until the
    beliefs change).
    """

    def __init__(
        self, beliefs: np.ndarray, truth: np.ndarray, q: int, t: float, record: bool = False
    ) -> None:
        self.b = beliefs
        self.n, self.m = beliefs.shape
        self.q = q
        self.record = record
        self.series: list[tuple[float, float, int]] = []  # (t, system error, robots in consensus)
        self.f_series: list[tuple[float, float]] = []  # (t, F-score of the beliefs)
        self.e_integral = 0.0
        self.t_last = t
        self.consensus_time: float | None = None
        self.first_positive = np.full(self.m, np.nan)
        #: optional ``listener(t, v, up)`` told of every start (up) / end of positive consensus
        self.listener = None
        self.version = 0
        self.retruth(truth, t)

    # -- bookkeeping -----------------------------------------------------------------------
    def retruth(self, truth: np.ndarray, t: float) -> None:
        """Recount everything for a new ground truth vector."""
        if hasattr(self, "tot"):
            self._integrate(t)
        self.truth = np.asarray(truth, dtype=np.int8).copy()
        self.anomalous = [int(v) for v in np.flatnonzero(self.truth)]
        self.cnt = [[0] * 5 for _ in range(self.n)]  # per robot tp, tn, fp, fn, u
        for i in range(self.n):
            self._recount(i)
        self.tot = [sum(c[k] for c in self.cnt) for k in range(5)]
        self.n_consensus = sum(1 for c in self.cnt if c[2] == 0 and c[3] == 0 and c[4] == 0)
        self.pos = np.count_nonzero(self.b == 1, axis=0).astype(np.int64)
        self.neg = np.count_nonzero(self.b == -1, axis=0).astype(np.int64)
        self.version += 1
        self._after(t)

    def _recount(self, i: int) -> None:
        row = self.b[i]
        ones = int(np.count_nonzero(row == 1))
        zeros = int(np.count_nonzero(row == -1))
        tp = sum(1 for v in self.anomalous if row[v] == 1)
        fn = sum(1 for v in self.anomalous if row[v] == -1)
        c = self.cnt[i]
        c[0], c[1], c[2], c[3], c[4] = tp, zeros - fn, ones - tp, fn, self.m - ones - zeros

    def _integrate(self, t: float) -> None:
        if t > self.t_last:
            self.e_integral += self.system_error * (t - self.t_last)
            self.t_last = t

    def _after(self, t: float) -> None:
        if self.consensus_time is None and self.n_consensus >= self.q:
            self.consensus_time = t
        if self.record:
            self.series.append((t, self.system_error, self.n_consensus))
            self.f_series.append((t, self.f_score))

    def _swap_robot(self, i: int, before: list[int]) -> None:
        c = self.cnt[i]
        tot = self.tot
        for k in range(5):
            tot[k] += c[k] - before[k]
        was = before[2] == 0 and before[3] == 0 and before[4] == 0
        now = c[2] == 0 and c[3] == 0 and c[4] == 0
        self.n_consensus += int(now) - int(was)

    def changed(self, i: int, old: np.ndarray, t: float) -> None:
        """Robot i's belief row changed from ``old`` (a copy) to ``self.b[i]`` at time t."""
        self._integrate(t)
        before = list(self.cnt[i])
        self._recount(i)
        self._swap_robot(i, before)
        new = self.b[i]
        d = (new == 1).astype(np.int64) - (old == 1)
        self.neg += (new == -1).astype(np.int64) - (old == -1)
        self.version += 1
        if d.any():
            self.pos += d
            self._mark_positive(t)
            if self.listener is not None:
                self._tell(t, d)
        self._after(t)

    def changed_one(self, i: int, v: int, old: int, t: float) -> None:
        """Entry (i, v) changed from code ``old`` to ``self.b[i, v]`` at time t."""
        new = int(self.b[i, v])
        if new == old:
            return
        self._integrate(t)
        c = self.cnt[i]
        before = list(c)
        anom = self.truth[v] == 1
        for code, sign in ((old, -1), (new, 1)):
            if code == 0:
                c[4] += sign
            elif code == 1:
                c[0 if anom else 2] += sign
            else:
                c[3 if anom else 1] += sign
        self._swap_robot(i, before)
        self.version += 1
        if old == -1:
            self.neg[v] -= 1
        elif new == -1:
            self.neg[v] += 1
        if old == 1 or new == 1:
            self.pos[v] += 1 if new == 1 else -1
            self._mark_positive(t)
            if self.listener is not None and self.pos[v] == (self.q if new == 1 else self.q - 1):
                self.listener(t, v, new == 1)
        self._after(t)

    def _tell(self, t: float, d: np.ndarray) -> None:
        """Tell the listener which vertices crossed the quorum after ``pos += d``."""
        was = (self.pos - d) >= self.q
        now = self.pos >= self.q
        for v in np.flatnonzero(was != now):
            self.listener(t, int(v), bool(now[v]))

    def _mark_positive(self, t: float) -> None:
        hit = np.flatnonzero((self.pos >= self.q) & np.isnan(self.first_positive))
        if hit.size:
            self.first_positive[hit] = t

    # -- read-outs -------------------------------------------------------------------------
    def totals(self) -> tuple[int, int, int, int, int]:
        t = self.tot
        return t[0], t[1], t[2], t[3], t[4]

    @property
    def f_score(self) -> float:
        return f_score_from_counts(*self.tot)

    @property
    def system_error(self) -> float:
        t = self.tot
        return (t[2] + t[3] + 0.5 * t[4]) / (self.n * self.m)

    @property
    def robots_in_consensus(self) -> int:
        return self.n_consensus

    def f_score_quorum(self) -> float:
        """Quorum-level F-score from the per-vertex counts (cached until beliefs change)."""
        cache = getattr(self, "_fq", None)
        if cache is not None and cache[0] == self.version:
            return cache[1]
        labels = np.zeros(self.m, dtype=np.int8)
        labels[self.neg >= self.q] = -1
        labels[self.pos >= self.q] = 1
        val = f_score(labels[None, :], self.truth)
        self._fq = (self.version, val)
        return val

    def tp_consensus(self) -> int:
        """Anomalous vertices with positive consensus now."""
        return int(sum(1 for v in self.anomalous if self.pos[v] >= self.q))

    def fp_consensus(self) -> int:
        """Non-anomalous vertices with positive consensus now."""
        cache = getattr(self, "_fp", None)
        if cache is not None and cache[0] == self.version:
            return cache[1]
        val = int(np.count_nonzero((self.pos >= self.q) & (self.truth == 0)))
        self._fp = (self.version, val)
        return val

    def time_avg_error(self, t: float) -> float:
        """Time average of E over [0, t] (read-only: querying never changes the integral)."""
        if t <= 0:
            return self.system_error
        extra = self.system_error * (t - self.t_last) if t > self.t_last else 0.0
        return (self.e_integral + extra) / t


def summarize_intervals(
    sums: list[float],
    counts: list[int],
    worst: float,
    pooled_sum: float,
    pooled_sq: float,
    n_intervals: int,
) -> dict[str, float | int | None]:
    """Idleness figures from per-vertex interval sums and counts (patrolling_sim convention)."""
    means = [s / c for s, c in zip(sums, counts) if c > 0]
    missing = sum(1 for c in counts if c == 0)
    pooled_mean = pooled_sum / n_intervals if n_intervals else None
    pooled_std = (
        math.sqrt(max(0.0, pooled_sq / n_intervals - pooled_mean**2)) if n_intervals else None
    )
    return {
        "avg_idleness": (sum(means) / len(means)) if means else None,
        "worst_idleness": worst if n_intervals else None,
        "pooled_idleness_mean": pooled_mean,
        "pooled_idleness_std": pooled_std,
        "vertices_not_revisited": missing,
        "n_intervals": n_intervals,
    }


# ---------------------------------------------------------------------------------------------
# the 2014 reference monitor: its idleness figures and its convergence rule


def monitor_2014_idleness(visits, n_vertices: int) -> dict[str, Any]:
    """The idleness figures of the 2014 reference monitor (patrolling_sim 5eb6f95,
    ``src/monitor.cpp``; docs/metrics.md, "The 2014 monitor") from ``(t, v)`` goal arrivals in
    time order, the time origin being the start of the patrol.

    Per vertex the mean of its visit-to-visit intervals (the first visit opens the series and
    is not an interval); ``avg`` is the mean of those means over *all* vertices (a vertex
    without an interval counts 0), ``median`` their median, ``worst_avg`` the largest;
    ``worst`` is the largest idleness found at any visit, the first visits' time since the
    start included (the monitor compares every ``current_idleness`` with it).
    """
    return MonitorCycles(n_vertices, min_cycles=None).feed(visits).figures()


class MonitorCycles:
    """The 2014 reference monitor as a tracker: feed it goal arrivals ``visit(t, v)`` in time
    order (not the start placements at t = 0: the reference reports only goals reached).

    A *block* is written whenever a patrol cycle completes, i.e. the minimum over vertices of
    the number of intervals (visits minus one) rises to the next integer; the block holds the
    figures of :func:`monitor_2014_idleness` at that visit.  The run has *converged* at the
    first block with ``cycle >= min_cycles`` whose average differs from the previous block's by
    at most ``tolerance`` times its own average.  With ``truncate`` (the default) the
    difference is truncated to whole seconds first, as the reference's ``abs()`` of an int
    does (``abs(previous_avg_graph_idl - avg_graph_idl)``, ``monitor.cpp``): the recorded 2014
    runs stop where only the truncated rule allows it (docs/metrics.md).  ``min_cycles=None``
    never converges (the figures alone).
    """

    def __init__(
        self,
        n_vertices: int,
        min_cycles: int | None = 10,
        tolerance: float = 0.025,
        truncate: bool = True,
    ) -> None:
        self.m = int(n_vertices)
        self.min_cycles = min_cycles
        self.tolerance = float(tolerance)
        self.truncate = bool(truncate)
        self.intervals = [-1] * self.m  # the monitor's number_of_visits: -1 before the first
        self.last = [0.0] * self.m
        self.sums = [0.0] * self.m
        self.worst = 0.0
        self.time = 0.0
        self.cycles = 0
        self.blocks: list[dict[str, Any]] = []
        self.converged_at: dict[str, Any] | None = None

    @property
    def converged(self) -> bool:
        return self.converged_at is not None

    def feed(self, visits) -> MonitorCycles:
        """:meth:`visit` for every ``(t, v)`` of ``visits``; returns self."""
        for t, v in visits:
            self.visit(t, v)
        return self

    def visit(self, t: float, v: int) -> dict[str, Any] | None:
        """Vertex v reached at time t; the block written at this visit, or None."""
        if t < self.time:
            raise ValueError(f"visit at t={t!r} before the previous one at t={self.time!r}")
        self.time = float(t)
        idle = t - self.last[v]
        if idle > self.worst:
            self.worst = idle
        self.intervals[v] += 1
        if self.intervals[v] > 0:
            self.sums[v] += idle
        self.last[v] = t
        if self.intervals[v] - 1 != self.cycles or min(self.intervals) <= self.cycles:
            return None
        self.cycles += 1
        block = {"cycle": self.cycles, **self.figures()}
        prev = self.blocks[-1]["avg"] if self.blocks else None
        self.blocks.append(block)
        if (
            self.converged_at is None
            and self.min_cycles is not None
            and prev is not None
            and self.cycles >= self.min_cycles
        ):
            diff = abs(prev - block["avg"])
            if self.truncate:
                diff = float(math.trunc(diff))
            if diff <= self.tolerance * block["avg"]:
                self.converged_at = block
        return block

    def figures(self) -> dict[str, Any]:
        """The monitor's figures now: per-vertex means and their avg, median, worst_avg, std;
        worst (largest single idleness), the time of the last visit."""
        means = [s / c if c > 0 else 0.0 for s, c in zip(self.sums, self.intervals)]
        return {
            "time": self.time,
            "vertex_means": means,
            "avg": float(np.mean(means)) if means else 0.0,
            "median": float(np.median(means)) if means else 0.0,
            "worst_avg": max(means, default=0.0),
            "std": float(np.std(means)) if means else 0.0,
            "worst": self.worst,
        }
