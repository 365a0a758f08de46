"""Results database: schema, WAL, dynamic metric columns, loading and CSV/Parquet export."""

from __future__ import annotations

import sqlite3

import numpy as np
import pandas as pd
import pytest

from patrol_env.study import StudySpec, export, load_results, read_table
from patrol_env.study.store import ResultStore, decode_array, encode_array, scalar_metrics


def fake_result(job, status="done", **metrics):
    """A result dict as run_job returns it, without running an episode."""
    summary = {
        "avg_idleness": 10.0 + job.seed,
        "f_score": 0.9,
        "consensus_time": None,
        "interference": 3,
        "blocking": 2,
        "anomalies": [5],
        "seed": job.seed,
        **metrics,
    }
    out = {
        "status": status,
        "started": 1.0,
        "finished": 2.0,
        "wall_time": 1.0,
        "worker": "test:0",
        "version": "0",
    }
    if status == "done":
        series = np.array([[0.0, 0.5, 0], [10.0, 0.25, 2]])
        out.update(summary=summary, series={"series": encode_array(series)})
    else:
        out.update(summary=None, error="Traceback...\nRuntimeError: x", series={})
    return out


@pytest.fixture
def jobs():
    """Four jobs of a tiny study (no episode is run in this file)."""
    return StudySpec(
        name="t", seeds=(0, 1), grid={"noise": (0.0, 0.2)}, config={"duration": 60.0}
    ).jobs()


def test_array_codec_round_trip():
    """encode_array/decode_array give back the float32 values and shape."""
    a = np.array([[0.0, 0.5, 1.0], [3.25, 0.125, 7.0]])
    b = decode_array(encode_array(a))
    assert b.dtype == np.float32 and b.shape == (2, 3)
    np.testing.assert_array_equal(b, a.astype(np.float32))


def test_database_uses_wal_and_records_schema_version(tmp_path):
    """A new database is in WAL mode and stores schema_version 1."""
    db = tmp_path / "x.sqlite"
    ResultStore(db).close()
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone() == ("1",)


def test_write_commits_rows_visible_to_another_connection(tmp_path, jobs):
    """A written run is visible at once from a second connection (committed per run)."""
    db = tmp_path / "x.sqlite"
    store = ResultStore(db)
    store.write(jobs[0], fake_result(jobs[0]))
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT status, attempts FROM runs").fetchall() == [("done", 1)]
    store.close()


def test_scalar_metrics_become_columns_and_new_metrics_add_columns(tmp_path, jobs):
    """Scalar summary entries get SQL columns; a metric first seen later adds its column."""
    db = tmp_path / "x.sqlite"
    with ResultStore(db) as store:
        store.write(jobs[0], fake_result(jobs[0]))
        store.write(jobs[1], fake_result(jobs[1], new_metric=42))
    with sqlite3.connect(db) as con:
        cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
        vals = con.execute("SELECT new_metric FROM runs ORDER BY seed, job_id").fetchall()
    assert {"avg_idleness", "f_score", "consensus_time", "new_metric"} <= cols
    assert "anomalies" not in cols  # a list stays in the summary JSON
    assert sorted(vals, key=str) == sorted([(None,), (42,)], key=str)


def test_scalar_metrics_skip_lists_and_identity_keys():
    """scalar_metrics keeps numbers, bools (as 0/1) and None; drops lists and 'seed'."""
    got = scalar_metrics(
        {"a": 1.5, "b": None, "c": [1], "d": True, "seed": 3, "e": np.float64(2.0)}
    )
    assert got == {"a": 1.5, "b": None, "d": 1, "e": 2.0}


def test_rewrite_increments_attempts_and_replaces_series(tmp_path, jobs):
    """Writing a job again replaces its row and series and counts a second attempt."""
    db = tmp_path / "x.sqlite"
    with ResultStore(db) as store:
        store.write(jobs[0], fake_result(jobs[0], status="failed"))
        assert store.series(jobs[0].job_id, "series") is None
        store.write(jobs[0], fake_result(jobs[0]))
        assert store.attempts(jobs[0].job_id) == 2
        assert store.statuses() == {jobs[0].job_id: "done"}
        np.testing.assert_allclose(store.series(jobs[0].job_id, "series")[:, 1], [0.5, 0.25])


def test_load_results_has_config_fields_and_metrics_as_columns(tmp_path, jobs):
    """One row per run; config fields (noise, duration, start_vertices) and metrics are columns."""
    db = tmp_path / "x.sqlite"
    with ResultStore(db) as store:
        for j in jobs:
            store.write(j, fake_result(j))
    df = load_results(db)
    assert len(df) == 4
    assert sorted(df["noise"].unique()) == [0.0, 0.2] and set(df["duration"]) == {60.0}
    assert df["start_vertices"].str.count(",").eq(7).all()  # 8 robots as text "a,b,..."
    assert set(df["interference"]) == {3}
    assert df["cfg_blocking"].eq("none").all() and set(df["blocking"]) == {2}  # name clash
    assert df["consensus_time"].isna().all() and df["consensus_time"].dtype == float


def test_load_results_filters_by_study_and_rejects_unknown_study(tmp_path, jobs):
    """study= keeps that study's jobs; an unknown study name raises ValueError."""
    db = tmp_path / "x.sqlite"
    with ResultStore(db) as store:
        store.register_study("a", {}, [jobs[0].job_id])
        for j in jobs:
            store.write(j, fake_result(j))
    assert load_results(db, study="a")["job_id"].tolist() == [jobs[0].job_id]
    with pytest.raises(ValueError, match="no study"):
        load_results(db, study="zzz")


def test_missing_database_raises_file_not_found(tmp_path):
    """Loading a database that does not exist raises FileNotFoundError (nothing is created)."""
    with pytest.raises(FileNotFoundError):
        load_results(tmp_path / "none.sqlite")
    assert not (tmp_path / "none.sqlite").exists()


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_export_round_trip(tmp_path, jobs, suffix):
    """An export read back has the same rows and metric values as load_results."""
    db = tmp_path / "x.sqlite"
    with ResultStore(db) as store:
        for j in jobs:
            store.write(j, fake_result(j))
        store.write(jobs[-1], fake_result(jobs[-1], status="failed"))
    path = export(db, tmp_path / f"out{suffix}")
    back, orig = read_table(path), load_results(db)
    assert list(back.columns) == list(orig.columns) and len(back) == len(orig)
    for col in ("job_id", "algorithm", "seed", "status", "start_vertices"):
        assert back[col].astype(str).tolist() == orig[col].astype(str).tolist()
    for col in ("noise", "avg_idleness", "f_score"):
        pd.testing.assert_series_equal(back[col].astype(float), orig[col].astype(float))


def test_export_rejects_unknown_suffix(tmp_path, jobs):
    """Only .csv and .parquet exports exist."""
    db = tmp_path / "x.sqlite"
    with ResultStore(db) as store:
        store.write(jobs[0], fake_result(jobs[0]))
    with pytest.raises(ValueError, match="csv or .parquet"):
        export(db, tmp_path / "out.xlsx")
