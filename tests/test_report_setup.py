"""Report pieces: the idleness series, confidence intervals, precision, setup, atomic write."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pandas as pd
import pytest

import patrol_env
from patrol_env.config import PatrolConfig
from patrol_env.study import plots, write_report
from patrol_env.study.analysis import setup_tables
from patrol_env.study.series import idleness_series
from patrol_env.study.tables import decimals, fmt_ci, t_interval, wilson


def test_idleness_series_by_hand():
    """Two vertices, both visited at 0, vertex 0 again at 10: at t = 5 both have idleness 5;
    at 10 vertex 0 has 0 and vertex 1 has 10; at 20, 10 and 20 (mean 15, max 20)."""
    visits = [(0.0, 0, 0), (0.0, 1, 1), (10.0, 0, 0)]
    s = idleness_series(visits, 2, 20.0, points=5)
    np.testing.assert_allclose(s[:, 0], [0, 5, 10, 15, 20])
    np.testing.assert_allclose(s[:, 1], [0, 5, 5, 10, 15])
    np.testing.assert_allclose(s[:, 2], [0, 5, 10, 15, 20])


def test_idleness_series_ends_at_the_summary_instant_idleness():
    """The last sample of a real episode is the summary's mean instantaneous idleness."""
    import baselines

    env = patrol_env.make("office", n_robots=3, duration=400.0)
    summary = patrol_env.rollout(env, baselines.make("RAND"), seed=1)
    s = idleness_series(env.unwrapped.record()["visits"], env.unwrapped.n_vertices, 400.0)
    assert s[-1, 0] == 400.0
    assert s[-1, 1] == pytest.approx(summary["instant_idleness"], rel=1e-9)
    assert np.all(s[:, 2] >= s[:, 1]) and np.all(s[:, 1] >= 0)


def test_t_interval_and_wilson_known_answers():
    """10, 12, 14: mean 12, sd 2, t(0.975, 2) = 4.3027 -> 4.968; Wilson 3/3 -> [0.4385, 1]."""
    m, h, n = t_interval([10.0, 12.0, 14.0, None, float("nan")])
    assert (m, n) == (12.0, 3) and h == pytest.approx(4.30265 * 2 / math.sqrt(3), rel=1e-5)
    assert t_interval([5.0]) == (5.0, None, 1) and t_interval([]) == (None, None, 0)
    lo, hi = wilson(3, 3)
    assert lo == pytest.approx(0.43850, abs=1e-4) and hi == 1.0
    lo, hi = wilson(1, 2)
    assert lo == pytest.approx(1 - hi) and wilson(0, 0) is None
    for n in range(1, 41):  # exact ends (rounding gave 0.9999999999999999 at n = 10)
        assert wilson(n, n)[1] == 1.0 and wilson(0, n)[0] == 0.0
        assert wilson(n, n)[0] <= 1.0 and wilson(0, n)[1] >= 0.0


def test_tp_fp_bars_with_every_run_positive(tmp_path):
    """10 of 10 runs with TP consensus, none with FP: the bars draw (no negative error bar)."""
    from patrol_env.study.analysis import consensus_frame

    df = pd.DataFrame(
        {
            "algorithm": "A",
            "noise": 0.0,
            "tp_consensus": [1] * 10,
            "fp_consensus": [0] * 10,
            "consensus_time": [5.0] * 10,
        }
    )
    cf = consensus_frame(df, ["A"], [0.0])
    out = plots.tp_fp_bars(cf, ["A"], [0.0], tmp_path / "tp_fp")
    assert out["png"].is_file() and cf.loc[("A", 0.0), "tp"] == 1.0


def test_one_precision_per_column():
    """Three significant digits of the largest magnitude: 1 -> 2 places, 1188 -> 0, 0.0088
    -> 5; cells of a column share the places."""
    assert decimals([1.0, 0.9888, 0.008804]) == 2
    assert decimals([1188.0, 12.5]) == 0 and decimals([0.0088, None]) == 5
    assert decimals([0.0, None]) == 0
    assert fmt_ci(0.9888, 0.0123, 2) == "0.99 ± 0.01" and fmt_ci(3.0, None, 1) == "3.0 ± n/a"


