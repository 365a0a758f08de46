"""An independent computation of the live team metrics (docs/metrics.md) from an episode's logs.

Nothing here imports the simulator's metric code: every metric is recomputed from its
definition out of what the episode records, so that ``tests/test_live_metrics.py`` checks the
live values in the infos for correctness, not only for consistency with ``env.metrics()``.

* the **visit log** ``[(t, robot, vertex)]`` (the start vertices' visits at t = 0 first) gives
  the idleness figures;
* the **belief log**, the robots' belief codes (-1 = 0, 0 = 1/2, +1 = 1; n x m) recorded by
  the test at each step, with the ground truth, gives the belief figures; with a noiseless
  sensor the beliefs are also replayed event by event from the visit and contact logs
  (:func:`replay`), which gives the first times (consensus, detection);
* the **contact log** ``[(t, i, j)]`` of belief exchanges gives the exchange network.
"""

from __future__ import annotations

import math

import numpy as np

#: the infos' value of a metric that is not defined yet (docs/env.md, "Infos")
UNDEFINED = -1.0


def quorum(n: int, fraction: float = 0.85) -> int:
    """q = ceil(fraction * n), at least 1 (docs/metrics.md)."""
    return max(1, math.ceil(round(fraction * n, 9)))


# ---- idleness from the visit log -------------------------------------------------------------


def visit_times(visits, m: int) -> list[list[float]]:
    """Each vertex's visit times in order."""
    times: list[list[float]] = [[] for _ in range(m)]
    for t, _robot, v in sorted(visits, key=lambda e: e[0]):
        times[v].append(float(t))
    return times


def idleness(visits, m: int, now: float) -> dict[str, float]:
    """The idleness figures at time ``now`` from the visits up to it (UNDEFINED as in the
    infos): per vertex its revisit intervals (differences of consecutive visit times; a
    vertex's first visit opens its series), their mean per vertex, averaged over the
    vertices that have one (``avg_idleness``) and over all m with 0 for the others
    (``avg_idleness_monitor``), the largest and the pooled mean and population std; the
    instantaneous idleness ``now - last visit`` (0 for a vertex never visited) now and its
    time average over [0, now]; and the fewest visits of any vertex."""
    times = visit_times([e for e in visits if e[0] <= now], m)
    intervals = [np.diff(ts) for ts in times]
    with_one = [iv for iv in intervals if len(iv)]
    pooled = np.concatenate(with_one) if with_one else np.zeros(0)
    means = [float(np.mean(iv)) for iv in with_one]
    last = np.array([ts[-1] if ts else 0.0 for ts in times])
    # integral over [0, now] of (s - last visit before s): the triangles between visits
    integral = 0.0
    for ts in times:
        prev = 0.0
        for t in ts:
            integral += (t - prev) ** 2 / 2.0
            prev = t
        integral += (now - prev) ** 2 / 2.0
    worst = float(pooled.max()) if len(pooled) else UNDEFINED
    return {
        "avg_idleness": float(np.mean(means)) if means else UNDEFINED,
        "avg_idleness_monitor": float(np.sum(means)) / m,
        "worst_idleness": worst,
        "pooled_idleness_mean": float(pooled.mean()) if len(pooled) else UNDEFINED,
        "pooled_idleness_std": float(pooled.std()) if len(pooled) else UNDEFINED,
        "vertices_not_revisited": float(m - len(with_one)),
        "n_intervals": float(len(pooled)),
        "instant_idleness": float(np.mean(now - last)),
        "time_avg_idleness": integral / (m * now) if now > 0 else 0.0,
        "complete_cycles": float(min(len(ts) for ts in times)),
        "visits": float(sum(len(ts) for ts in times)),
        "longest_gap": max(worst if len(pooled) else 0.0, float(np.max(now - last))),
    }


# ---- beliefs -----------------------------------------------------------------------------------


def beliefs_metrics(beliefs: np.ndarray, truth: np.ndarray, q: int) -> dict[str, float]:
    """The belief figures of one belief snapshot (n x m codes) against the truth (0/1)."""
    b = np.asarray(beliefs)
    t = np.asarray(truth).astype(bool)[None, :].repeat(b.shape[0], axis=0)
    tp = int(((b == 1) & t).sum())
    tn = int(((b == -1) & ~t).sum())
    fp = int(((b == 1) & ~t).sum())
    fn = int(((b == -1) & t).sum())
    u = int((b == 0).sum())

    def f(tp, tn, fp, fn, u):
        den = 2 * (tp + tn) + fp + fn + u / 2
        return 2 * (tp + tn) / den if den else 0.0

    ones = (b == 1).sum(axis=0)
    zeros = (b == -1).sum(axis=0)
    label = np.where(ones >= q, 1, np.where(zeros >= q, -1, 0))
    tr = t[0]
    values = (b + 1) / 2.0  # 0, 1/2, 1
    correct_rows = (np.where(t, 1, -1) == b).all(axis=1)
    return {
        "f_score": f(tp, tn, fp, fn, u),
        "f_score_quorum": f(
            int(((label == 1) & tr).sum()),
            int(((label == -1) & ~tr).sum()),
            int(((label == 1) & ~tr).sum()),
            int(((label == -1) & tr).sum()),
            int((label == 0).sum()),
        ),
        "system_error": float(np.abs(values - t).mean()),
        "robots_in_consensus": float(correct_rows.sum()),
        "tp_consensus": float(((ones >= q) & tr).sum()),
        "fp_consensus": float(((ones >= q) & ~tr).sum()),
    }


