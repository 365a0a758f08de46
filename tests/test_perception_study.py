"""The perception study preset, the detection columns in the database and the trade-off
section of the report (patrol_env/study/tradeoff.py)."""

from __future__ import annotations

import pandas as pd
import pytest

from patrol_env.cli import main as cli_main
from patrol_env.study import StudySpec, run_study, tradeoff, write_report
from patrol_env.study.spec import PERCEPTION_ALGORITHMS, preset
from patrol_env.study.store import load_results


def test_perception_preset_dry_run(capsys):
    """7 algorithms x 3 noise levels x static/moving x 5 seeds on the built-in map; a second
    --map doubles it."""
    assert cli_main(["study", "--preset", "perception", "--dry-run"]) == 0
    assert "210 jobs" in capsys.readouterr().out
    assert (
        cli_main(
            [
                "study",
                "--preset",
                "perception",
                "--map",
                "office",
                "--map",
                "grid",
                "--seeds",
                "2",
                "--dry-run",
            ]
        )
        == 0
    )
    assert "168 jobs" in capsys.readouterr().out
    d = preset("perception")
    assert set(d["algorithms"]) == set(PERCEPTION_ALGORITHMS)
    assert d["grid"]["anomaly_move_rate"] == (0.0, 6.0)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """HPCC and PHPCC, static and moving anomaly, 2 seeds, 600 s on office; its report."""
    tmp = tmp_path_factory.mktemp("perc")
    spec = StudySpec(
        name="p",
        algorithms=("HPCC", "PHPCC"),
        seeds=(0, 1),
        grid={"noise": (0.0, 0.2), "anomaly_move_rate": (0.0, 12.0)},
        config={"duration": 600.0, "n_robots": 4},
    )
    run_study(spec, tmp / "p.sqlite", workers=1, quiet=True)
    return tmp / "p.sqlite", write_report(tmp / "p.sqlite", tmp / "report")


@pytest.mark.slow
def test_detection_metrics_are_database_columns(small):
    db, _ = small
    df = load_results(db)
    assert len(df) == 16
    for col in tradeoff.DETECTION_COLUMNS:
        assert col in df.columns, col
    moving = df[df["anomaly_move_rate"] == 12.0]
    assert (moving["anomaly_onsets"] >= 1).all()
    assert (df[df["anomaly_move_rate"] == 0.0]["anomaly_onsets"] == 1).all()


@pytest.mark.slow
def test_report_has_the_tradeoff_table_and_figure(small):
    _, rep = small
    md = rep["markdown"].read_text()
    assert md.count("### Detection and the coverage/perception trade-off") == 2  # 2 scenarios
    figs = sorted(p["png"].name for p in rep["figures"] if "tradeoff" in p["png"].name)
    assert figs == ["tradeoff_0.png", "tradeoff_1.png"]
    assert all(p["png"].stat().st_size > 1000 for p in rep["figures"])


def test_frame_pools_episodes_and_skips_old_results():
    """consensus_fraction pools the episodes of all runs; results without the detection
    columns are recognised and left out of the report."""
    rows = [
        {
            "algorithm": "A",
            "noise": 0.0,
            "avg_idleness": 10.0,
            "time_avg_idleness": 9.0,
            "f_score": 0.5,
            "detect_reading_time": 1.0,
            "detect_consensus_time": t,
            "detect_consensus_fraction": None,
            "anomaly_onsets": n,
            "detected_by_consensus": k,
            "consensus_loss_time": None,
            "false_alarm_rate": 2.0 * n,
        }
        for t, n, k in ((10.0, 1, 1), (None, 3, 0))
    ]
    df = pd.DataFrame(rows)
    fr = tradeoff.frame(df, ["A"], [0.0])
    assert fr["consensus_fraction"].iloc[0] == pytest.approx(0.25)
    assert fr["consensus_time"].iloc[0] == 10.0 and fr["false_alarm_rate"].iloc[0] == 4.0
    assert tradeoff.has_detection(df)
    assert not tradeoff.has_detection(df.drop(columns=["anomaly_onsets"]))
