"""The coverage/perception trade-off of a study (docs/perception.md): a detection table and one figure.

Both need the detection metrics of :mod:`patrol_env.sim.detection` (results stored before they
existed have none; :func:`has_detection` says so and the report then leaves them out).  One
point / row per algorithm and noise level of a scenario:

* idleness: ``time_avg_idleness`` (the time average of the mean instantaneous idleness; unlike
  the average graph idleness it counts vertices a policy neglects), mean over runs;
* perception: the pooled F-score at the end, mean over runs;
* detection: ``detect_consensus_time`` (each run's mean time from an anomaly's onset to TP
  consensus over the episodes that reached it), mean over the runs with a value, and the
  fraction of anomaly episodes reaching TP consensus, pooled over runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from patrol_env.sim.registry import metric
from patrol_env.study.analysis import cells
from patrol_env.study.plots import colour, save
from patrol_env.study.tables import Table, decimals, fmt_fixed, interval_marks

#: the per-run detection columns the trade-off needs
DETECTION_COLUMNS = (
    "detect_reading_time",
    "detect_consensus_time",
    "detect_consensus_fraction",
    "anomaly_onsets",
    "detected_by_consensus",
    "consensus_loss_time",
    "false_alarm_rate",
)
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def has_detection(df) -> bool:
    """Whether the results carry the detection metrics (older stored runs have none)."""
    return all(c in df.columns for c in DETECTION_COLUMNS) and df["anomaly_onsets"].notna().any()


def _mean(s) -> float | None:
    s = s.dropna()
    return float(s.mean()) if len(s) else None


def frame(df, algs: list[str], noises: list[float]):
    """Per (algorithm, noise): idleness, F, detection figures (see the module docstring)."""
    import pandas as pd

    recs = []
    for a, p, s in cells(df, algs, noises):
        onsets = float(s["anomaly_onsets"].sum())
        recs.append(
            {
                "algorithm": a,
                "noise": p,
                "runs": len(s),
                "avg_idleness": _mean(s["avg_idleness"]),
                "time_avg_idleness": _mean(s["time_avg_idleness"]),
                "f_score": _mean(s["f_score"]),
                "reading_time": _mean(s["detect_reading_time"]),
                "consensus_time": _mean(s["detect_consensus_time"]),
                "consensus_fraction": (
                    float(s["detected_by_consensus"].sum()) / onsets if onsets else None
                ),
                "loss_time": _mean(s["consensus_loss_time"]),
                "false_alarm_rate": _mean(s["false_alarm_rate"]),
            }
        )
    return pd.DataFrame(recs)


def detection_table(df, algs: list[str], noises: list[float]) -> Table:
    """One row per algorithm and noise level; best two per column marked."""
    fr = frame(df, algs, noises)
    # (frame column, higher is better, heading): the registry's, by the metric each averages
    by_metric = {
        "time_avg_idleness": "time_avg_idleness",
        "f_score": "f_score",
        "reading_time": "detect_reading_time",
        "consensus_time": "detect_consensus_time",
        "consensus_fraction": "detect_consensus_fraction",
        "loss_time": "consensus_loss_time",
        "false_alarm_rate": "false_alarm_rate",
    }
    keys = [(k, metric(m).higher_is_better, metric(m).heading) for k, m in by_metric.items()]
    cols = ["algorithm", "noise", "runs"] + [k[2] for k in keys]
    rows, marks = [], {}

    def value(r, k):
        return r[k] if r[k] is not None and r[k] == r[k] else None

    # one precision per column: 3 significant digits of its largest value (as the other tables)
    places = {k: decimals([value(r, k) for _, r in fr.iterrows()]) for k, _, _ in keys}
    for _, r in fr.iterrows():
        rows.append(
            [r["algorithm"], f"{r['noise']:g}", str(int(r["runs"]))]
            + [fmt_fixed(value(r, k), places[k]) for k, _, _ in keys]
        )
    for p in noises:
        idx = [i for i, q in enumerate(fr["noise"]) if q == p]
        for j, (k, hi, _) in enumerate(keys):
            vals = [fr[k].iloc[i] for i in idx]
            stats = [None if v is None or v != v else (float(v), None, None) for v in vals]
            marks.update({(idx[i], 3 + j): m for i, m in interval_marks(stats, hi).items()})
    return Table(
        "Detection and the coverage/perception trade-off",
        cols,
        rows,
        marks,
        "Per algorithm and noise level, means over runs. Detection times are from an "
        "anomaly episode's onset (its end for the time to lose stale consensus), over "
        "the episodes that reached them; 'episodes detected' (with TP consensus) pools "
        "all episodes of the runs. The best mean per column within a noise level is in "
        "italics: this table has no intervals, so no value is marked best beyond its "
        "interval (bold, as in the other tables).",
    )


def figure(df, algs: list[str], noises: list[float], stem: Path) -> dict[str, Path]:
    """Idleness against F-score and against the time to detect by consensus: one point per algorithm
    (colour) and noise level (marker)."""
    fr = frame(df, algs, noises)
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, key, label in (
        (axes[0], "f_score", "F-score (pooled, end of episode)"),
        (axes[1], "consensus_time", metric("detect_consensus_time").heading),
    ):
        for k, a in enumerate(algs):
            for q, p in enumerate(noises):
                r = fr[(fr["algorithm"] == a) & (fr["noise"] == p)]
                if r.empty:
                    continue
                x, y = r["time_avg_idleness"].iloc[0], r[key].iloc[0]
                if x is None or y is None or not np.isfinite([x, y]).all():
                    continue
                ax.scatter(
                    x,
                    y,
                    color=colour(k),
                    marker=MARKERS[q % len(MARKERS)],
                    s=40,
                    edgecolor="k",
                    linewidth=0.4,
                    label=f"{a}, noise {p:g}",
                )
        ax.set_xlabel("time-averaged idleness (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    handles = [
        axes[0].scatter([], [], color=colour(k), marker="o", label=a) for k, a in enumerate(algs)
    ]
    handles += [
        axes[0].scatter(
            [], [], color="w", edgecolor="k", marker=MARKERS[q % len(MARKERS)], label=f"noise {p:g}"
        )
        for q, p in enumerate(noises)
    ]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8)
    fig.suptitle("Coverage / perception trade-off (one point per algorithm and noise level)")
    return save(fig, stem)


__all__ = ["DETECTION_COLUMNS", "detection_table", "figure", "frame", "has_detection"]
