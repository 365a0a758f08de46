"""Dask executor: a study on a loopback LocalCluster gives the local executor's results."""

from __future__ import annotations

import os

import pytest

from patrol_env.study import StudySpec, load_results, run_study
from patrol_env.study.spec import available_algorithms

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")

IGNORE = ["wall_time", "cpu_time", "started", "finished", "worker", "summary"]


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes on 127.0.0.1, no dashboard."""
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as c:
        yield c


def spec() -> StudySpec:
    algs = ("RAND", *available_algorithms(("CR", "DTAG")))
    return StudySpec(
        name="d",
        algorithms=algs,
        seeds=(0, 1),
        grid={"noise": (0.0, 0.2)},
        config={"duration": 300.0, "n_robots": 4},
    )


def metrics(db):
    df = load_results(db).drop(columns=IGNORE).sort_values("job_id")
    return df.reset_index(drop=True)


@pytest.mark.slow
def test_dask_results_equal_local_results(cluster, tmp_path):
    """Every stored column except timing and worker is identical for Dask and local runs."""
    s = spec()
    local = run_study(s, tmp_path / "local.sqlite", workers=1, quiet=True)
    remote = run_study(
        s,
        tmp_path / "dask.sqlite",
        executor="dask",
        scheduler=cluster.scheduler_address,
        quiet=True,
    )
    assert local.done == remote.done == s.n_jobs
    a, b = metrics(tmp_path / "local.sqlite"), metrics(tmp_path / "dask.sqlite")
    assert a.equals(b)


@pytest.mark.slow
def test_dask_runs_happen_on_the_cluster_workers(cluster, tmp_path):
    """The stored worker of each Dask run is one of the cluster's worker processes."""
    db = tmp_path / "dask.sqlite"
    run_study(spec(), db, executor="dask", scheduler=cluster.scheduler_address, quiet=True)
    with distributed.Client(cluster) as client:
        pids = {str(p) for p in client.run(os.getpid).values()}
    workers = {w.rsplit(":", 1)[1] for w in load_results(db)["worker"]}
    assert workers <= pids and workers


@pytest.mark.slow
def test_dask_executor_resumes_like_the_local_one(cluster, tmp_path):
    """A Dask re-run of a finished study submits nothing."""
    db = tmp_path / "dask.sqlite"
    run_study(spec(), db, workers=1, quiet=True)
    again = run_study(spec(), db, executor="dask", scheduler=cluster.scheduler_address, quiet=True)
    assert again.ran == 0 and again.skipped == spec().n_jobs
