"""Default start vertices and anomaly placement (docs/model.md, Start vertices and anomaly placement)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from patrol_env.maps import (
    MapError,
    PatrolGraph,
    read_initial_poses,
    start_vertices_from_poses,
)


def poses_file_for(graph: PatrolGraph) -> Path | None:
    """The patrolling_sim ``params/initial_poses.txt`` beside the graph's source file, if any."""
    src = graph.meta.get("source")
    if not src:
        return None
    cand = Path(src).resolve().parent / "params" / "initial_poses.txt"
    return cand if cand.is_file() else None


def spread_vertices(graph: PatrolGraph, n: int) -> tuple[int, ...]:
    """Farthest-point spreading: vertex 0, then repeatedly the vertex farthest (path length) from
    those chosen, ties to the lowest id; with more robots than vertices the sequence repeats."""
    m = graph.n_vertices
    chosen = [0]
    mind = graph.dist[0].copy()
    while len(chosen) < min(n, m):
        mind[chosen] = -1.0
        v = int(np.argmax(mind))  # argmax returns the lowest index among ties
        chosen.append(v)
        mind = np.minimum(mind, graph.dist[v])
    return tuple(chosen[k % m] for k in range(n))


def default_start_vertices(graph: PatrolGraph, n: int) -> tuple[int, ...]:
    """patrolling_sim ``<map>_<n>`` initial poses when the map came with them, else spreading."""
    path = poses_file_for(graph)
    if path is not None:
        try:
            poses = read_initial_poses(path, f"{graph.name}_{n}")
        except MapError:
            poses = None
        if poses is not None and len(poses) == n:
            return start_vertices_from_poses(graph, poses)
    return spread_vertices(graph, n)


def default_anomalies(graph: PatrolGraph) -> tuple[int, ...]:
    """One anomaly at the vertex farthest (path length) from vertex 0, ties to the lowest id."""
    return (int(np.argmax(graph.dist[0])),)
