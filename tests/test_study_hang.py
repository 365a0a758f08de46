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
#: five shipped learned models (one more than the per-process model cache holds)
FIVE = (
    "graph_cumberland_ft",
    "graph_cumberland_vs",
    "graph_resilience",
    "mappo_cumberland",
    "mappo_cumberland_3m",
)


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
    """The reported case: five learned models on two workers, the study process on two torch
    threads.  Every run finishes (a run that waited for ever would be stored as failed by the
    watchdog)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("sb3_contrib")
    algs = tuple(f"ppo:{MODELS / n}" for n in FIVE)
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


@pytest.mark.slow
def test_forked_workers_do_not_wait_on_the_parents_openmp_team():
    """The cause itself: the parent runs torch on two OpenMP threads (loading five models;
    the cache keeps the last four), then forks two workers, one of which must load the first
    model again.  Without one torch thread per worker that worker waits for ever in GNU
    OpenMP's barrier (the watchdog would then store its job as failed)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("sb3_contrib")
    from agents.policy import load_policy
    from patrol_env.study.runner import _run_local

    algs = tuple(f"ppo:{MODELS / n}" for n in FIVE)
    spec = StudySpec(
        name="fork", algorithms=algs, seeds=(0,), config={"map": "cumberland", "duration": 30.0}
    )
    jobs = spec.jobs()
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        for alg in algs:
            load_policy("ppo", alg.split(":", 1)[1])
        got = []
        _run_local(jobs, 2, lambda job, res: got.append(res), stall_seconds=60.0)
    finally:
        torch.set_num_threads(threads)
    assert [r["status"] for r in got] == ["done"] * len(algs), [r.get("error") for r in got]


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
