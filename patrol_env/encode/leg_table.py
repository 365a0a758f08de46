"""Where B simulators' travelling robots are on their edges, in whole-array numpy operations.

:class:`LegTable` keeps, per robot, its current leg as a row of padded arrays (the leg's
cumulative lengths and, per stretch, the edge's ends, its cost and the offset of a leg that
starts from a rest point on an edge) and its covered-path pieces, refreshed only for the
robots whose leg or pieces changed since the last step (the simulator assigns a new object
whenever it changes either).  Legs of the same route share their row.  The result is that of
:func:`patrol_env.encode.snapshot.robot_edge` robot by robot, float for float: the same
operations in the same order, on arrays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: shared route rows kept before the table is emptied and rebuilt (bounds its memory)
MAX_ROUTES = 4096


class LegTable:
    """Per-robot leg rows of B simulators with n robots each (made once per env).

    ``min_robots``: the fewest travelling robots for which :class:`~patrol_env.encode.Snapshot`
    uses the table; with fewer, a Python loop over them costs less than the table's fixed
    numpy work (measured on cumberland: about even at 100 robots, the table 25-30 % less of
    the snapshot's time at 380).  The rows are compared by identity when used, so the steps
    that skip the table need no bookkeeping."""

    def __init__(self, min_robots: int = 200) -> None:
        self.min_robots = min_robots
        self._shape: tuple[int, int] | None = None

    def _clear(self, B: int, n: int) -> None:
        self._shape = (B, n)
        self._width = 2  # padded cumulative-length columns
        self._rows = 0
        self._routes: dict[int, tuple[object, int]] = {}  # id(cum) -> (cum, row)
        self._cum = np.full((16, 2), np.inf)
        self._a = np.zeros((16, 1), dtype=np.intp)
        self._b = np.zeros((16, 1), dtype=np.intp)
        self._off = np.zeros((16, 1))
        self._cost = np.zeros((16, 1))
        self._last = np.zeros(16, dtype=np.intp)
        self.row = np.zeros((B, n), dtype=np.intp)
        #: covered-path piece of each robot: t0, t1, s0, s1; ``pieces`` its number of pieces
        self.arc = np.zeros((B, n, 4))
        self.pieces = np.zeros((B, n), dtype=np.intp)
        self._legs: list[list] = [[None] * n for _ in range(B)]
        self._arcs: list[list] = [[None] * n for _ in range(B)]

    def _grow(self, rows: int, width: int) -> None:
        """Room for ``rows`` rows of ``width`` cumulative lengths (stretches ``width - 1``)."""
        R, W = self._cum.shape
        if rows <= R and width <= W:
            return
        R2, W2 = max(R, 2 * rows), max(W, width)
        cum = np.full((R2, W2), np.inf)
        cum[:R, :W] = self._cum
        self._cum = cum
        for name, dtype in (("_a", np.intp), ("_b", np.intp), ("_off", float), ("_cost", float)):
            old = getattr(self, name)
            new = np.zeros((R2, W2 - 1), dtype=dtype)
            new[:R, : W - 1] = old
            setattr(self, name, new)
        last = np.zeros(R2, dtype=np.intp)
        last[:R] = self._last
        self._last = last
        self._width = W2

    def _route_row(self, leg, edge0, cost: np.ndarray) -> int:
        """The row of leg ``(vertices, cumulative lengths)``: shared by route unless the leg
        starts from a rest point (negative first vertex: its first stretch is ``edge0``)."""
        verts, cum = leg
        rest = verts[0] < 0
        if not rest:
            hit = self._routes.get(id(cum))
            if hit is not None and hit[0] is cum:
                return hit[1]
        r = self._rows
        self._grow(r + 1, len(cum))
        self._rows = r + 1
        L = len(cum)
        self._cum[r, :L] = cum
        self._cum[r, L:] = np.inf
        S = len(verts) - 1
        a, b = verts[:-1], verts[1:]
        off = [0.0] * S
        if rest:
            a, b = list(a), list(b)
            a[0], b[0], off[0] = edge0
        self._a[r, :S] = a
        self._b[r, :S] = b
        self._off[r, :S] = off
        self._cost[r, :S] = [cost.item(x, y) for x, y in zip(a, b)]
        self._last[r] = S - 1
        if not rest:
            self._routes[id(cum)] = (cum, r)
        return r

    def refresh(self, sims: Sequence) -> None:
        """Bring the rows up to date with ``sims`` (B simulators of one shape) now."""
        B, n = len(sims), sims[0].n
        if self._shape != (B, n) or self._rows > MAX_ROUTES:
            self._clear(B, n)
        robots = range(n)
        for k, sim in enumerate(sims):
            legs, seen = sim.leg, self._legs[k]
            changed = [i for i, x, y in zip(robots, legs, seen) if x is not y]
            if changed:
                seen[:] = legs
                cost, edge0, row = sim.graph.cost, sim.leg_edge0, self.row[k]
                for i in changed:
                    leg = legs[i]
                    row[i] = self._route_row(leg, edge0[i], cost) if len(leg[0]) >= 2 else -1
            arcs, seen = sim.robots.leg_arcs, self._arcs[k]
            changed = [i for i, x, y in zip(robots, arcs, seen) if x is not y]
            if changed:
                seen[:] = arcs
                pieces, arc = self.pieces[k], self.arc[k]
                for i in changed:
                    a = arcs[i]
                    pieces[i] = len(a)
                    if len(a) == 1:
                        arc[i] = a[0]

    def locate(
        self, sims: Sequence, now: np.ndarray, depart: np.ndarray, ks: np.ndarray, rs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
        """(edge start, edge end, progress) of the travelling robots ``(ks, rs)`` (on a leg
        with a positive length, ``depart <= now < arrival``) after :meth:`refresh`, and the
        positions among them of the robots whose leg has no stretch (left to the caller)."""
        t = now[ks]
        # the covered path length (Readout.leg_distance_done, arc_at of one piece)
        t0, t1, s0, s1 = self.arc[ks, rs].T
        span = t1 - t0
        frac = np.divide(t - t0, span, out=np.ones_like(t), where=span > 0.0)
        d = np.where(t <= t0, s0, np.where(t <= t1, s0 + (s1 - s0) * frac, s1))
        d[t <= depart[ks, rs]] = 0.0
        row = self.row[ks, rs]
        odd = np.flatnonzero((self.pieces[ks, rs] != 1) | (row < 0))
        for j in odd.tolist():  # several pieces (stops, pauses) or no stretch: robot by robot
            d[j] = sims[ks[j]].leg_distance_done(int(rs[j]))
        no_stretch = np.flatnonzero(row < 0).tolist()
        row = np.maximum(row, 0)
        cum = self._cum[row]
        k = (cum <= d[:, None]).sum(axis=1) - 1
        last = self._last[row]
        k = np.where(k < 0, 0, np.where(k > last, last, k))
        c = self._cost[row, k]
        prog = np.divide(
            self._off[row, k] + d - cum[np.arange(len(k)), k],
            c,
            out=np.zeros_like(c),
            where=c > 0.0,
        )
        prog = np.where(prog > 0.0, np.where(prog > 1.0, 1.0, prog), 0.0)
        return self._a[row, k], self._b[row, k], prog, no_stretch
