"""The study report's figures (matplotlib, Agg canvas; no pyplot global state).

Each function draws one figure and saves it as PNG and SVG under a path stem; it returns the
two paths.  Inputs are plain pandas/numpy data, so the functions work on any study table.
Panels without data say so in the figure instead of failing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#222222", "#bcbd22", "#17becf")


def colour(k: int) -> str:
    """The k-th colour of the report's palette (cycled)."""
    return PALETTE[k % len(PALETTE)]


def save(fig: Figure, stem: Path) -> dict[str, Path]:
    """Write ``stem.png`` (120 dpi) and ``stem.svg``; return both paths."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = {"png": stem.with_suffix(".png"), "svg": stem.with_suffix(".svg")}
    fig.savefig(out["png"], dpi=120, bbox_inches="tight")
    fig.savefig(out["svg"], bbox_inches="tight")
    return out


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9,
            wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _panels(n: int, width: float = 4.0, height: float = 3.2):
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def connectivity_boxplot(df, algorithms: list[str], stem: Path) -> dict[str, Path]:
    """Algebraic connectivity of each run's communication network, a box per algorithm."""
    fig = Figure(figsize=(max(5.0, 0.7 * len(algorithms) + 2), 3.6), layout="constrained")
    ax = fig.subplots()
    data = [df.loc[df["algorithm"] == a, "algebraic_connectivity"].dropna().to_numpy()
            for a in algorithms]
    if any(len(d) for d in data):
        ax.boxplot([d if len(d) else [np.nan] for d in data], tick_labels=algorithms)
        ax.set_ylabel("algebraic connectivity λ2(L)")
        ax.tick_params(axis="x", rotation=45 if len(algorithms) > 6 else 0)
    else:
        _empty(ax, "no algebraic connectivity values")
    ax.set_title("Communication network: algebraic connectivity per run")
    return save(fig, stem)


def consensus_vs_connectivity(df, algorithms: list[str], noises: list[float],
                              stats: dict[float, dict], stem: Path) -> dict[str, Path]:
    """Time to 85 % consensus against algebraic connectivity, a panel per noise level, with
    the Pearson r and p (or why they are not available) in each title."""
    fig, axes = _panels(len(noises))
    for ax, p in zip(axes, noises):
        sub = df[(df["noise"] == p) & df["consensus_time"].notna()]
        st = stats[p]
        head = f"noise {p:g}: " + (f"r = {st['r']:.3f}, p = {st['p']:.3g}" if st["r"] is not None
                                   else "r n/a")
        ax.set_title(head, fontsize=10)
        if sub.empty:
            _empty(ax, "no run reached consensus")
            continue
        for k, a in enumerate(algorithms):
            s = sub[sub["algorithm"] == a]
            if len(s):
                ax.scatter(s["algebraic_connectivity"], s["consensus_time"], s=18,
                           color=colour(k), label=a, alpha=0.8)
        ax.set_xlabel("algebraic connectivity")
        ax.set_ylabel("time to consensus (s)")
        if st["r"] is None:
            ax.text(0.02, 0.98, st["why"], transform=ax.transAxes, va="top", fontsize=7)
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside right upper", fontsize=8)
    return save(fig, stem)