def fuse(x: int, y: int) -> int:
    """Ternary fusion (SPEC 2.3): equal stay, 1/2 with x gives x, 0 with 1 gives 1/2."""
    if x == y:
        return x
    if x == 0:
        return y
    if y == 0:
        return x
    return 0


def replay(visits, exchanges, failure_log, truth, n: int, m: int, q: int, cuts) -> list:
    """Replay a noiseless episode's beliefs: each visit reads the truth and fuses it into the
    visitor's belief, each exchange fuses the pair's beliefs both ways, a robot that comes
    back after a failure starts again at 1/2; in time order, at one instant visits before
    exchanges before recoveries (the simulator's event order).  ``cuts`` are the log lengths
    (visits, exchanges, failure-log entries) at each step; for each cut: (beliefs, first
    times), the first times being ``consensus_time`` (>= q robots hold the truth on every
    vertex; None if not yet), ``reading`` and ``tp_consensus`` (per anomalous vertex: its
    first visit, the first time >= q robots hold 1 there)."""
    code = np.where(np.asarray(truth).astype(bool), 1, -1)
    anomalous = [int(v) for v in np.flatnonzero(truth)]
    b = np.zeros((n, m), dtype=int)
    first: dict = {"consensus_time": None, "reading": {}, "tp_consensus": {}}
    iv = ie = jf = 0
    out = []
    for nv, ne, nf in cuts:
        while True:
            while jf < nf and failure_log[jf][2] != "recover":
                jf += 1
            cand = []
            if iv < nv:
                cand.append((visits[iv][0], 0))
            if ie < ne:
                cand.append((exchanges[ie][0], 1))
            if jf < nf:
                cand.append((failure_log[jf][0], 2))
            if not cand:
                break
            t, kind = min(cand)
            if kind == 0:
                _, i, v = visits[iv]
                iv += 1
                b[i, v] = fuse(b[i, v], code[v])
                if v in anomalous:
                    first["reading"].setdefault(v, float(t))
            elif kind == 1:
                _, i, j = exchanges[ie]
                ie += 1
                b[i] = b[j] = [fuse(x, y) for x, y in zip(b[i].tolist(), b[j].tolist())]
            else:
                b[failure_log[jf][1]] = 0
                jf += 1
            if first["consensus_time"] is None and (b == code).all(axis=1).sum() >= q:
                first["consensus_time"] = float(t)
            for v in anomalous:
                if v not in first["tp_consensus"] and (b[:, v] == 1).sum() >= q:
                    first["tp_consensus"][v] = float(t)
        out.append(
            (
                b.copy(),
                {
                    "consensus_time": first["consensus_time"],
                    "reading": dict(first["reading"]),
                    "tp_consensus": dict(first["tp_consensus"]),
                },
            )
        )
    return out


# ---- the exchange network from the contact log ------------------------------------------------


def _lambda2(lap: np.ndarray) -> float:
    return max(0.0, float(np.sort(np.linalg.eigvalsh(lap))[1]))


def connectivity(exchanges, n: int) -> dict[str, float]:
    """Algebraic connectivity (second-smallest Laplacian eigenvalue) of the network whose
    weights count each pair's exchanges, normalised and with 0/1 weights; 0 when the network
    (all n robots) is not connected or n < 2; and the exchange count."""
    w = np.zeros((n, n))
    for _t, i, j in exchanges:
        w[i, j] += 1
        w[j, i] += 1
    out = {"exchanges": float(len(exchanges))}
    reach, stack = {0}, [0]
    while stack:
        i = stack.pop()
        for j in range(n):
            if w[i, j] > 0 and j not in reach:
                reach.add(j)
                stack.append(j)
    if n < 2 or len(reach) < n:
        out.update(
            algebraic_connectivity=0.0,
            algebraic_connectivity_normalized=0.0,
            algebraic_connectivity_binary=0.0,
        )
        return out
    deg = w.sum(axis=1)
    lap = np.diag(deg) - w
    s = 1.0 / np.sqrt(deg)
    a = (w > 0).astype(float)
    out.update(
        algebraic_connectivity=_lambda2(lap),
        algebraic_connectivity_normalized=_lambda2(np.eye(n) - s[:, None] * w * s[None, :]),
        algebraic_connectivity_binary=_lambda2(np.diag(a.sum(axis=1)) - a),
    )
    return out
