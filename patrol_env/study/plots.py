"""The study report's figures (matplotlib, Agg canvas; no pyplot global state).

Each function draws one figure and saves it as PNG and SVG under a path stem; it returns the
two paths.  Inputs are plain pandas/numpy data, so the functions work on any study table.
Panels without data say so in the figure instead of failing.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from patrol_env.sim.registry import metric

#: 16 colours, pairwise at least 25 apart in CIELAB (Delta E 1976), none too light for white paper:
#: the first ten are matplotlib's tab10 (grey darkened), the other six chosen to stay apart
PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#222222",
    "#bcbd22",
    "#17becf",
    "#0000ff",
    "#ff00ff",
    "#556b2f",
    "#a9a9a9",
    "#ff1493",
    "#9932cc",
)


def colour(k: int) -> str:
    """The k-th colour of the report's palette (distinct up to 16 algorithms, then cycled)."""
    return PALETTE[k % len(PALETTE)]


def _ink(background: str) -> str:
    """Black or white, whichever reads on ``background``."""
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(background)
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


def save(fig: Figure, stem: Path) -> dict[str, Path]:
    """Write ``stem.png`` (120 dpi) and ``stem.svg``; return both paths (no tight bounding
    box: the figures use constrained layout, and a tight box costs one more draw per file)."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = {"png": stem.with_suffix(".png"), "svg": stem.with_suffix(".svg")}
    fig.savefig(out["png"], dpi=120)  # constrained layout already fits the figure
    fig.savefig(out["svg"])
    return out


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _panels(n: int, width: float = 4.0, height: float = 3.2, max_width: float = 16.0):
    """n panels of ``width`` x ``height`` inches, at most 4 a row and at most ``max_width``
    inches wide (wide panels wrap to more rows instead of shrinking in the page)."""
    cols = max(1, min(n, 4, int(max_width // width)))
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p", "d", "H", "8", "x")


def marker(k: int) -> str:
    """The k-th marker shape (cycled), paired with :func:`colour` for algorithms."""
    return MARKERS[k % len(MARKERS)]


def _spread(values: np.ndarray, width: float) -> np.ndarray:
    """Horizontal offsets in [-width, width] for a strip of points, assigned in value order
    (deterministic: equal values become a visible row instead of one dot)."""
    n = len(values)
    if n <= 1:
        return np.zeros(n)
    off = np.empty(n)
    off[np.argsort(values, kind="stable")] = np.linspace(-width, width, n)
    return off


def _box_with_points(
    ax, data: list[np.ndarray], positions: np.ndarray, width: float, colours: list[str]
) -> None:
    """Box plots (median, quartiles, 1.5 IQR whiskers) with every run drawn over them;
    "n/a" where a group has no value."""
    have = [k for k, d in enumerate(data) if len(d)]
    if have:
        bp = ax.boxplot(
            [data[k] for k in have],
            positions=positions[have],
            widths=width,
            patch_artist=True,
            showfliers=False,
            manage_ticks=False,
            medianprops={"color": "k"},
        )
        for patch, k in zip(bp["boxes"], have):
            patch.set(facecolor=colours[k], alpha=0.25, edgecolor=colours[k])
    for k, d in enumerate(data):
        if len(d):
            ax.scatter(
                positions[k] + _spread(d, width * 0.35),
                d,
                s=9,
                color=colours[k],
                edgecolor="k",
                linewidth=0.3,
                zorder=3,
            )
        else:
            ax.text(
                positions[k],
                0.02,
                "n/a",
                transform=ax.get_xaxis_transform(),
                ha="center",
                fontsize=7,
                color="0.3",
            )


#: longest algorithm tick label (characters); longer ones are shortened by :func:`tick_label`
TICK_CHARS = 24


def tick_label(name: str, limit: int = TICK_CHARS) -> str:
    """An algorithm's axis label: a model spec ``KIND:PATH`` as ``KIND:`` and the model's
    folder (or file) name, and anything still longer than ``limit`` characters cut in the
    middle with an ellipsis, so long names cannot squeeze the panels to nothing."""
    text = str(name)
    if ":" in text and not text.startswith(":"):
        kind, path = text.split(":", 1)
        p = Path(path)
        last = p.parent.name if p.suffix == ".zip" and p.stem == "model" else p.name
        text = f"{kind}:{last or path}"
    if len(text) > limit:
        keep = limit - 1
        text = text[: (keep + 1) // 2] + "…" + text[len(text) - keep // 2 :]
    return text


def _algorithm_axis(ax, algorithms: list[str]) -> None:
    ax.set_xticks(
        np.arange(len(algorithms)),
        [tick_label(a) for a in algorithms],
        rotation=45 if len(algorithms) > 6 else 0,
        ha="right" if len(algorithms) > 6 else "center",
    )
    ax.set_xlim(-0.6, len(algorithms) - 0.4)


def connectivity_boxplot(
    df, algorithms: list[str], noises: list[float], stem: Path
) -> dict[str, Path]:
    """Algebraic connectivity of each run's communication network: a panel per noise level,
    a box per algorithm with every run as a point."""
    fig, axes = _panels(
        max(1, len(noises)), width=max(4.0, 0.45 * len(algorithms) + 1.5), max_width=13.0
    )
    for ax, p in zip(axes, noises):
        s = df[df["noise"] == p]
        data = [
            s.loc[s["algorithm"] == a, "algebraic_connectivity"].dropna().to_numpy(float)
            for a in algorithms
        ]
        _box_with_points(
            ax,
            data,
            np.arange(len(algorithms), dtype=float),
            0.6,
            [colour(k) for k in range(len(algorithms))],
        )
        _algorithm_axis(ax, algorithms)
        ax.set_title(f"noise {p:g}", fontsize=10)
        ax.set_ylabel("algebraic connectivity λ2(L)")
        ax.set_ylim(bottom=0)
    return save(fig, stem)


def idleness_distributions(
    df, algorithms: list[str], noises: list[float], metrics: tuple[tuple[str, str], ...], stem: Path
) -> dict[str, Path]:
    """A panel per idleness measure: per algorithm, one box per noise level (colour) with
    every run as a point."""
    nb = len(noises)
    w = 0.8 / max(1, nb)
    width = min(13.0, max(6.5, 0.32 * len(algorithms) * nb + 2.0))
    fig = Figure(figsize=(width, 2.7 * len(metrics) + 0.5), layout="constrained")
    axes = fig.subplots(len(metrics), 1, squeeze=False).ravel()
    for ax, (col, label) in zip(axes, metrics):
        data, pos, cols = [], [], []
        for i, a in enumerate(algorithms):
            for j, p in enumerate(noises):
                s = df[(df["algorithm"] == a) & (df["noise"] == p)]
                data.append(s[col].dropna().to_numpy(float) if col in s else np.array([]))
                pos.append(i + (j - (nb - 1) / 2) * w)
                cols.append(colour(j))
        _box_with_points(ax, data, np.array(pos), w * 0.8, cols)
        _algorithm_axis(ax, algorithms)
        ax.set_ylabel(label, fontsize=9)
        ax.set_ylim(0, ax.get_ylim()[1] * 1.04)  # room above the highest whisker
        ax.grid(axis="y", alpha=0.3)
    handles = [
        Patch(facecolor=colour(j), alpha=0.5, edgecolor=colour(j), label=f"noise {p:g}")
        for j, p in enumerate(noises)
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(noises)), fontsize=8)
    return save(fig, stem)


def idleness_over_time(
    mean: dict[float, dict[str, np.ndarray]],
    worst: dict[float, dict[str, np.ndarray]],
    grid: np.ndarray,
    algorithms: list[str],
    stem: Path,
) -> dict[str, Path]:
    """Mean (top row) and maximum (bottom row) instantaneous idleness over the vertices
    against time: per algorithm the mean over runs, shaded between the 25th and 75th
    percentile of the runs; a column per noise level, the panels of a row on one y-scale
    (so that levels compare across noise)."""
    noises = sorted(mean)
    nc = max(1, len(noises))
    fig = Figure(figsize=(min(16.0, 3.6 * nc + 1.0), 5.8), layout="constrained")
    axes = fig.subplots(2, nc, squeeze=False, sharex=True, sharey="row")
    if not noises:
        _empty(axes[0, 0], "no idleness series stored")
        _empty(axes[1, 0], "no idleness series stored")
    for c, p in enumerate(noises):
        for r, (curves, what) in enumerate(((mean, "mean"), (worst, "max"))):
            ax = axes[r, c]
            for k, a in enumerate(algorithms):
                runs = curves.get(p, {}).get(a)
                if runs is None:
                    continue
                ax.plot(grid, runs.mean(axis=0), color=colour(k), lw=1.2, label=a)
                if len(runs) > 1:
                    lo, hi = np.percentile(runs, [25, 75], axis=0)
                    ax.fill_between(grid, lo, hi, color=colour(k), alpha=0.15, lw=0)
            ax.set_ylim(bottom=0)
            ax.grid(alpha=0.3)
            if r == 0:
                ax.set_title(f"noise {p:g}", fontsize=10)
            else:
                ax.set_xlabel("time (s)")
            if c == 0:
                ax.set_ylabel(f"{what} instantaneous\nidleness (s)", fontsize=9)
    _shared_legend(fig, axes.ravel(), ncol=min(10, len(algorithms)))
    return save(fig, stem)


def _shared_legend(fig, axes, ncol: int, loc: str = "outside lower center") -> None:
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc=loc, ncol=max(1, ncol), fontsize=8)


def consensus_vs_connectivity(
    df, algorithms: list[str], noises: list[float], stats: dict[float, dict], stem: Path
) -> dict[str, Path]:
    """Time to full consensus against algebraic connectivity, a panel per noise level (a
    marker and colour per algorithm), with r (and p when reported) in each title and the
    algorithms with no run reaching consensus named in the panel."""
    fig, axes = _panels(max(1, len(noises)), width=4.2, height=3.6, max_width=17.0)
    for ax, p in zip(axes, noises):
        at = df[df["noise"] == p]
        sub = at[at["consensus_time"].notna()]
        st = stats[p]
        if st["r"] is None:
            head = "r n/a"
        elif st["p"] is None:
            head = f"r = {st['r']:.2f} (n = {st['n']}, p omitted)"
        else:
            head = f"r = {st['r']:.2f}, p = {st['p']:.2g} (n = {st['n']})"
        never = [
            a
            for a in algorithms
            if len(at[at["algorithm"] == a]) and not len(sub[sub["algorithm"] == a])
        ]
        # the omission goes under the title, where it cannot hide a point
        lost = textwrap.fill("never reached consensus: " + ", ".join(never), 48)
        ax.set_title(f"noise {p:g}: {head}" + (f"\n{lost}" if never else ""), fontsize=9)
        if sub.empty:
            _empty(ax, "no run reached consensus")
            continue
        for k, a in enumerate(algorithms):
            s = sub[sub["algorithm"] == a]
            if len(s):
                ax.scatter(
                    s["algebraic_connectivity"],
                    s["consensus_time"],
                    s=22,
                    color=colour(k),
                    marker=marker(k),
                    label=a,
                    alpha=0.85,
                    edgecolor="k",
                    linewidth=0.3,
                )
        ax.set_xlabel("algebraic connectivity λ2(L)")
        ax.set_ylabel(metric("consensus_time").heading)
        ax.grid(alpha=0.3)
    _shared_legend(fig, axes, ncol=min(10, len(algorithms)))
    return save(fig, stem)


def tp_fp_bars(table, algorithms: list[str], noises: list[float], stem: Path) -> dict[str, Path]:
    """Proportion of runs with TP consensus (95 % Wilson interval) and mean FP consensus count
    (95 % t interval), bars per algorithm grouped by noise level.  A zero bar is drawn as a
    short dash with "0" above it; a missing bar (no runs) as "n/a"."""
    from patrol_env.study.tables import wilson

    fig = Figure(
        figsize=(min(14.0, max(7.0, 0.7 * len(algorithms) * 2)), 3.8), layout="constrained"
    )
    ax1, ax2 = fig.subplots(1, 2)
    x = np.arange(len(algorithms))
    w = 0.8 / max(1, len(noises))
    for j, p in enumerate(noises):
        xs = x + (j - (len(noises) - 1) / 2) * w
        for ax, key in ((ax1, "tp"), (ax2, "fp")):
            vals, lo, hi = [], [], []
            for a in algorithms:
                if (a, p) not in table.index:
                    vals.append(np.nan)
                    lo.append(0.0)
                    hi.append(0.0)
                    continue
                r = table.loc[(a, p)]
                v = float(r[key])
                if key == "tp":
                    a_lo, a_hi = wilson(int(r["tp_runs"]), int(r["runs"]))
                else:
                    h = r["fp_ci"]
                    h = 0.0 if h is None or not np.isfinite(h) else float(h)
                    a_lo, a_hi = max(0.0, v - h), v + h
                vals.append(v)
                lo.append(max(0.0, v - a_lo))  # rounding may put v a hair outside
                hi.append(max(0.0, a_hi - v))
            vals = np.array(vals)
            ax.bar(
                xs,
                np.nan_to_num(vals),
                w,
                color=colour(j),
                label=f"noise {p:g}",
                yerr=[lo, hi],
                error_kw={"elinewidth": 0.8, "capsize": 2, "ecolor": "0.2"},
            )
            for xi, v in zip(xs, vals):
                if np.isnan(v):
                    ax.text(
                        xi,
                        0.01,
                        "n/a",
                        transform=ax.get_xaxis_transform(),
                        ha="center",
                        fontsize=6,
                        color="0.3",
                        rotation=90,
                    )
                elif v == 0:
                    ax.plot(
                        [xi - w / 2.5, xi + w / 2.5],
                        [0, 0],
                        color=colour(j),
                        lw=2.5,
                        solid_capstyle="butt",
                        clip_on=False,
                    )
                    ax.text(
                        xi,
                        0.012,
                        "0",
                        transform=ax.get_xaxis_transform(),
                        ha="center",
                        fontsize=6,
                        color=colour(j),
                    )
    for ax, title in (
        (ax1, "runs with TP consensus on the anomaly"),
        (ax2, "mean FP consensus count per run"),
    ):
        _algorithm_axis(ax, algorithms)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    ax1.set_ylim(0, 1.08)
    ax1.set_ylabel("proportion of runs")
    ax2.set_ylabel("vertices")
    ax2.set_ylim(bottom=0)
    _shared_legend(fig, [ax1], ncol=min(6, len(noises)))
    return save(fig, stem)


def system_error(
    curves: dict[float, dict[str, np.ndarray]], grid: np.ndarray, algorithms: list[str], stem: Path
) -> dict[str, Path]:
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
        ax.grid(alpha=0.3)
    _shared_legend(fig, axes, ncol=min(10, len(algorithms)))
    return save(fig, stem)


def _graph_edges(ax, graph, width: float = 3.0) -> None:
    segs = [(graph.pos[u], graph.pos[v]) for u, v in graph.edges]
    ax.add_collection(LineCollection(segs, colors="#cccccc", linewidths=width, zorder=1))
    ax.scatter(graph.pos[:, 0], graph.pos[:, 1], s=6, color="#999999", zorder=2)


def route_vertices(graph, seq: list[int]) -> list[int]:
    """The vertex sequence of a route log, consecutive reached vertices joined by their
    shortest path (a robot passes the vertices between two goals)."""
    if not seq:
        return []
    verts = [seq[0]]
    for v in seq[1:]:
        if v != verts[-1]:
            verts.extend(graph.path(verts[-1], v)[1:])
    return verts


def trajectory(
    graph,
    routes: np.ndarray,
    n_robots: int,
    anomalies: list[int],
    title: str,
    stem: Path,
    window: float | None = None,
) -> dict[str, Path]:
    """Small multiples: a panel per robot with its route over the first ``window`` seconds
    (None: all) on the map (edges grey), its start vertex as a square and its position at the
    end of the window as a circle, anomalies as stars; one legend below explains the markers."""
    if window is not None:
        routes = routes[routes[:, 0] <= window]
    cols = min(4, max(1, n_robots))
    rows = int(np.ceil(n_robots / cols))
    span = np.ptp(graph.pos, axis=0)
    aspect = float(span[1] / span[0]) if span[0] > 0 else 1.0
    pw = 12.0 / cols
    fig = Figure(
        figsize=(12.0, min(40.0, rows * pw * min(1.5, max(0.4, aspect)) + 0.9)),
        layout="constrained",
    )
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n_robots:]:
        ax.set_visible(False)
    an = graph.pos[list(anomalies)] if anomalies else np.zeros((0, 2))
    for r, ax in enumerate(axes[:n_robots]):
        _graph_edges(ax, graph, width=2.0)
        verts = route_vertices(graph, [int(v) for v in routes[routes[:, 1] == r][:, 2]])
        if verts:
            xy = graph.pos[verts]
            ax.plot(xy[:, 0], xy[:, 1], color=colour(r), lw=1.6, alpha=0.85, zorder=3)
            ax.scatter(
                *xy[0], marker="s", s=55, color=colour(r), edgecolor="k", zorder=7
            )  # above the star: a robot may start on the anomaly
            ax.scatter(
                *xy[-1], marker="o", s=28, color="white", edgecolor=colour(r), lw=1.8, zorder=6
            )
        else:
            ax.text(0.5, 0.5, "no route stored", transform=ax.transAxes, ha="center")
        if len(an):
            ax.scatter(an[:, 0], an[:, 1], marker="*", s=160, color="gold", edgecolor="k", zorder=6)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"robot {r}: {len(verts)} vertices passed", fontsize=9, color=colour(r))
    handles = [
        Line2D([], [], color="0.3", lw=1.6, label="route (robot's colour)"),
        Line2D([], [], marker="s", ls="", color="0.6", markeredgecolor="k", label="start vertex"),
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            color="white",
            markeredgecolor="0.3",
            mew=2,
            label="position at the end of the window",
        ),
        Line2D(
            [],
            [],
            marker="*",
            ls="",
            color="gold",
            markeredgecolor="k",
            markersize=12,
            label="anomalous vertex",
        ),
        Line2D([], [], color="#cccccc", lw=3, label="map edge"),
    ]
    fig.suptitle(title, fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=8)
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
        ax.text(
            *xy[r], str(r), ha="center", va="center", fontsize=9, zorder=3, color=_ink(colour(r))
        )
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.3, 1.3)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=10)
    return save(fig, stem)


def resilience_figure(
    curves: dict[str, dict[str, np.ndarray]],
    grid: np.ndarray,
    algorithms: list[str],
    failures: dict[str, tuple[float, ...]],
    conditions: list[str],
) -> Figure:
    """Mean over runs of the mean instantaneous idleness against time, a line per algorithm,
    a panel per condition (``curves[condition][algorithm]`` runs x ``grid``), every panel on
    the same y-scale (so the degradation against the fault-free panel shows as height), the
    condition's failure times marked by dashed vertical lines (gid ``failure``)."""
    fig, axes = _panels(max(1, len(conditions)))
    if not conditions:
        _empty(axes[0], "no conditions")
    top = max(
        (
            float(np.nanmax(runs.mean(axis=0)))
            for c in conditions
            for runs in curves.get(c, {}).values()
            if runs is not None and np.size(runs) and np.isfinite(runs).any()
        ),
        default=0.0,
    )
    for ax, c in zip(axes, conditions):
        for k, a in enumerate(algorithms):
            runs = curves.get(c, {}).get(a)
            if runs is not None:
                ax.plot(grid, runs.mean(axis=0), color=colour(k), lw=1.2, label=a)
        for j, t in enumerate(failures.get(c, ())):
            ax.axvline(
                t,
                color="k",
                ls="--",
                lw=1.0,
                gid="failure",
                label="robot failure" if j == 0 else None,
            )
        if not curves.get(c):
            _empty(ax, "no idleness series stored")
        ax.set_title(f"condition {c}", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("mean instantaneous idleness (s)", fontsize=9)
        ax.set_ylim(0, 1.05 * top if top > 0 else None)
        ax.grid(alpha=0.3)
    _shared_legend(fig, axes, ncol=min(11, len(algorithms) + 1))
    return fig


def degradation_chart(rows: list[dict], algorithms: list[str], stem: Path) -> dict[str, Path]:
    """The change in % of each algorithm's window idleness (top row) and final F-score
    (bottom row) against its own fault-free runs: a column per window, a group of bars per
    condition, a bar per algorithm (``rows``: :func:`patrol_env.study.analysis.degradation_rows`).
    A bar above 0 is more idleness (worse) on top and a better F below; missing changes are
    left out."""
    windows = list(dict.fromkeys(r["window"] for r in rows))
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    nc = max(1, len(windows))
    width = max(4.0, 0.35 * len(algorithms) * max(1, len(conds)) + 1.5)
    fig = Figure(figsize=(min(16.0, width * nc), 6.0), layout="constrained")
    axes = fig.subplots(2, nc, squeeze=False, sharey="row")
    if not rows:
        for ax in axes[:, 0]:
            _empty(ax, "no condition besides the fault-free one")
    n = max(1, len(algorithms))
    bar = 0.8 / n
    for c, w in enumerate(windows):
        for r, (key, label) in enumerate(
            (("idleness_rel", "Δ time-avg idleness (%)"), ("f_score_rel", "Δ F-score (%)"))
        ):
            ax = axes[r, c]
            for k, a in enumerate(algorithms):
                xs, ys = [], []
                for g, cond in enumerate(conds):
                    hit = [
                        x
                        for x in rows
                        if x["window"] == w and x["condition"] == cond and x["algorithm"] == a
                    ]
                    if hit and hit[0][key] is not None:
                        xs.append(g - 0.4 + bar * (k + 0.5))
                        ys.append(float(hit[0][key]))
                ax.bar(xs, ys, width=bar, color=colour(k), label=a)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xticks(range(len(conds)), conds, fontsize=8)
            ax.grid(alpha=0.3, axis="y")
            if r == 0:
                ax.set_title(f"window [{w[0]:g}, {w[1]:g}] s", fontsize=10)
            if c == 0:
                ax.set_ylabel(label, fontsize=9)
    _shared_legend(fig, axes.ravel(), ncol=min(10, len(algorithms)))
    return save(fig, stem)


def resilience_idleness(
    curves: dict[str, dict[str, np.ndarray]],
    grid: np.ndarray,
    algorithms: list[str],
    failures: dict[str, tuple[float, ...]],
    conditions: list[str],
    stem: Path,
) -> dict[str, Path]:
    """:func:`resilience_figure` saved as PNG and SVG."""
    return save(resilience_figure(curves, grid, algorithms, failures, conditions), stem)
