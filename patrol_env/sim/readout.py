"""Live team metrics and the end-of-episode summary (PatrolSim's ``readout``; docs/metrics.md)."""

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
    """Read-outs of the episode state: connectivity, distance, metrics(), summary(); the
    ``readout`` part of PatrolSim (it keeps only caches: sim/state.py ``Pairs``)."""

    def __init__(self, n: int, m: int, q: int) -> None:
        self.n, self.m, self.q = n, m, q
        self._diag = np.diag_indices(n)

    def handles(self) -> dict:
        return {}

    def listens(self) -> dict:
        return {}

    def start(self, events, world, robots, pairs, visits, blocking, failures, channel) -> None:
        """A new episode's state (sim/state.py) and the mechanisms' states it reads (blocking,
        failures, channel)."""
        self.ev, self.world, self.rob, self.pairs, self.vis = events, world, robots, pairs, visits
        self.blk, self.fst, self.chan = blocking, failures, channel

    def algebraic_connectivity(self) -> tuple[float, float]:
        """(unnormalised, normalised) algebraic connectivity of the exchange network so far."""
        pairs = self.pairs
        if pairs.ac_cache is None and pairs.n_comp > 1:
            pairs.ac_cache = (0.0, 0.0)  # disconnected network
        if pairs.ac_cache is None:
            # connected (union-find above): both Laplacians directly, no connectivity search
            w = pairs.W.astype(np.float64)
            deg = w.sum(axis=1)
            lap = -w
            lap[self._diag] = deg
            inv = 1.0 / np.sqrt(deg)
            lap_n = lap * inv[:, None] * inv[None, :]
            ev = eigvalsh(lap)
            ev_n = eigvalsh(lap_n)
            pairs.ac_cache = (max(0.0, float(ev[1])), max(0.0, float(ev_n[1])))
        return pairs.ac_cache

    def algebraic_connectivity_binary(self) -> float:
        """Algebraic connectivity of the exchange network with 0/1 weights (pair met or not)."""
        pairs = self.pairs
        if pairs.n_comp > 1 or self.n < 2:
            return 0.0
        if pairs.acb_cache is None:
            a = (pairs.W > 0).astype(np.float64)
            lap = -a
            lap[self._diag] = a.sum(axis=1)
            pairs.acb_cache = max(0.0, float(eigvalsh(lap)[1]))
        return pairs.acb_cache

    def leg_distance_done(self, i: int) -> float:
        """Path length covered so far on robot i's current leg (stops cover none)."""
        rob = self.rob
        now = self.ev.now
        if rob.travel[i] <= 0 or now <= rob.depart[i]:
            return 0.0
        if now >= rob.arrival[i]:
            return rob.travel[i]
        return arc_at(rob.leg_arcs[i], now)

    def interval_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """Per vertex, the sum (s) and the number of the completed revisit intervals so far
        (fresh float arrays; the start vertices' t = 0 counts as a first visit)."""
        vis = self.vis
        return np.array(vis.isum, dtype=float), np.array(vis.icnt, dtype=float)

    def _complete_cycles(self) -> int:
        """min visit count over vertices (recomputed only after new visits)."""
        vis = self.vis
        k = vis.n_visits
        if vis.cycles_at != k:
            vis.cycles = int(vis.visit_count.min())
            vis.cycles_at = k
        return vis.cycles

    def total_distance(self) -> float:
        """Path length travelled by the whole team so far (completed legs + covered parts)."""
        rob = self.rob
        total = sum(rob.distance)
        now = self.ev.now
        for i in range(self.n):
            if rob.depart[i] < now < rob.arrival[i]:
                total += arc_at(rob.leg_arcs[i], now)
        return total

    def metrics(self) -> dict:
        """Live team metrics (docs/metrics.md) at the current time."""
        world = self.world
        pairs = self.pairs
        blk = self.blk
        rob = self.rob
        vis = self.vis
        t = self.ev.now
        tr = world.tracker
        n_int = vis.nint
        pooled = vis.psum / n_int if n_int else None
        idle = {
            "avg_idleness": vis.mean_sum / vis.n_with if vis.n_with else None,
            # patrolling_sim monitor.cpp: a vertex never revisited counts 0 in the graph mean
            "avg_idleness_monitor": vis.mean_sum / self.m,
            "worst_idleness": vis.worst if n_int else None,
            "pooled_idleness_mean": pooled,
            "pooled_idleness_std": (
                max(0.0, vis.psq / n_int - pooled * pooled) ** 0.5 if n_int else None
            ),
            "vertices_not_revisited": self.m - vis.n_with,
            "n_intervals": n_int,
        }
        ac, acn = self.algebraic_connectivity()
        meeting = self.meeting_time()
        tp, tn, fp, fn, u = tr.totals()
        out = {
            "time": t,
            **idle,
            "time_avg_idleness": (vis.idleness_integral(t) / (self.m * t)) if t > 0 else 0.0,
            "instant_idleness": float(t - vis.slast / self.m),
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
            "exchanges": pairs.n_exchanges,
            "exchanges_lost": self.chan.exchanges_lost,
            "interference": int(sum(rob.interference)),
            "interference_rate": sum(rob.interference) * 3600.0 / t if t > 0 else 0.0,
            "legs_abandoned": int(sum(rob.aborted)),
            "meeting_time": meeting,
            "meeting_time_per_robot_hour": (meeting * 3600.0 / (self.n * t) if t > 0 else 0.0),
            "narrow_yields": int(sum(blk.yields)),
            "recoveries": int(sum(blk.recoveries)),
            "stalls": blk.stalls,
            "robots_remaining": sum(self.fst.alive),  # sim/failures.py
            "robot_failures": self.fst.robot_failures,
            "messages": int(sum(rob.messages_sent)),
            "messages_lost": self.chan.messages_lost,
            "distance": self.total_distance(),
            "decisions": int(sum(rob.decisions)),
            "visits": vis.n_visits,
            "invalid_actions": world.invalid_actions,
            **world.detection.live(),  # sim/detection.py
        }
        return out

    def meeting_time(self) -> float:
        """Seconds of arrival delay the meetings caused so far, summed over the robots: the
        interference stops, the waits behind a blocking robot (a wait still running counts up
        to now), the yields in narrow passages, the recoveries and the stalls (docs/model.md,
        "Meetings in narrow passages")."""
        blk = self.blk
        now = self.ev.now
        running = 0.0
        for i in range(self.n):  # a running wait counts from where the seconds lost end
            if blk.blocked_by[i] >= 0:
                since = max(blk.block_since[i], blk.lost_to[i])
                if now > since:
                    running += now - since
        return float(sum(blk.lost) + running)

    def summary(self) -> dict:
        """End-of-episode summary: the live metrics plus per-vertex / per-robot detail."""
        world = self.world
        rob = self.rob
        vis = self.vis
        out = self.metrics()
        out.update(
            M.summarize_intervals(vis.isum, vis.icnt, vis.worst, vis.psum, vis.psq, vis.nint)
        )
        tr = world.tracker
        fpt = tr.first_positive
        out["anomalies"] = list(world.anomalies)
        out["tp_consensus_time"] = min(
            (float(fpt[v]) for v in world.anomalies if not np.isnan(fpt[v])), default=None
        )
        out["fp_consensus_first_times"] = {
            int(v): float(fpt[v])
            for v in range(self.m)
            if world.truth[v] == 0 and not np.isnan(fpt[v])
        }
        out["interference_per_robot"] = list(rob.interference)
        out["decisions_per_robot"] = list(rob.decisions)
        out["vertex_mean_interval"] = [(s / c if c else None) for s, c in zip(vis.isum, vis.icnt)]
        out["quorum"] = self.q
        out.update(world.detection.summary(self.ev.now))  # detection metrics (sim/detection.py)
        return out
