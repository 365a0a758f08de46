"""Faults lose nothing: concurrent writers, dying workers, bad database paths (docs/robustness.md, Study runner faults)."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import baselines
from baselines.base import ScriptedPolicy
from patrol_env.cli import main as cli_main
from patrol_env.study import StudySpec, run_study
from patrol_env.study import runner as runner_mod
from patrol_env.study.store import ResultStore, StoreError

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"duration": 120.0, "n_robots": 3}
_TEST_PID = os.getpid()  # the pytest process: the killer policy never kills it


class WorkerKiller(ScriptedPolicy):
    """A policy whose first decision kills the process it runs in with SIGKILL (only in a pool
    worker: never the test process), like a segfault or the OOM killer."""

    name = "KILLER"

    def decide(self, i: int) -> int:
        if os.getpid() != _TEST_PID:
            os.kill(os.getpid(), signal.SIGKILL)
        raise RuntimeError("WorkerKiller ran in the test process")


@pytest.fixture
def killer(monkeypatch):
    monkeypatch.setitem(baselines.ALGORITHMS, "KILLER", "tests.test_study_faults:WorkerKiller")


def rows(db) -> list[tuple[str, str, str, int]]:
    with sqlite3.connect(db) as con:
        return con.execute("SELECT job_id, algorithm, status, attempts FROM runs").fetchall()


# ---- dying workers -----------------------------------------------------------------------------
@pytest.mark.slow
def test_killed_worker_is_replaced_and_its_job_stored_as_failed(tmp_path, killer):
    """A job that kills its worker is retried alone, stored as failed after MAX_WORKER_DEATHS
    deaths; every other run of the study (in flight beside it or queued) completes."""
    spec = StudySpec(name="kill", algorithms=("RAND", "KILLER"), seeds=(0, 1, 2), config=SHORT)
    db = tmp_path / "kill.sqlite"
    res = run_study(spec, db, workers=2, quiet=True)
    got = rows(db)
    ids = [j.job_id for j in spec.jobs()]
    assert sorted(r[0] for r in got) == sorted(ids)  # every run stored exactly once
    by_alg = {}
    for _, alg, status, attempts in got:
        by_alg.setdefault(alg, []).append((status, attempts))
    assert by_alg["RAND"] == [("done", 1)] * 3
    assert by_alg["KILLER"] == [("failed", 1)] * 3
    with sqlite3.connect(db) as con:
        errs = [e for (e,) in con.execute("SELECT error FROM runs WHERE algorithm = 'KILLER'")]
    assert all(f"died {runner_mod.MAX_WORKER_DEATHS} times" in e for e in errs)
    assert (res.done, res.failed, res.ran) == (3, 3, 6)
    # a rerun finds everything stored (the failed job does not stop it again)
    again = run_study(spec, db, workers=2, quiet=True)
    assert again.ran == 0 and again.skipped == 6


# ---- concurrent writers ------------------------------------------------------------------------
_WRITER = textwrap.dedent("""
    import sys
    from patrol_env.study import StudySpec, run_study
    name, db, algs = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
    spec = StudySpec(name=name, algorithms=tuple(algs), seeds=tuple(range(4)),
                     config={"duration": 120.0, "n_robots": 3})
    run_study(spec, db, workers=1, quiet=True)
    print(",".join(j.job_id for j in spec.jobs()))
""")


@pytest.mark.slow
def test_two_studies_write_one_fresh_database_at_once(tmp_path):
    """Two processes start two studies (sharing RAND's runs) on one fresh database at the same
    time: neither crashes, and every run of either study is stored exactly once."""
    db = tmp_path / "shared.sqlite"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WRITER, name, str(db), algs],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=tmp_path,
        )
        for name, algs in (("a", "RAND,CR"), ("b", "RAND,HCR"))
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    wanted = set()
    for out, _ in outs:
        wanted |= set(out.strip().splitlines()[-1].split(","))
    got = rows(db)
    assert len(wanted) == 12  # 4 RAND runs shared, 4 CR, 4 HCR
    assert sorted(r[0] for r in got) == sorted(wanted)
    assert all(r[2] == "done" for r in got)
    with ResultStore(db, readonly=True) as store:
        assert set(store.studies()) == {"a", "b"}


def test_store_rereads_the_schema_when_another_writer_added_columns(tmp_path):
    """Two open stores: the second adds a metric column the first has not seen; the first then
    writes a run with that metric (its column cache is stale) without an error."""
    spec = StudySpec(name="s", algorithms=("RAND",), seeds=(0, 1), config=SHORT)
    j0, j1 = spec.jobs()
    db = tmp_path / "x.sqlite"
    a, b = ResultStore(db), ResultStore(db)
    try:
        res = {"status": "done", "summary": {"new_metric": 1.5}, "series": {}}
        b.write(j0, res)
        a.write(j1, res)
        assert a.statuses() == {j0.job_id: "done", j1.job_id: "done"}
    finally:
        a.close()
        b.close()


# ---- database path problems --------------------------------------------------------------------
def _study_cli(db, capsys):
    rc = cli_main(
        [
            "study",
            "--alg",
            "RAND",
            "--seeds",
            "1",
            "--duration",
            "60",
            "--robots",
            "2",
            "--db",
            str(db),
            "--quiet",
            "--workers",
            "1",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def test_database_path_that_is_a_folder_gives_one_line_and_exit_2(tmp_path, capsys):
    rc, err = _study_cli(tmp_path, capsys)
    assert rc == 2 and len(err) == 1 and "is a folder" in err[0] and str(tmp_path) in err[0]


def test_database_path_that_is_not_sqlite_gives_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "notes.sqlite"
    bad.write_text("these are my notes, not a database\n" * 50)
    rc, err = _study_cli(bad, capsys)
    assert rc == 2 and len(err) == 1 and "not an SQLite results database" in err[0]
    assert bad.read_text().startswith("these are my notes")  # untouched
    with pytest.raises(StoreError, match="not an SQLite"):
        ResultStore(bad, readonly=True)


def test_read_only_database_gives_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    """A database the study cannot write.  File permissions make it read-only for a user;
    they do not bind root (as CI runs), for whom SQLite opens the file read-only instead
    (``file:...?mode=ro``, what a read-only mount gives): the same refusal, "attempt to
    write a readonly database", reaches the store either way."""
    db = tmp_path / "ro.sqlite"
    ResultStore(db).close()
    as_root = os.name != "posix" or os.geteuid() == 0
    if as_root:
        import patrol_env.study.store as store_module

        real = sqlite3.connect

        def read_only(target, *args, **kwargs):
            if str(target) == str(db):
                kwargs["uri"] = True
                target = f"{db.resolve().as_uri()}?mode=ro"
            return real(target, *args, **kwargs)

        monkeypatch.setattr(store_module.sqlite3, "connect", read_only)
    else:
        db.chmod(0o444)
        tmp_path.chmod(0o555)
    try:
        rc, err = _study_cli(db, capsys)
    finally:
        tmp_path.chmod(0o755)
    assert rc == 2 and len(err) == 1 and "ro.sqlite" in err[0]
    assert "readonly" in err[0] or "read-only" in err[0] or "ermission" in err[0], err[0]
