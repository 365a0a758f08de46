"""Compact per-run time series the study runner stores for the report (besides ``series``).

:func:`idleness_series` turns an episode's visit log into the instantaneous idleness of the
graph sampled on a uniform time grid: at time t vertex v has idleness ``t - last visit of v at or
before t`` (every vertex counts as visited at t = 0, as in the simulator), and the series holds
the mean and the maximum over vertices.  Between visits idleness grows linearly, so each sample
is exact at its time (no interpolation); 361 samples of an hour are about 4 kB compressed.
"""

from __future__ import annotations

import numpy as np

#: samples of the stored idleness series (every 10 s of a 3600 s episode)
IDLENESS_POINTS = 361


def idleness_series(
    visits, n_vertices: int, duration: float, points: int = IDLENESS_POINTS
) -> np.ndarray:
    """(t, mean instantaneous idleness, max instantaneous idleness) on ``points`` uniform
    times from 0 to ``duration``; ``visits`` is the ``(t, robot, vertex)`` visit log."""
    if n_vertices < 1:
        raise ValueError(f"idleness_series: n_vertices = {n_vertices}: must be >= 1")
    if points < 2:
        raise ValueError(f"idleness_series: points = {points}: must be >= 2")
    ts = np.linspace(0.0, float(duration), int(points))
    v = np.asarray(visits, dtype=np.float64).reshape(-1, 3)
    last = np.zeros((len(ts), n_vertices))
    for vert in range(n_vertices):
        times = np.sort(v[v[:, 2] == vert, 0])
        if len(times) == 0:
            continue
        k = np.searchsorted(times, ts, side="right") - 1
        last[:, vert] = np.where(k >= 0, times[np.clip(k, 0, None)], 0.0)
    idle = ts[:, None] - last
    return np.column_stack([ts, idle.mean(axis=1), idle.max(axis=1)])