def tp_fp_bars(table, algorithms: list[str], noises: list[float], stem: Path) -> dict[str, Path]:
    """Proportion of runs with TP consensus and mean FP consensus count, bars per algorithm
    grouped by noise level (``table`` indexed by (algorithm, noise) with ``tp``, ``fp``)."""
    fig = Figure(figsize=(max(7.0, 0.9 * len(algorithms) * 2), 3.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    x = np.arange(len(algorithms))
    w = 0.8 / max(1, len(noises))
    for j, p in enumerate(noises):
        tp = [table.loc[(a, p), "tp"] if (a, p) in table.index else np.nan for a in algorithms]
        fp = [table.loc[(a, p), "fp"] if (a, p) in table.index else np.nan for a in algorithms]
        ax1.bar(x + j * w, tp, w, color=colour(j), label=f"noise {p:g}")
        ax2.bar(x + j * w, fp, w, color=colour(j), label=f"noise {p:g}")
    for ax, title in ((ax1, "runs with TP consensus on the anomaly"),
                      (ax2, "mean FP consensus count per run")):
        ax.set_xticks(x + w * (len(noises) - 1) / 2, algorithms,
                      rotation=45 if len(algorithms) > 5 else 0)
        ax.set_title(title, fontsize=10)
    ax1.set_ylim(0, 1.05)
    ax1.set_ylabel("proportion")
    ax2.set_ylabel("vertices")
    ax1.legend(fontsize=8)
    return save(fig, stem)


def system_error(curves: dict[float, dict[str, np.ndarray]], grid: np.ndarray,
                 algorithms: list[str], stem: Path) -> dict[str, Path]:
    """Mean system error E(t) over runs, a line per algorithm, a panel per noise level
    (``curves[noise][algorithm]`` sampled on ``grid``)."""
    noises = sorted(curves)
    fig, axes = _panels(max(1, len(noises)))
    if not noises:
        _empty(axes[0], "no system-error series stored")
    for ax, p in zip(axes, noises):
        for k, a in enumerate(algorithms):
            if a in curves[p]:
                ax.plot(grid, curves[p][a], color=colour(k), label=a, lw=1.2)
        ax.set_title(f"noise {p:g}", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("mean system error E(t)")
        ax.set_ylim(bottom=0)
    if noises:
        axes[0].legend(fontsize=8)
    return save(fig, stem)


def _graph_edges(ax, graph) -> None:
    segs = [(graph.pos[u], graph.pos[v]) for u, v in graph.edges]
    ax.add_collection(LineCollection(segs, colors="#bbbbbb", linewidths=3, zorder=1))
    ax.scatter(graph.pos[:, 0], graph.pos[:, 1], s=10, color="#888888", zorder=2)


def trajectory(graph, routes: np.ndarray, n_robots: int, anomalies: list[int], title: str,
               stem: Path, window: float | None = None) -> dict[str, Path]:
    """Each robot's route on the map in its own colour (graph edges grey; small per-robot
    offsets keep overlapping routes visible) over the first ``window`` seconds (None: all);
    start vertices as squares, anomalies as stars."""
    fig = Figure(figsize=(7.5, 6.0), layout="constrained")
    ax = fig.subplots()
    _graph_edges(ax, graph)
    span = float(np.ptp(graph.pos, axis=0).max()) or 1.0
    if window is not None:
        routes = routes[routes[:, 0] <= window]
    for r in range(n_robots):
        seq = [int(v) for v in routes[routes[:, 1] == r][:, 2]]
        if not seq:
            continue
        verts = [seq[0]]
        for v in seq[1:]:
            if v != verts[-1]:
                verts.extend(graph.path(verts[-1], v)[1:])
        ang = 2 * np.pi * r / n_robots
        off = 0.006 * span * np.array([np.cos(ang), np.sin(ang)])
        xy = graph.pos[verts] + off
        ax.plot(xy[:, 0], xy[:, 1], color=colour(r), lw=1.2, alpha=0.7, zorder=3,
                label=f"robot {r}")
        ax.scatter(*xy[0], marker="s", s=50, color=colour(r), edgecolor="k", zorder=5)
    if anomalies:
        a = graph.pos[list(anomalies)]
        ax.scatter(a[:, 0], a[:, 1], marker="*", s=260, color="gold", edgecolor="k", zorder=6,
                   label="anomaly")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    fig.legend(fontsize=7, loc="outside right upper")
    return save(fig, stem)


def network(exchanges: np.ndarray, n_robots: int, title: str, stem: Path) -> dict[str, Path]:
    """The communication ("social") network: robots on a circle, an edge per pair that
    exchanged, its shade and width growing with the exchange count."""
    w = np.zeros((n_robots, n_robots))
    for _, i, j in exchanges:
        w[int(i), int(j)] += 1
        w[int(j), int(i)] += 1
    fig = Figure(figsize=(5.5, 5.0), layout="constrained")
    ax = fig.subplots()
    ang = 2 * np.pi * np.arange(n_robots) / n_robots
    xy = np.column_stack([np.cos(ang), np.sin(ang)])
    top = w.max()
    if top > 0:
        pairs = [(i, j) for i in range(n_robots) for j in range(i + 1, n_robots) if w[i, j] > 0]
        shade = np.array([w[i, j] / top for i, j in pairs])
        segs = [(xy[i], xy[j]) for i, j in pairs]
        lc = LineCollection(segs, cmap="Greys", linewidths=1 + 5 * shade, zorder=1)
        lc.set_array(np.array([w[i, j] for i, j in pairs]))
        lc.set_clim(0, top)
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label="exchanges", shrink=0.8)
    else:
        ax.text(0, 0, "no exchanges", ha="center", va="center")
    for r in range(n_robots):
        ax.scatter(*xy[r], s=420, color=colour(r), edgecolor="k", zorder=2)
        ax.text(*xy[r], str(r), ha="center", va="center", fontsize=9, zorder=3)
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.3, 1.3)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=10)
    return save(fig, stem)
