"""The metrics registry: every team metric's name, label, unit, direction and definition.

One entry per key of the live metrics (``PatrolSim.metrics()``, also the env infos' floats)
and of the end-of-episode summary (``PatrolSim.summary()``); docs/metrics.md explains them at
length.  The run summary printed by the command line, ``evaluate``'s table, the study tables and
the report read their labels, units and directions from here, so a new metric is one entry
below plus its computation (in ``metrics.py`` / ``readout.py`` or ``detection.py``);
``tests/test_metric_registry.py`` fails while a computed metric has no entry.

``better`` is ``"lower"``, ``"higher"`` or ``None`` (a count or a setting with no direction).
``where`` is ``"live"`` (in ``metrics()`` and every ``summary()``) or ``"summary"`` (only at the
end).  ``brief`` marks the metrics the command line prints after a run.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    """One team metric (module docstring)."""

    key: str
    label: str
    unit: str
    better: str | None
    definition: str
    where: str = "live"
    brief: bool = False

    @property
    def heading(self) -> str:
        """``label (unit)``, or the label alone when the metric has no unit."""
        return f"{self.label} ({self.unit})" if self.unit else self.label

    @property
    def higher_is_better(self) -> bool:
        return self.better == "higher"


def _m(key, label, unit, better, definition, where="live", brief=False) -> Metric:
    return Metric(key, label, unit, better, definition, where, brief)


_ENTRIES = (
    _m("time", "time", "s", None, "simulated time", brief=True),
    # idleness
    _m(
        "avg_idleness",
        "avg idleness",
        "s",
        "lower",
        "mean over revisited vertices of each vertex's mean revisit interval",
        brief=True,
    ),
    _m(
        "avg_idleness_monitor",
        "monitor avg idleness",
        "s",
        "lower",
        "the reference monitor's graph average: per-vertex mean intervals over all vertices, "
        "0 for a vertex never revisited",
    ),
    _m(
        "worst_idleness",
        "worst idleness",
        "s",
        "lower",
        "the longest completed revisit interval",
        brief=True,
    ),
    _m(
        "pooled_idleness_mean",
        "pooled idleness mean",
        "s",
        "lower",
        "mean of every revisit interval pooled",
        brief=True,
    ),
    _m(
        "pooled_idleness_std",
        "pooled idleness sd",
        "s",
        None,
        "population standard deviation of every revisit interval pooled",
        brief=True,
    ),
    _m(
        "vertices_not_revisited",
        "vertices not revisited",
        "",
        "lower",
        "vertices with no completed revisit interval",
        brief=True,
    ),
    _m("n_intervals", "revisit intervals", "", None, "completed revisit intervals"),
    _m(
        "time_avg_idleness",
        "time-avg idleness",
        "s",
        "lower",
        "time average of the mean instantaneous idleness t - last_visit(v)",
        brief=True,
    ),
    _m(
        "instant_idleness",
        "instantaneous idleness",
        "s",
        "lower",
        "the mean instantaneous idleness now",
    ),
    _m(
        "longest_gap",
        "longest gap",
        "s",
        "lower",
        "the longest time any vertex went unvisited, gaps still open included",
    ),
    _m(
        "complete_cycles",
        "complete cycles",
        "",
        "higher",
        "min over vertices of the visit count",
        brief=True,
    ),
    # perception
    _m(
        "system_error",
        "system error",
        "",
        "lower",
        "mean absolute difference between the robots' beliefs and the true state",
        brief=True,
    ),
    _m(
        "time_avg_system_error",
        "time-avg system error",
        "",
        "lower",
        "time average of the system error",
        brief=True,
    ),
    _m(
        "f_score",
        "F-score",
        "",
        "higher",
        "F-score of the n x m beliefs (u counts half)",
        brief=True,
    ),
    _m(
        "f_score_quorum",
        "quorum F-score",
        "",
        "higher",
        "F-score of the m quorum labels (>= q robots agree, else undecided)",
        brief=True,
    ),
    _m(
        "robots_in_consensus",
        "robots in consensus",
        "",
        "higher",
        "robots whose whole belief vector equals the true state",
    ),
    _m(
        "consensus_time",
        "time to full consensus",
        "s",
        "lower",
        "first time at least q robots (quorum_fraction, 85 %) hold the true state on every vertex",
        brief=True,
    ),
    _m(
        "tp_consensus",
        "TP consensus",
        "",
        "higher",
        "anomalous vertices with positive consensus (>= q robots hold 1) now",
        brief=True,
    ),
    _m(
        "fp_consensus",
        "FP consensus",
        "",
        "lower",
        "non-anomalous vertices with positive consensus now",
        brief=True,
    ),
    _m(
        "tp_consensus_time",
        "time to first anomaly consensus",
        "s",
        "lower",
        "first time at least q robots hold 1 on an anomalous vertex (TP consensus)",
        where="summary",
    ),
    _m(
        "quorum",
        "quorum q",
        "",
        None,
        "robots needed for consensus: ceil(quorum_fraction n)",
        where="summary",
    ),
    # exchange network
    _m(
        "algebraic_connectivity",
        "algebraic connectivity",
        "",
        "higher",
        "second-smallest eigenvalue of the exchange network's Laplacian",
        brief=True,
    ),
    _m(
        "algebraic_connectivity_normalized",
        "normalised algebraic connectivity",
        "",
        "higher",
        "the same for the normalised Laplacian",
        brief=True,
    ),
    _m(
        "algebraic_connectivity_binary",
        "binary algebraic connectivity",
        "",
        "higher",
        "the same with 0/1 weights (a pair exchanged at least once)",
    ),
    _m("exchanges", "exchanges", "", None, "pairwise belief exchanges", brief=True),
    _m(
        "exchanges_lost",
        "exchanges lost",
        "",
        "lower",
        "belief-exchange attempts lost by exchange loss or the radio model (not in exchanges)",
    ),
    # motion and coordination
    _m("interference", "interference", "", "lower", "interference pauses", brief=True),
    _m(
        "interference_rate",
        "interference rate",
        "1/h",
        "lower",
        "interference pauses per hour of simulated time",
    ),
    _m(
        "legs_abandoned",
        "legs abandoned",
        "",
        "lower",
        "legs abandoned after the resends (interference stops and recoveries) or a stall",
    ),
    # meetings in narrow passages (docs/model.md, "Meetings in narrow passages")
    _m(
        "meeting_time",
        "time lost to meetings",
        "s",
        "lower",
        "seconds of the robots' arrival delay caused by meetings within the episode, each "
        "second of a robot once",
    ),
    _m(
        "meeting_time_per_robot_hour",
        "time lost per robot-hour",
        "s",
        "lower",
        "meeting_time * 3600 / (n t): seconds lost per robot-hour",
    ),
    _m(
        "narrow_yields",
        "narrow-passage yields",
        "",
        "lower",
        "head-on meetings in a single-lane passage where one robot backed out",
    ),
    _m(
        "recoveries",
        "recoveries",
        "",
        "lower",
        "goals aborted by move_base's recovery behaviours on a long block",
    ),
    _m("stalls", "stalls", "", "lower", "collisions that stalled both robots"),
    # robot failures (docs/model.md, "Robot failures")
    _m(
        "robots_remaining",
        "robots remaining",
        "",
        "higher",
        "robots working (not failed) now",
    ),
    _m(
        "robot_failures",
        "robot failures",
        "",
        "lower",
        "robot failures so far (a robot that fails again after a recovery counts again)",
    ),
    _m("messages", "messages", "", None, "coordination messages declared by the policy"),
    _m(
        "messages_lost",
        "messages lost",
        "",
        "lower",
        "coordination-message deliveries (message x receiver) lost on the agent-loop channel",
    ),
    _m("distance", "distance", "m", None, "path length travelled by the team", brief=True),
    _m("decisions", "decisions", "", None, "goal decisions", brief=True),
    _m("visits", "visits", "", None, "vertex visits"),
    _m("invalid_actions", "invalid actions", "", "lower", "actions replaced as invalid"),
    # detection (sim/detection.py)
    _m("anomaly_onsets", "anomaly onsets", "", None, "anomaly episodes so far"),
    _m(
        "detected_by_reading",
        "detected by reading",
        "",
        "higher",
        "anomaly episodes with a correct reading",
    ),
    _m(
        "detected_by_consensus",
        "detected by consensus",
        "",
        "higher",
        "anomaly episodes with TP consensus",
    ),
    _m(
        "false_alarms",
        "false alarms",
        "",
        "lower",
        "transitions into positive consensus at a vertex not anomalous then",
    ),
    _m(
        "false_alarm_rate",
        "false alarm rate",
        "1/h",
        "lower",
        "false alarms per hour of simulated time",
        where="summary",
    ),
    _m(
        "detect_reading_fraction",
        "episodes read",
        "",
        "higher",
        "fraction of anomaly episodes with a correct reading",
        where="summary",
    ),
    _m(
        "detect_reading_time",
        "time to first correct reading",
        "s",
        "lower",
        "mean over the episodes read of the time from onset to the first correct reading",
        where="summary",
    ),
    _m(
        "detect_consensus_fraction",
        "episodes detected",
        "",
        "higher",
        "fraction of anomaly episodes with TP consensus",
        where="summary",
    ),
    _m(
        "detect_consensus_time",
        "time to detect by consensus",
        "s",
        "lower",
        "mean over the detected episodes of the time from onset to TP consensus",
        where="summary",
    ),
    _m(
        "stale_consensus_episodes",
        "stale consensus episodes",
        "",
        "lower",
        "anomaly episodes that ended while their TP consensus was held",
        where="summary",
    ),
    _m(
        "consensus_loss_time",
        "time to lose stale consensus",
        "s",
        "lower",
        "mean time from an episode's end until its consensus was lost",
        where="summary",
    ),
    _m(
        "consensus_loss_pending",
        "stale consensus pending",
        "",
        "lower",
        "ended episodes whose consensus was still held at the end",
        where="summary",
    ),
)

#: key -> Metric, in table order
METRICS: dict[str, Metric] = {e.key: e for e in _ENTRIES}
#: the metrics printed after a run, in order
BRIEF: tuple[str, ...] = tuple(k for k, e in METRICS.items() if e.brief)
#: the metrics with a direction (usable to rank algorithms)
RANKABLE: tuple[str, ...] = tuple(k for k, e in METRICS.items() if e.better is not None)
#: old names of renamed metric keys (stored results keep loading): old -> current
ALIASES: dict[str, str] = {}


def metric(key: str) -> Metric:
    """The entry of ``key`` (or of the key it is an alias of); KeyError naming close keys."""
    key = ALIASES.get(key, key)
    try:
        return METRICS[key]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(key, list(METRICS), n=3)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise KeyError(f"unknown metric {key!r}{hint}") from None


def heading(key: str) -> str:
    """``label (unit)`` of ``key``; the key itself when it is not a registered metric."""
    k = ALIASES.get(key, key)
    return METRICS[k].heading if k in METRICS else key


def higher_is_better(key: str) -> bool:
    return metric(key).higher_is_better


__all__ = [
    "ALIASES",
    "BRIEF",
    "METRICS",
    "RANKABLE",
    "Metric",
    "heading",
    "higher_is_better",
    "metric",
]