def _runs(**extra):
    base = PatrolConfig().to_dict()
    rows = []
    for k, (alg, noise) in enumerate((("RAND", 0.0), ("CR", 0.0), ("RAND", 0.1), ("CR", 0.1))):
        rows.append(
            {
                **base,
                "noise": noise,
                "job_id": f"j{k}",
                "status": "done",
                "algorithm": alg,
                "seed": k % 2,
                "params": "{}",
                "version": "0.1.0",
                "avg_idleness": 10.0 + k,
                "f_score": 0.9,
                "consensus_time": None,
                "tp_consensus": 0,
                "fp_consensus": 0,
                "algebraic_connectivity": 1.0,
                **extra,
            }
        )
    return pd.DataFrame(rows)


def test_setup_lists_every_config_field_fixed_or_varied():
    """Every PatrolConfig field (but the recording flags) is in the fixed or varied table;
    noise is varied with its two values, the version and source are named."""
    df = _runs()
    what, fixed, varied = setup_tables(df, "/x/r.sqlite", None, {})
    pairs = [r[k : k + 2] for r in fixed.rows for k in range(0, len(r), 2) if r[k]]
    shown = {p[0] for p in pairs} | {r[0] for r in varied.rows}
    expected = {f.name for f in fields(PatrolConfig)} - {"record_series", "record_trajectories"}
    assert expected <= shown
    assert ["noise", "0, 0.1"] in varied.rows and ["duration", "3600"] in pairs
    items = dict(what.rows)
    assert items["results"] == "/x/r.sqlite" and items["patrol_env version of the runs"] == "0.1.0"
    assert items["seeds"] == "0, 1 (2 seeds)" and items["algorithms"] == "RAND, CR"


def test_setup_shows_a_field_the_config_gains(monkeypatch):
    """A new PatrolConfig field appears in the setup without touching the report."""
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Wider(PatrolConfig):
        fidelity: str = "exact"

    monkeypatch.setattr("patrol_env.config.PatrolConfig", Wider)
    _, fixed, _ = setup_tables(_runs(fidelity="exact"), "db", None, {})
    assert ["fidelity", "exact"] in [r[k : k + 2] for r in fixed.rows for k in range(0, len(r), 2)]


@pytest.mark.slow
def test_report_killed_mid_write_keeps_the_previous_one(tmp_path, monkeypatch):
    """A failure while drawing leaves the previous report as it was and no partial folder;
    a first report that fails leaves no folder at all."""
    df = _runs().assign(n_robots=8, duration=100.0, map="office")
    out = tmp_path / "rep"
    first = write_report(df, out)
    before = first["html"].read_text()
    (out / "demo.sqlite").write_text("kept")

    def boom(*a, **k):
        raise RuntimeError("killed")

    monkeypatch.setattr(plots, "tp_fp_bars", boom)
    with pytest.raises(RuntimeError):
        write_report(df.assign(avg_idleness=99.0), out)
    assert (out / "report.html").read_text() == before
    assert sorted(p.name for p in out.iterdir()) == [
        "demo.sqlite",
        "figures",
        "report.html",
        "report.md",
    ]
    with pytest.raises(RuntimeError):
        write_report(df, tmp_path / "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


@pytest.mark.slow
def test_report_replaces_an_older_one_in_place(tmp_path):
    """A second report into the same folder replaces report and figures, keeps other files."""
    df = _runs().assign(n_robots=8, duration=100.0, map="office")
    out = tmp_path / "rep"
    write_report(df, out)
    (out / "figures" / "stale.png").write_text("old")
    (out / "keep.txt").write_text("mine")
    res = write_report(df.assign(avg_idleness=77.0), out)
    assert "77.0" in res["markdown"].read_text() and (out / "keep.txt").is_file()
    assert not (out / "figures" / "stale.png").exists()
    assert all(f["png"].is_file() and f["png"].parent == out / "figures" for f in res["figures"])
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
