"""Rendering of an episode's state with matplotlib (Agg): graph, beliefs, idleness, robots, links.

Each vertex is a circle coloured by the team's belief about it (colour bar on the right): the
share of robots holding "anomaly" minus the share holding "no anomaly", from blue (every robot
says no anomaly) to red (every robot says anomaly); grey where most robots are undecided.  Its
size grows with its instantaneous idleness (time since the last visit; the largest vertex is
the most neglected one, its idleness in the legend).  True anomalies get a black ring.  Robots
are squares with their id (under the navground backend: discs of the robot radius to scale,
with the map's walls drawn), in a palette chosen away from the belief colours (no robot looks
like a vertex belief); a green line joins every pair currently within ``comm_range``; the
patrol graph's edges are light grey.  The title names the run (algorithm, map, seed, fidelity)
and gives the time and the team's figures; the legend explains every symbol.
Optional: vertex ids and each robot's radio-range circle.  :func:`record_episode` writes an
episode as a GIF (Pillow, a matplotlib dependency) or MP4 (ffmpeg, when installed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: robot colours: each at least 0.3 (RGB distance) from every colour of the belief map
#: (coolwarm) and from the undecided grey, so robots never read as vertex beliefs
ROBOT_COLOURS = (
    "#000000",
    "#1b9e77",
    "#e6ab02",
    "#ff00ff",
    "#66a61e",
    "#762a83",
    "#ffff33",
    "#00ffcc",
)
BELIEF_CMAP = "coolwarm"
UNDECIDED = (0.8, 0.8, 0.8, 1.0)
LINK = "#2ca02c"


def robot_colour(i: int) -> str:
    """Robot i's colour (cycled)."""
    return ROBOT_COLOURS[i % len(ROBOT_COLOURS)]


def _text_colour(c: str) -> str:
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(c)
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


