"""Live team metrics and the end-of-episode summary of a PatrolSim (a mixin; docs/metrics.md)."""

from __future__ import annotations

import contextlib

import numpy as np

from patrol_env.sim import metrics as M
from patrol_env.sim.motion import arc_at

#: matrices at least this large are decomposed with BLAS limited to one thread: on a loaded
#: 2-core machine OpenBLAS's threads made a 128 x 128 eigvalsh ~10x slower in wall time
_SINGLE_THREAD_FROM = 16
_controller = None


def _one_thread():
    """A context limiting BLAS to one thread (threadpoolctl), or a no-op without it."""
    global _controller
    if _controller is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # optional: without it numpy's default threading stays
            _controller = False
        else:
            _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas") if _controller else contextlib.nullcontext()


def eigvalsh(a: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvalsh`` (stacked matrices too), single-threaded for large matrices."""
    if a.shape[-1] < _SINGLE_THREAD_FROM:
        return np.linalg.eigvalsh(a)
    with _one_thread():
        return np.linalg.eigvalsh(a)


class Readout:
    """Read-outs of the episode state: connectivity, distance, metrics(), summary()."""

    def algebraic_connectivity(self) -> tuple[float, float]:
        """(unnormalised, normalised) algebraic connectivity of the exchange network so far."""
        if self._ac_cache is None and self._n_comp > 1:
            self._ac_cache = (0.0, 0.0)  # disconnected network
        if self._ac_cache is None:
            # connected (union-find above): both Laplacians directly, no connectivity search
            w = self.W.astype(np.float64)
            deg = w.sum(axis=1)
            lap = -w
            lap[self._diag] = deg
            inv = 1.0 / np.sqrt(deg)
            lap_n = lap * inv[:, None] * inv[None, :]
            ev = eigvalsh(lap)
            ev_n = eigvalsh(lap_n)
            self._ac_cache = (max(0.0, float(ev[1])), max(0.0, float(ev_n[1])))
        return self._ac_cache

    def algebraic_connectivity_binary(self) -> float:
        """Algebraic connectivity of the exchange network with 0/1 weights (pair met or not)."""
        if self._n_comp > 1 or self.n < 2:
            return 0.0
        if self._acb_cache is None:
            a = (self.W > 0).astype(np.float64)
            lap = -a
            lap[self._diag] = a.sum(axis=1)
            self._acb_cache = max(0.0, float(eigvalsh(lap)[1]))
        return self._acb_cache

    def leg_distance_done(self, i: int) -> float:
        """Path length covered so far on robot i's current leg (stops cover none)."""
        now = self.now
        if self.travel[i] <= 0 or now <= self.depart[i]:
            return 0.0
        if now >= self.arrival[i]:
            return self.travel[i]
        return arc_at(self.leg_arcs[i], now)

    def interval_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """Per vertex, the sum (s) and the number of the completed revisit intervals so far
        (fresh float arrays; the start vertices' t = 0 counts as a first visit)."""
        return np.array(self._isum, dtype=float), np.array(self._icnt, dtype=float)

    def _complete_cycles(self) -> int:
        """min visit count over vertices (recomputed only after new visits)."""
        k = self.n_visits
        if self._cycles_at != k:
            self._cycles = int(self.visit_count.min())
            self._cycles_at = k
        return self._cycles

    def total_distance(self) -> float:
        """Path length travelled by the whole team so far (completed legs + covered parts)."""
        total = sum(self.distance)
        now = self.now
        for i in range(self.n):
            if self.depart[i] < now < self.arrival[i]:
                total += arc_at(self.leg_arcs[i], now)
        return total

    def metrics(self) -> dict:
        """Live team metrics (docs/metrics.md) at the current time."""
        t = self.now
        tr = self.tracker
        n_int = self._nint
        pooled = self._psum / n_int if n_int else None
        idle = {
            "avg_idleness": self._mean_sum / self._n_with if self._n_with else None,
            # patrolling_sim monitor.cpp: a vertex never revisited counts 0 in the graph mean
            "avg_idleness_monitor": self._mean_sum / self.m,
            "worst_idleness": self._worst if n_int else None,
            "pooled_idleness_mean": pooled,
            "pooled_idleness_std": (
                max(0.0, self._psq / n_int - pooled * pooled) ** 0.5 if n_int else None
            ),
            "vertices_not_revisited": self.m - self._n_with,
            "n_intervals": n_int,
        }
        ac, acn = self.algebraic_connectivity()
        tp, tn, fp, fn, u = tr.totals()
        out = {
            "time": t,
            **idle,
            "time_avg_idleness": (self.idleness_integral(t) / (self.m * t)) if t > 0 else 0.0,
            "instant_idleness": float(t - self._slast / self.m),
            "complete_cycles": self._complete_cycles(),
            "system_error": tr.system_error,
            "time_avg_system_error": tr.time_avg_error(t),
            "f_score": M.f_score_from_counts(tp, tn, fp, fn, u),
            "f_score_quorum": tr.f_score_quorum(),
            "belief_counts": {"tp": tp, "tn": tn, "fp": fp, "fn": fn, "u": u},
            "robots_in_consensus": tr.robots_in_consensus,
            "consensus_time": tr.consensus_time,
            "tp_consensus": tr.tp_consensus(),
            "fp_consensus": tr.fp_consensus(),
            "algebraic_connectivity": ac,
            "algebraic_connectivity_normalized": acn,
            "algebraic_connectivity_binary": self.algebraic_connectivity_binary(),
            "exchanges": self.n_exchanges,
            "exchanges_lost": self.exchanges_lost,
            "interference": int(sum(self.interference)),
            "interference_rate": sum(self.interference) * 3600.0 / t if t > 0 else 0.0,
            "legs_abandoned": int(sum(self.aborted)),
            "meeting_time": self.meeting_time(),
            "meeting_time_per_robot_hour": (
                self.meeting_time() * 3600.0 / (self.n * t) if t > 0 else 0.0
            ),
            "narrow_yields": int(sum(self.blocking.state.yields)),
            "recoveries": int(sum(self.blocking.state.recoveries)),
            "stalls": self.blocking.state.stalls,
            "robots_remaining": self.robots_remaining(),  # sim/failures.py
            "robot_failures": self.robot_failures,
            "messages": int(sum(self.messages_sent)),
            "messages_lost": self.messages_lost,
            "distance": self.total_distance(),
            "decisions": int(sum(self.decisions)),
            "visits": self.n_visits,
            "invalid_actions": self.invalid_actions,
            **self.detection.live(),  # sim/detection.py
        }
        return out

    def meeting_time(self) -> float:
        """Seconds of arrival delay the meetings caused so far, summed over the robots: the
        interference stops, the waits behind a blocking robot (a wait still running counts up
        to now), the yields in narrow passages, the recoveries and the stalls (docs/model.md,
        "Meetings in narrow passages")."""
        now = self.now
        running = 0.0
        for i in range(self.n):  # a running wait counts from where the seconds lost end
            if self.blocking.state.blocked_by[i] >= 0:
                since = max(self.blocking.state.block_since[i], self.blocking.state.lost_to[i])
                if now > since:
                    running += now - since
        return float(sum(self.blocking.state.lost) + running)

    def summary(self) -> dict:
        """End-of-episode summary: the live metrics plus per-vertex / per-robot detail."""
        out = self.metrics()
        out.update(
            M.summarize_intervals(
                self._isum, self._icnt, self._worst, self._psum, self._psq, self._nint
            )
        )
        tr = self.tracker
        fpt = tr.first_positive
        out["anomalies"] = list(self.anomalies)
        out["tp_consensus_time"] = min(
            (float(fpt[v]) for v in self.anomalies if not np.isnan(fpt[v])), default=None
        )
        out["fp_consensus_first_times"] = {
            int(v): float(fpt[v])
            for v in range(self.m)
            if self.truth[v] == 0 and not np.isnan(fpt[v])
        }
        out["interference_per_robot"] = list(self.interference)
        out["decisions_per_robot"] = list(self.decisions)
        out["vertex_mean_interval"] = [
            (s / c if c else None) for s, c in zip(self._isum, self._icnt)
        ]
        out["quorum"] = self.q
        out.update(self.detection.summary(self.now))  # detection metrics (sim/detection.py)
        return out
