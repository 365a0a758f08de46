"""The metrics registry (patrol_env/sim/registry.py) covers every computed metric, and the
command line, evaluate, the study tables and the report read their names and units from it."""

from __future__ import annotations

import io
import math
from pathlib import Path

import pytest

import baselines
import patrol_env
from patrol_env.sim.registry import BRIEF, METRICS, RANKABLE, heading, metric

#: entries rollout adds to a summary (not metrics of the episode)
ROLLOUT_KEYS = {"seed", "algorithm", "wall_time"}


def _episode():
    env = patrol_env.make(
        "office", n_robots=4, duration=400.0, anomaly_appear_rate=0.01, anomaly_vanish_rate=0.01
    )
    summary = patrol_env.rollout(env, baselines.make("CR"), seed=3)
    return env, summary


def _scalar(v) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))


def test_every_computed_scalar_metric_has_exactly_one_entry():
    """live keys = the scalar entries of metrics(); summary keys = the scalar entries that only
    summary() adds.  A new metric without an entry (or an entry without its computation) fails
    here."""
    env, summary = _episode()
    live = {k for k, v in env.unwrapped.metrics().items() if _scalar(v)}
    at_end = {k for k, v in summary.items() if _scalar(v)} - live - ROLLOUT_KEYS
    assert live == {k for k, m in METRICS.items() if m.where == "live"}
    assert at_end == {k for k, m in METRICS.items() if m.where == "summary"}
    infos = env.unwrapped._infos(env.unwrapped.metrics(), 0.0)["robot_0"]
    assert live <= set(infos)  # the infos carry every live metric as a float


def test_every_metric_is_defined_in_the_docs():
    """docs/metrics.md defines every registered key (a new metric's definition is written
    there, docs/architecture.md "What a change touches")."""
    text = (Path(__file__).parents[1] / "docs" / "metrics.md").read_text()
    missing = [key for key in METRICS if f"`{key}`" not in text]
    assert not missing, f"registered metrics not defined in docs/metrics.md: {missing}"


def test_entries_are_well_formed():
    for k, m in METRICS.items():
        assert m.key == k and m.label, k
        assert m.better in ("lower", "higher", None), k
        assert m.unit in ("", "s", "m", "1/h"), k
        assert m.where in ("live", "summary"), k
        assert m.definition and "\n" not in m.definition, k
    assert set(BRIEF) <= set(METRICS) and set(RANKABLE) <= set(METRICS)
    assert len({m.label for m in METRICS.values()}) == len(METRICS)  # no two labels alike


def test_the_two_consensus_times_are_named_apart():
    full, anomaly = metric("consensus_time"), metric("tp_consensus_time")
    assert full.heading == "time to full consensus (s)"
    assert anomaly.heading == "time to first anomaly consensus (s)"
    assert "every vertex" in full.definition and "anomalous vertex" in anomaly.definition
    with pytest.raises(KeyError, match="did you mean 'consensus_time'"):
        metric("consensus_tim")


def test_cli_summary_prints_the_brief_metrics_with_their_units():
    from patrol_env.cli import print_summary

    _, summary = _episode()
    buf = io.StringIO()
    print_summary(summary, file=buf)
    lines = {ln.split()[0]: ln.split()[1:] for ln in buf.getvalue().splitlines()}
    assert [k for k in lines if k in METRICS] == [k for k in BRIEF if k in summary]
    assert lines["distance"][-1] == "m" and lines["time"] == ["400", "s"]
    assert lines["f_score"][-1] != "s" and len(lines["f_score"]) == 1


def test_evaluate_ranks_and_labels_from_the_registry():
    from agents.evaluate import HIGHER_IS_BETTER, RANK_METRICS, Results, comparison_table

    assert set(RANK_METRICS) == {k for k, m in METRICS.items() if m.better}
    assert "f_score" in HIGHER_IS_BETTER and "time_avg_idleness" not in HIGHER_IS_BETTER
    res = Results()
    res["A"] = [
        {"time_avg_idleness": 10.0, "f_score": 0.5, "vertices_not_revisited": 0},
        {"time_avg_idleness": 14.0, "f_score": 0.7, "vertices_not_revisited": 0},
    ]
    res["B"] = [{"time_avg_idleness": 9.0, "f_score": 0.9, "vertices_not_revisited": 0}]
    text = comparison_table(res, metrics=("time_avg_idleness", "f_score"))
    head, _, a_or_b, second, *rest = text.splitlines()
    assert heading("time_avg_idleness") in head and "F-score" in head
    assert "warning" not in head and "flag" not in head  # nobody neglected a vertex
    assert a_or_b.split()[1] == "B" and second.split()[1] == "A"
    sd = math.sqrt(((10 - 12) ** 2 + (14 - 12) ** 2) / 1)
    half = 12.706204736174707 * sd / math.sqrt(2)  # t(0.975, 1 degree of freedom)
    assert f"12 ± {half:.2g}" in second and "9 ± n/a" in a_or_b
    assert any("95 % Student-t interval" in ln for ln in rest)
    res["C"] = [{"time_avg_idleness": 1.0, "vertices_not_revisited": 3}]
    text = comparison_table(res, metrics=("time_avg_idleness",))
    assert "warning" in text.splitlines()[0] and "NEGLECT: 3 vertices" in text


def test_study_tables_use_the_registry_headings():
    from patrol_env.study.analysis import IDLENESS

    assert dict(IDLENESS)["time_avg_idleness"] == heading("time_avg_idleness")


def test_report_palette_and_markers_stay_distinct_for_16_algorithms():
    """16 colours pairwise at least 25 apart in CIELAB (Delta E 1976) and 16 marker shapes."""
    import numpy as np
    from matplotlib.colors import to_rgb

    from patrol_env.study.plots import colour, marker

    def lab(c):
        rgb = np.array(to_rgb(c))
        rgb = np.where(rgb > 0.04045, ((rgb + 0.055) / 1.055) ** 2.4, rgb / 12.92)
        xyz = (
            np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
            @ rgb
            / np.array([0.95047, 1.0, 1.08883])
        )
        f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16 / 116)
        return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])

    cols = [lab(colour(k)) for k in range(16)]
    gaps = [np.linalg.norm(a - b) for i, a in enumerate(cols) for b in cols[i + 1 :]]
    assert min(gaps) >= 25
    assert all(c[0] <= 80 for c in cols)  # none too light on white paper (CIELAB L)
    assert len({marker(k) for k in range(16)}) == 16