def belief_scores(beliefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex: 0.5 + (share holding 1 - share holding -1) / 2 (0 = all "no anomaly",
    1 = all "anomaly"), and whether more than half the robots are undecided."""
    b = np.asarray(beliefs)
    score = 0.5 + 0.5 * ((b == 1).mean(axis=0) - (b == -1).mean(axis=0))
    return score, (b == 0).mean(axis=0) > 0.5


class Renderer:
    """Draws a :class:`~patrol_env.sim.core.PatrolSim` to an HxWx3 uint8 array.

    ``config`` is the env's :class:`~patrol_env.config.PatrolConfig` or the simulator's
    :class:`~patrol_env.sim.world_config.WorldConfig`; the drawing reads its world layer.
    ``vertex_ids`` labels the vertices; ``radio_range`` draws each robot's ``comm_range``
    circle; ``algorithm`` and ``seed`` join the map and fidelity in the frame's title.
    """

    def __init__(
        self,
        graph,
        config,
        size_px: tuple[int, int] = (640, 480),
        vertex_ids: bool = False,
        radio_range: bool = False,
        algorithm: str | None = None,
        seed: int | None = None,
    ) -> None:
        from matplotlib import colormaps
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize
        from matplotlib.figure import Figure

        self.graph = graph
        self.config = config
        #: the world config drawn from (a PatrolConfig's ``world``, or the one given)
        self.world = world = getattr(config, "world", config)
        self.vertex_ids = bool(vertex_ids)
        self.radio_range = bool(radio_range)
        run = [algorithm] if algorithm else []
        run.append(f"map {graph.name}")
        if seed is not None:
            run.append(f"seed {seed}")
        run.append(f"fidelity {world.fidelity}")
        #: the first title line: what ran
        self.title = ", ".join(run)
        self.dpi = 80
        pos = graph.pos
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        pad = 0.05 * max(float((hi - lo).max()), 1.0)
        if self.radio_range:
            pad = max(pad, float(world.comm.range))
        self._limits = ((lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad))
        # tight layout: the map box takes the map's aspect inside size_px, bands (in pixels)
        # for the title above, the legend below and the colour bar on the right
        right, bottom, top, left = 115, 62, 40, 6
        aspect = (hi[1] - lo[1] + 2 * pad) / (hi[0] - lo[0] + 2 * pad)
        mw, mh = size_px[0] - right - left, size_px[1] - bottom - top
        if mh / mw > aspect:
            mh = max(160.0, mw * aspect)
        else:
            mw = mh / aspect
        w, h = mw + right + left, mh + bottom + top
        self.fig = Figure(figsize=(w / self.dpi, h / self.dpi), dpi=self.dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((left / w, bottom / h, mw / w, mh / h))
        cax = self.fig.add_axes(
            ((left + mw + 22) / w, (bottom + 0.1 * mh) / h, 12 / w, 0.8 * mh / h)
        )
        self.cmap = colormaps[BELIEF_CMAP]
        bar = self.fig.colorbar(ScalarMappable(Normalize(0, 1), self.cmap), cax=cax)
        bar.set_ticks([0, 0.5, 1], labels=["all: no\nanomaly", "split", "all:\nanomaly"])
        bar.ax.tick_params(labelsize=7)
        bar.set_label("team belief per vertex", fontsize=7)
        self._legend_x = (left + mw / 2) / w
        self._window = None
        self._last: np.ndarray | None = None

    def _legend(self, worst: float) -> None:
        from matplotlib.lines import Line2D

        h = [
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                color=UNDECIDED,
                markeredgecolor="0.4",
                label="most robots undecided",
            ),
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                markerfacecolor="none",
                markeredgecolor="k",
                mew=2,
                markersize=11,
                label="true anomaly",
            ),
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                color="0.6",
                markersize=4,
                label=f"size: idleness (largest {worst:.0f} s)",
            ),
            Line2D(
                [],
                [],
                marker="s",
                ls="",
                color=ROBOT_COLOURS[1],
                markeredgecolor="k",
                label="robot (id)",
            ),
            Line2D([], [], color=LINK, lw=2, label="pair in radio range"),
            Line2D([], [], color="0.8", lw=1.5, label="patrol graph edge"),
        ]
        if self.radio_range:
            h.append(
                Line2D(
                    [], [], color="0.3", ls=":", label=f"radio range {self.world.comm.range:g} m"
                )
            )
        for old in self.fig.legends:
            old.remove()
        self.fig.legend(
            handles=h,
            loc="lower center",
            ncol=3,
            fontsize=7,
            frameon=False,
            bbox_to_anchor=(self._legend_x, 0.0),
        )

    def draw(self, sim) -> np.ndarray:
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Circle

        ax = self.ax
        ax.clear()
        ax.set_aspect("equal", adjustable="box")
        ax.axis("off")
        ax.set_xlim(*self._limits[0])
        ax.set_ylim(*self._limits[1])
        pos = self.graph.pos
        bodies = getattr(sim, "bodies", None)  # the navground backend: walls and robot discs
        if bodies is not None:
            ax.add_collection(
                LineCollection(
                    [((x0, y0), (x1, y1)) for x0, y0, x1, y1 in bodies.walls],
                    colors="0.15",
                    linewidths=0.8,
                    zorder=1,
                )
            )
        ax.add_collection(
            LineCollection(
                [(pos[u], pos[v]) for u, v in self.graph.edges],
                colors="0.8",
                linewidths=1.5,
                zorder=1,
            )
        )
        score, unsure = belief_scores(sim.beliefs)
        colours = self.cmap(score)
        colours[unsure] = UNDECIDED
        idle = np.maximum(0.0, sim.now - np.asarray(sim.last_visit, dtype=float))
        worst = float(idle.max()) if idle.size else 0.0
        sizes = 15 + 165 * (idle / worst if worst > 0 else np.zeros_like(idle))
        ax.scatter(
            pos[:, 0], pos[:, 1], c=colours, s=sizes, zorder=2, edgecolors="0.4", linewidths=0.6
        )
        an = np.flatnonzero(sim.truth)
        if an.size:
            ax.scatter(
                pos[an, 0],
                pos[an, 1],
                s=sizes[an] + 120,
                facecolors="none",
                edgecolors="k",
                lw=2,
                zorder=3,
            )
        if self.vertex_ids:
            for v, (x, y) in enumerate(pos):
                ax.annotate(
                    str(v),
                    (x, y),
                    xytext=(4, 4),
                    textcoords="offset points",
                    fontsize=6,
                    color="0.25",
                    zorder=3,
                )
        xy = np.array([sim.position(i) for i in range(sim.n)])
        r = self.world.comm.range
        links = [
            (xy[i], xy[j])
            for i in range(sim.n)
            for j in range(i + 1, sim.n)
            if np.hypot(*(xy[i] - xy[j])) <= r
        ]
        if links:
            ax.add_collection(LineCollection(links, colors=LINK, linewidths=2, zorder=4))
        for i in range(sim.n):
            c = robot_colour(i)
            if self.radio_range:
                ax.add_patch(
                    Circle(xy[i], r, fill=False, ls=":", lw=1, color=c, alpha=0.8, zorder=4)
                )
            if bodies is not None:  # the body to scale, its id at its centre
                ax.add_patch(
                    Circle(xy[i], self.world.motion.stage_radius, color=c, ec="k", lw=0.8, zorder=5)
                )
            else:
                ax.scatter(*xy[i], color=c, s=110, marker="s", zorder=5, edgecolors="k")
            ax.annotate(
                str(i), xy[i], fontsize=7, ha="center", va="center", color=_text_colour(c), zorder=6
            )
        self._legend(worst)
        m = sim.metrics() if not sim.done else sim.summary()
        ct = m["consensus_time"]
        self.fig.suptitle(
            f"{self.title}\n"
            f"t = {sim.now:.1f} s   F-score {m['f_score']:.3f}   system error "
            f"{m['system_error']:.3f}   full consensus "
            f"{'not yet' if ct is None else f'at {ct:.0f} s'}   exchanges {m['exchanges']}",
            fontsize=9,
            x=self._legend_x,
            y=0.995,
            va="top",
        )
        self.canvas.draw()
        img = np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()
        self._last = img
        return img

    def show(self) -> None:
        """Show the last frame in a window when an interactive backend is available."""
        import matplotlib.pyplot as plt

        if not plt.get_backend().lower().endswith("agg") and plt.get_backend() != "agg":
            if self._window is None:
                self._window = plt.figure("patrol_env")
            self._window.clf()
            self._window.figimage(self._last)
            plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None


def animation_writer(path: str | Path, fps: int):
    """A matplotlib movie writer for ``path``: PillowWriter for ``.gif``, FFMpegWriter for
    ``.mp4`` (needs ffmpeg on PATH); ValueError naming what is wrong otherwise."""
    from matplotlib import animation

    p = Path(path)
    if fps < 1:
        raise ValueError(f"animation fps = {fps}: must be >= 1")
    suffix = p.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError(
                f"animation {str(p)!r}: MP4 needs ffmpeg on PATH (not found); "
                f"use a .gif file name instead"
            )
        return animation.FFMpegWriter(fps=fps)
    raise ValueError(f"animation {str(p)!r}: use a .gif or .mp4 file name")


def record_episode(
    env: Any,
    policy: Any,
    seed: int | None,
    path: str | Path,
    frames: int = 120,
    fps: int = 10,
    size_px: tuple[int, int] = (800, 600),
    vertex_ids: bool = False,
    radio_range: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Run one episode like :func:`patrol_env.rollout` and write ``frames`` frames evenly
    spaced in simulated time (t = 0 to the end) to ``path`` (.gif or .mp4).  Drawing only reads
    the simulator, so the summary is the one ``rollout`` gives for the same seed; its
    ``wall_time`` is the episode's alone, the drawing and writing are ``render_time``
    (seconds).  ``progress``: a tqdm bar (stderr) over the frames."""
    import time

    from patrol_env.rollout import rollout

    if frames < 2:
        raise ValueError(f"animation frames = {frames}: must be >= 2")
    writer = animation_writer(path, fps)
    u = env.unwrapped
    renderer = Renderer(
        u.graph,
        u.config,
        size_px,
        vertex_ids=vertex_ids,
        radio_range=radio_range,
        algorithm=getattr(policy, "name", None),
        seed=seed,
    )
    times = np.linspace(0.0, float(u.config.world.duration), int(frames))
    state = {"next": 0, "drawing": 0.0}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(times), desc="animation", unit="frame", dynamic_ncols=True)

    def on_step(e: Any) -> None:
        sim = e.unwrapped.sim
        t0 = time.perf_counter()
        while state["next"] < len(times) and (sim.now >= times[state["next"]] - 1e-9 or sim.done):
            renderer.draw(sim)
            writer.grab_frame()
            state["next"] += 1
            if bar is not None:
                bar.update(1)
        state["drawing"] += time.perf_counter() - t0

    t_all = time.perf_counter()
    try:
        with writer.saving(renderer.fig, str(path), renderer.dpi):
            summary = rollout(env, policy, seed=seed, on_step=on_step)
            if bar is not None:
                bar.set_postfix_str(f"writing {Path(path).name}")
    finally:
        if bar is not None:
            bar.close()
    summary["wall_time"] -= state["drawing"]  # the episode alone
    summary["render_time"] = time.perf_counter() - t_all - summary["wall_time"]
    summary["animation"] = {"path": str(path), "frames": state["next"], "fps": fps}
    return summary
