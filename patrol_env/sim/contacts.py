"""Exact contact search between robot pairs, and the interference pause (a mixin of PatrolSim).

For each pair the first belief exchange (distance <= ``comm_range`` after the pair's timeout) and
the first interference (distance <= ``interference_distance`` while the higher-id robot moves,
after its cooldown) are searched in closed form on ``[now, min(T_i, T_j)]`` with
:func:`~patrol_env.sim.motion.first_contact`.  A pair is searched again whenever one of its plans
changes; pending events of the pair are invalidated by a version number.
"""

from __future__ import annotations

from patrol_env.sim.events import ARRIVE, EXCH, INTF, PASS
from patrol_env.sim.motion import INF, first_contact, insert_pause


class ContactSearch:
    """Pair search, refresh of changed plans, interference pauses (state lives on PatrolSim)."""

    def _search_pair(self, i: int, j: int) -> None:
        """(Re)search the first exchange and interference of pair i < j from now on.

        Pending events of the pair are invalidated (version bump).  A pair whose plans' bounding
        boxes are farther apart than both ranges cannot meet before either robot re-plans, so it
        is skipped after the bump (and the bump itself is skipped when nothing is pending).
        """
        cfg = self.cfg
        bi, bj = self.boxes[i], self.boxes[j]
        gap = max(bi[0] - bj[1], bj[0] - bi[1], bi[2] - bj[3], bj[2] - bi[3])
        pending = self._pair_pending[i]
        if gap > self._reach:
            if pending[j]:
                self.pair_version[i][j] += 1
                pending[j] = 0
            return
        pv = self.pair_version[i][j] + 1
        self.pair_version[i][j] = pv
        pending[j] = 0
        now = self.now
        hi = min(self.arrival[i], self.arrival[j], cfg.duration)
        if hi < now:
            return
        if gap <= cfg.comm_range:
            lo = max(now, self.last_exchange[i][j] + cfg.comm_timeout)
            if lo <= hi:
                tc = first_contact(self.plan[i], self.plan[j], lo, hi, self.r2)
                if tc is not None:
                    self._push(tc, EXCH, i, j, pv)
                    pending[j] += 1
        if cfg.interference and gap <= cfg.interference_distance:
            lo = max(now, self.last_pause[j] + cfg.interference_cooldown)
            if lo <= hi:
                tc = first_contact(self.plan[j], self.plan[i], lo, hi, self.d2, moving_only=True)
                if tc is not None:
                    self._push(tc, INTF, j, i, pv)
                    pending[j] += 1

    def _refresh(self) -> None:
        """Search again every pair that involves a robot whose plan changed."""
        dirty = self._dirty
        if not dirty:
            return
        n = self.n
        search = self._search_pair
        if len(dirty) == 1:
            d = dirty.pop()
            for k in range(d):
                search(k, d)
            for k in range(d + 1, n):
                search(d, k)
            return
        pairs = sorted({(min(d, k), max(d, k)) for d in dirty for k in range(n) if k != d})
        for i, j in pairs:
            search(i, j)
        dirty.clear()

    def _pause(self, h: int, t: float) -> None:
        """Interference: robot h stops for ``interference_pause`` seconds at time t."""
        if t >= self.arrival[h] or t < self.depart[h]:
            return
        pause = self.cfg.interference_pause
        self.plan[h] = insert_pause(self.plan[h], t, pause)
        self.arrival[h] += pause
        self.last_pause[h] = t
        self.leg_pauses[h].append(t)
        self.interference[h] += 1
        self.version[h] += 1
        ver = self.version[h]
        # re-issue the remaining pass events and the arrival with the shifted times
        verts, cum = self.leg[h]
        for k in range(1, len(verts) - 1):
            tk = self._reach_time(h, cum[k])
            if tk > t:
                self._push(tk, PASS, h, verts[k], ver)
        self._push(self.arrival[h], ARRIVE, h, self.goal[h], ver)
        self._dirty.add(h)

    def _reach_time(self, i: int, arc: float) -> float:
        """Time robot i reaches arc length ``arc`` of its current leg (pauses included)."""
        total = self.travel[i]
        moving = [p for p in self.plan[i] if (p[4] != 0.0 or p[5] != 0.0) and p[1] < INF]
        span = sum(p[1] - p[0] for p in moving)
        if total <= 0 or span <= 0:
            return self.arrival[i]
        need = span * arc / total
        for p in moving:
            d = p[1] - p[0]
            if need <= d + 1e-12:
                return p[0] + min(need, d)
            need -= d
        return self.arrival[i]
