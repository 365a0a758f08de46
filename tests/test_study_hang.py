"""A multi-model study on a process pool finishes, and a job that stops making progress is
detected, retried alone and stored as failed (docs/robustness.md, Study runner faults)."""

from __future__ import annotations

import os
import signal
import sqlite3
import time
from pathlib import Path

import pytest

import baselines
from baselines.base import ScriptedPolicy
from patrol_env.policies import model_labels
from patrol_env.study import StudySpec, run_study

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "examples" / "models"
_TEST_PID = os.getpid()


class Sleeper(ScriptedPolicy):
    """A policy whose first decision blocks for an hour in a pool worker (a deadlock's
    symptom: the process runs no CPU time); in the test process it raises."""

    name = "SLEEPER"

    def decide(self, i: int) -> int:
        if os.getpid() != _TEST_PID:
            time.sleep(3600)
        raise RuntimeError("Sleeper ran in the test process")


class Freezer(ScriptedPolicy):
    """A policy whose first decision stops its whole worker process (SIGSTOP: no thread of it
    runs, its watchdog neither); in the test process it raises."""

    name = "FREEZER"

    def decide(self, i: int) -> int:
        if os.getpid() != _TEST_PID:
            os.kill(os.getpid(), signal.SIGSTOP)
        raise RuntimeError("Freezer ran in the test process")


def rows(db) -> list[tuple[str, str, str | None]]:
    with sqlite3.connect(db) as con:
        return con.execute("SELECT algorithm, status, error FROM runs").fetchall()


@pytest.mark.slow
def test_two_workers_finish_a_study_of_five_learned_models(tmp_path):
    """Five learned models, two workers: the study process builds every model on two torch
    threads (validation), so it has run OpenMP parallel regions before forking, and the model
    cache (four models) makes a worker load one itself.  Every run finishes: none waits on the
    inherited OpenMP team (the watchdog would store such a run as failed)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("sb3_contrib")
    names = [
        "graph_cumberland_ft",
        "graph_cumberland_vs",
        "graph_resilience",
        "mappo_cumberland",
        "mappo_cumberland_3m",
    ]
    algs = tuple(f"ppo:{MODELS / n}" for n in names)
    spec = StudySpec(
        name="models", algorithms=algs, seeds=(0,), config={"map": "cumberland", "duration": 60.0}
    )
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        db = tmp_path / "models.sqlite"
        res = run_study(spec, db, workers=2, quiet=True, stall_seconds=60.0)
    finally:
        torch.set_num_threads(threads)
    got = rows(db)
    assert res.done == len(algs) and res.failed == 0, [r for r in got if r[1] != "done"]
    # results name each model by its kind and folder (patrol_env.policies.model_labels)
    assert sorted(r[0] for r in got) == sorted(model_labels(algs))


def test_a_stalled_job_is_retried_alone_then_stored_as_failed(tmp_path, monkeypatch):
    """A job whose worker runs no CPU time for stall_seconds is ended, rerun alone, and after
    MAX_WORKER_DEATHS stalls stored as failed naming where it was stuck; the other runs of the
    study complete."""
    monkeypatch.setitem(baselines.ALGORITHMS, "SLEEPER", "tests.test_study_hang:Sleeper")
    spec = StudySpec(
        name="stall",
        algorithms=("RAND", "SLEEPER"),
        seeds=(0,),
        config={"duration": 60.0, "n_robots": 2},
    )
    db = tmp_path / "stall.sqlite"
    t0 = time.monotonic()
    res = run_study(spec, db, workers=2, quiet=True, stall_seconds=0.5)
    assert time.monotonic() - t0 < 60
    by_alg = {alg: (status, error) for alg, status, error in rows(db)}
    assert by_alg["RAND"][0] == "done"
    status, error = by_alg["SLEEPER"]
    assert status == "failed"
    assert error.startswith("WorkerStalled: the job stopped making progress 2 times")
    assert "test_study_hang.py" in error and "time.sleep(3600)" in error
    assert (res.done, res.failed) == (1, 1)


def test_a_frozen_worker_is_killed_by_the_parent_and_its_job_stored_as_failed(
    tmp_path, monkeypatch
):
    """A worker that stops altogether (its watchdog thread too) misses its heartbeats: the
    parent kills it, the job is rerun alone, then stored as failed; the other runs complete."""
    monkeypatch.setitem(baselines.ALGORITHMS, "FREEZER", "tests.test_study_hang:Freezer")
    spec = StudySpec(
        name="freeze",
        algorithms=("RAND", "FREEZER"),
        seeds=(0,),
        config={"duration": 60.0, "n_robots": 2},
    )
    db = tmp_path / "freeze.sqlite"
    t0 = time.monotonic()
    res = run_study(spec, db, workers=2, quiet=True, stall_seconds=0.5)
    assert time.monotonic() - t0 < 60
    by_alg = {alg: (status, error) for alg, status, error in rows(db)}
    assert by_alg["RAND"][0] == "done"
    status, error = by_alg["FREEZER"]
    assert status == "failed"
    assert error.startswith("WorkerStalled: the job stopped making progress 2 times")
    assert "stopped altogether (no heartbeat for 0.5 s" in error
    assert (res.done, res.failed) == (1, 1)


def test_stall_seconds_is_checked():
    spec = StudySpec(name="x", algorithms=("RAND",), seeds=(0,), config={"duration": 10.0})
    for bad in (0, -1.0, float("nan"), "5", True):
        with pytest.raises(ValueError, match="stall_seconds"):
            run_study(spec, "unused.sqlite", workers=2, quiet=True, stall_seconds=bad)
