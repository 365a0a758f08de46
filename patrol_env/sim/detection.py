"""Detection metrics per anomaly episode (docs/metrics.md, Detection).

An *anomaly episode* is a maximal interval during which one vertex is anomalous (S*(v) = 1): it
starts at the onset (t = 0 for an anomaly present from the start) and ends when the anomaly
disappears (or moves away), or is still open at the end of the simulation.  The tracker is fed
by three hooks of the simulator: every sensor reading (:meth:`reading`), every change of the
positive consensus of a vertex (>= q robots hold 1; :meth:`consensus`, called by the
:class:`~patrol_env.sim.metrics.BeliefTracker`) and every change of the ground truth
(:meth:`truth`).  Per episode it records, relative to the onset:

``reading``     time to the first correct reading (a reading 1 at v while v is anomalous);
``consensus``   time to TP consensus at v (0 when consensus was already held at the onset);
``lost``        for an episode that ended while positive consensus at v was held
                (``held_at_end``): the time from its end until that consensus was lost (None
                while still held, or when the anomaly came back first: "pending").

A *false alarm* is a transition into positive consensus at a vertex that is not anomalous at
that moment (stale consensus after an anomaly ends is measured by ``lost``, not counted again).
Times not reached are None (right-censored by the end of the episode); the scalar summaries
report the fraction reached and the mean over those reached, so both must be read together.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class DetectionTracker:
    """Per-episode detection times and false alarms (see the module docstring)."""

    def __init__(self, truth: np.ndarray, t: float = 0.0) -> None:
        self.episodes: list[dict[str, Any]] = []
        self.open: dict[int, int] = {}  # anomalous vertex -> its episode index
        self.lingering: dict[int, int] = {}  # ended episode still holding consensus
        self.held: set[int] = set()  # vertices with positive consensus now
        self.false_alarm_log: list[tuple[float, int]] = []
        self.truth_log: list[tuple[float, int, int]] = []
        self.n_reading = 0
        self.n_consensus = 0
        for v in np.flatnonzero(truth):
            self._change(t, int(v), 1)

    # -- hooks ---------------------------------------------------------------------------------
    def reading(self, t: float, v: int, value: int) -> None:
        """A sensor reading ``value`` (0/1) of vertex v at time t."""
        if value and v in self.open:
            ep = self.episodes[self.open[v]]
            if ep["reading"] is None:
                ep["reading"] = t - ep["onset"]
                self.n_reading += 1

    def consensus(self, t: float, v: int, up: bool) -> None:
        """Positive consensus at v began (``up``) or ended at time t."""
        if up:
            self.held.add(v)
            if v in self.open:
                ep = self.episodes[self.open[v]]
                if ep["consensus"] is None:
                    ep["consensus"] = t - ep["onset"]
                    self.n_consensus += 1
            else:
                self.false_alarm_log.append((t, v))
        else:
            self.held.discard(v)
            k = self.lingering.pop(v, None)
            if k is not None:
                self.episodes[k]["lost"] = t - self.episodes[k]["end"]

    def truth(self, t: float, truth: np.ndarray) -> None:
        """The ground truth is now ``truth``: record the vertices that changed."""
        now = {int(v) for v in np.flatnonzero(truth)}
        for v in sorted(set(self.open) - now):
            self._change(t, v, 0)
        for v in sorted(now - set(self.open)):
            self._change(t, v, 1)

    def _change(self, t: float, v: int, on: int) -> None:
        self.truth_log.append((t, v, on))
        if on:
            self.lingering.pop(v, None)  # its previous episode's consensus never ended
            held = v in self.held
            self.open[v] = len(self.episodes)
            self.episodes.append(
                {
                    "vertex": v,
                    "onset": t,
                    "end": None,
                    "reading": None,
                    "consensus": 0.0 if held else None,
                    "lost": None,
                    "held_at_end": None,
                }
            )
            self.n_consensus += int(held)
        else:
            k = self.open.pop(v)
            self.episodes[k]["end"] = t
            self.episodes[k]["held_at_end"] = v in self.held
            if v in self.held:
                self.lingering[v] = k

    # -- read-outs -----------------------------------------------------------------------------
    def live(self) -> dict[str, int]:
        """Cheap counters for the live metrics."""
        return {
            "anomaly_onsets": len(self.episodes),
            "detected_by_reading": self.n_reading,
            "detected_by_consensus": self.n_consensus,
            "false_alarms": len(self.false_alarm_log),
        }

    def summary(self, duration: float) -> dict[str, Any]:
        """Scalar detection figures plus the per-episode records and the truth log."""
        eps = self.episodes
        out: dict[str, Any] = dict(self.live())
        for key, name in (("reading", "detect_reading"), ("consensus", "detect_consensus")):
            got = [e[key] for e in eps if e[key] is not None]
            out[f"{name}_fraction"] = len(got) / len(eps) if eps else None
            out[f"{name}_time"] = float(np.mean(got)) if got else None
        ended = [e for e in eps if e["held_at_end"]]
        lost = [e["lost"] for e in ended if e["lost"] is not None]
        out["stale_consensus_episodes"] = len(ended)
        out["consensus_loss_time"] = float(np.mean(lost)) if lost else None
        out["consensus_loss_pending"] = len(ended) - len(lost)
        out["false_alarm_rate"] = len(self.false_alarm_log) * 3600.0 / duration if duration else 0.0
        out["anomaly_episodes"] = [dict(e) for e in eps]
        out["truth_changes"] = [list(c) for c in self.truth_log]
        out["false_alarm_log"] = [list(c) for c in self.false_alarm_log]
        return out


__all__ = ["DetectionTracker"]
