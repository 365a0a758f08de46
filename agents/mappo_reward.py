"""The average-idleness reward term of MAPPO training, read from a batched env's episodes.

The env's team reward (``reward="idleness"``) sums to ``-T / s^2`` times the time-averaged
idleness over an episode (T its length, s ``idleness_scale``).  :class:`IntervalBonus` adds the
first-order change of ``w`` times the average idleness (the mean over vertices of each vertex's
mean revisit interval), paid evenly over the episode: each visit that closes an interval of v
pays ``+ w / (m s^2) * g_v^2``, with ``g_v`` a reference mean interval of v frozen within a
batch.  Average idleness is about ``(1/m) sum_v T / c_v`` (c_v revisit intervals of v), and one
more interval at v lowers it by about ``g_v^2 / (m T)`` with ``g_v = T / c_v``, so when the
reference equals the policy's own intervals the bonuses are the gradient of ``-(T / s^2) * w``
times the average idleness in the visit counts.  The reference is frozen so that a longer
interval does not earn more: with each vertex's running mean in its place a steady revisit
every g s would collect ``(T / g) g^2``, which grows with g.

The reference of v is updated after each batch from the episodes at least
:data:`MIN_REFERENCE_TIME` simulated seconds old: the mean over them of ``t / max(c_v, 1)``,
averaged with weight 1/2 with the previous reference (the first such batch sets it; no bonus
is paid before).  The visits are counted from each episode's simulator (its per-vertex numbers
of completed revisit intervals, the counts the average idleness is computed from); a step in
which an episode ended and was reset pays nothing for that episode.
"""

from __future__ import annotations

import numpy as np

#: episodes younger than this (simulated seconds) do not update the reference
MIN_REFERENCE_TIME = 600.0


class IntervalBonus:
    """The linear average-idleness term for the episodes of a
    :class:`patrol_env.batch.PatrolBatchEnv` (``weight`` w >= 0, dimensionless: with
    ``w = 1`` a second of average idleness weighs as much as a second of time-averaged
    idleness)."""

    def __init__(self, batch, weight: float) -> None:
        weight = float(weight)
        if not (np.isfinite(weight) and weight >= 0):
            raise ValueError(f"IntervalBonus weight must be a finite number >= 0 (got {weight!r})")
        self.batch = batch
        self.weight = weight
        self.V = int(batch.V)
        self.reference: np.ndarray | None = None
        self._counts = self._read()

    def _read(self) -> np.ndarray:
        """(B, V) completed revisit intervals per vertex of every episode (padding 0)."""
        envs = self.batch.envs
        out = np.zeros((len(envs), self.V))
        for k, env in enumerate(envs):
            c = env.sim.visits.icnt
            out[k, : len(c)] = c
        return out

    def _scale(self) -> np.ndarray:
        """``w / (m s^2)`` per episode."""
        return np.array(
            [
                self.weight / (env.n_vertices * env.config.env.idleness_scale**2)
                for env in self.batch.envs
            ]
        )

    def step(self, done) -> np.ndarray:
        """The term of the step just taken, (B,) float64; ``done`` (B,) marks the episodes
        that ended (and were reset) in it."""
        counts = self._read()
        new = counts - self._counts
        self._counts = counts
        done = np.asarray(done, dtype=bool)
        new[done] = 0.0
        if self.reference is None or self.weight == 0:
            return np.zeros(len(counts))
        return self._scale() * (np.clip(new, 0.0, None) @ (self.reference**2))

    def end_batch(self) -> None:
        """Update the reference from the episodes at least :data:`MIN_REFERENCE_TIME` old."""
        rows = []
        for k, env in enumerate(self.batch.envs):
            t = float(env.sim.now)
            if t >= MIN_REFERENCE_TIME:
                g = np.zeros(self.V)
                m = env.n_vertices
                g[:m] = t / np.maximum(self._counts[k, :m], 1.0)
                rows.append(g)
        if not rows:
            return
        g = np.mean(rows, axis=0)
        self.reference = g if self.reference is None else 0.5 * (self.reference + g)
