"""Rendering of an episode's state with matplotlib (Agg): graph, robots, beliefs, live links.

Vertices are coloured by the team's belief: the fraction of robots holding "anomaly" (red) versus
"no anomaly" (blue), grey where most are uncertain; anomalous vertices get a black ring.  Robots
are coloured dots with their id; a line joins every pair currently within ``comm_range``.
"""

from __future__ import annotations

import numpy as np


class Renderer:
    """Draws a :class:`~patrol_env.sim.core.PatrolSim` to an HxWx3 uint8 array."""

    def __init__(self, graph, config, size_px: tuple[int, int] = (640, 480)) -> None:
        import matplotlib
        from matplotlib.figure import Figure

        self.graph = graph
        self.config = config
        self._matplotlib = matplotlib
        self.fig = Figure(figsize=(size_px[0] / 80, size_px[1] / 80), dpi=80)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.02, 0.02, 0.96, 0.90))
        self._window = None

    def draw(self, sim) -> np.ndarray:
        from matplotlib import colormaps

        ax = self.ax
        ax.clear()
        ax.set_aspect("equal")
        ax.axis("off")
        pos = self.graph.pos
        for u, v in self.graph.edges:
            ax.plot(pos[[u, v], 0], pos[[u, v], 1], color="0.75", lw=1.5, zorder=1)
        b = sim.beliefs
        ones = (b == 1).mean(axis=0)
        zeros = (b == -1).mean(axis=0)
        score = 0.5 + 0.5 * (ones - zeros)  # 0 = all "no anomaly", 1 = all "anomaly"
        cmap = colormaps["coolwarm"]
        colors = cmap(score)
        unsure = (b == 0).mean(axis=0) > 0.5
        colors[unsure] = (0.8, 0.8, 0.8, 1.0)
        ax.scatter(pos[:, 0], pos[:, 1], c=colors, s=60, zorder=2, edgecolors="0.4")
        an = np.flatnonzero(sim.truth)
        if an.size:
            ax.scatter(pos[an, 0], pos[an, 1], s=180, facecolors="none", edgecolors="k", lw=2,
                       zorder=3)
        xy = np.array([sim.position(i) for i in range(sim.n)])
        r = self.config.comm_range
        for i in range(sim.n):
            for j in range(i + 1, sim.n):
                if np.hypot(*(xy[i] - xy[j])) <= r:
                    ax.plot(xy[[i, j], 0], xy[[i, j], 1], color="tab:green", lw=2, zorder=4)
        tab = colormaps["tab10"]
        ax.scatter(xy[:, 0], xy[:, 1], c=[tab(i % 10) for i in range(sim.n)], s=90, marker="s",
                   zorder=5, edgecolors="k")
        for i in range(sim.n):
            ax.annotate(str(i), xy[i], fontsize=7, ha="center", va="center", color="w", zorder=6)
        m = sim.metrics() if not sim.done else sim.summary()
        ct = m["consensus_time"]
        self.fig.suptitle(
            f"t = {sim.now:7.1f} s   F = {m['f_score']:.3f}   E = {m['system_error']:.3f}   "
            f"consensus = {'-' if ct is None else f'{ct:.0f} s'}   exchanges = {m['exchanges']}",
            fontsize=9)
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
