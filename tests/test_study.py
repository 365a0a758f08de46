"""Study definition and runner: validation, job identity, resume, failures, reproducibility."""

from __future__ import annotations

import shutil
import sqlite3

import numpy as np
import pytest

import baselines
from baselines.base import ScriptedPolicy
from patrol_env.cli import main as cli_main
from patrol_env.study import StudyError, StudySpec, load_results, load_toml, run_study
from patrol_env.study import runner as runner_mod
from patrol_env.study.runner import compact_series, run_job
from patrol_env.study.spec import available_algorithms
from tests.helpers import patrolling_sim_map

SHORT = {"duration": 300.0, "n_robots": 4}


def small_spec(**kw) -> StudySpec:
    algs = ("RAND", *[a for a in available_algorithms(("CR",))])
    d = {
        "name": "small",
        "algorithms": algs,
        "seeds": (0, 1),
        "grid": {"noise": (0.0, 0.1)},
        "config": dict(SHORT),
    }
    d.update(kw)
    return StudySpec(**d)


def n_rows(db) -> int:
    with sqlite3.connect(db) as con:
        return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]


class Exploding(ScriptedPolicy):
    """A policy that raises at its first decision (failure injection)."""

    name = "BOOM"
    defaults = {"message": "boom"}

    def decide(self, i: int) -> int:
        raise RuntimeError(self.message)


@pytest.fixture
def boom(monkeypatch):
    """Register the exploding policy as algorithm BOOM for the duration of a test."""
    monkeypatch.setitem(baselines.ALGORITHMS, "BOOM", "tests.test_study:Exploding")


# ---- job identity ------------------------------------------------------------------------------
def test_job_ids_are_stable_and_distinct():
    """The same study expands to the same job ids; seeds, noise and algorithms give distinct ids."""
    a, b = small_spec().jobs(), small_spec().jobs()
    assert [j.job_id for j in a] == [j.job_id for j in b]
    assert len({j.job_id for j in a}) == len(a) == small_spec().n_jobs


def test_job_id_ignores_int_float_spelling():
    """duration=300 and duration=300.0 are the same episode, hence the same job id."""
    a = StudySpec(config={"duration": 300}).jobs()[0]
    b = StudySpec(config={"duration": 300.0}).jobs()[0]
    assert a.job_id == b.job_id


def test_job_id_identifies_a_map_file_by_content(tmp_path):
    """A copy of a .graph file under another path yields the same job id."""
    src = patrolling_sim_map("cumberland")
    dst = tmp_path / "copy.graph"
    shutil.copy(src, dst)
    cfg = {"anomalies": (30,), "start_vertices": (30, 0, 12, 22, 33, 4, 26, 6)}
    a = StudySpec(grid={"map": (str(src),)}, config=cfg).jobs()[0]
    b = StudySpec(grid={"map": (str(dst),)}, config=cfg).jobs()[0]
    assert a.job_id == b.job_id and a.map != b.map


def test_jobs_resolve_default_start_vertices_and_anomalies():
    """Each job's config holds the start vertices and anomaly that the env's default rule picks."""
    import patrol_env

    job = StudySpec(config=SHORT).jobs()[0]
    env = patrol_env.make("office", **SHORT)
    env.reset(seed=0)
    rec = env.unwrapped.record()
    assert tuple(job.config["start_vertices"]) == tuple(rec["start_vertices"])
    assert tuple(job.config["anomalies"]) == tuple(rec["anomalies"])


def test_job_action_mode_comes_from_the_algorithm():
    """Every job's action_mode equals its policy class's action_mode."""
    algs = available_algorithms()
    for job in StudySpec(algorithms=algs, config=SHORT).jobs():
        assert job.config["action_mode"] == baselines.policy_class(job.algorithm).action_mode


# ---- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, match",
    [
        ({"algorithms": ("NOPE",)}, "unknown algorithm"),
        ({"grid": {"map": ("no_such_map",)}}, "unknown map"),
        ({"grid": {"noise": (0.0, 1.5)}}, "noise"),
        ({"grid": {"noise": (-0.1,)}}, "noise"),
        ({"config": {"comm_rang": 5.0}}, "unknown config field"),
        ({"config": {"action_mode": "any"}}, "set by the study runner"),
        ({"config": {"noise": 0.1}, "grid": {"noise": (0.0,)}}, "both fixed"),
        ({"params": {"CR": {"x": 1}}, "algorithms": ("RAND",)}, "not in the study"),
        ({"seeds": (-1,)}, "non-negative"),
        ({"seeds": ()}, "at least one"),
    ],
)
def test_invalid_studies_are_rejected_at_definition(kw, match):
    """A malformed study raises StudyError naming the problem when it is defined."""
    with pytest.raises(StudyError, match=match):
        StudySpec(**kw)


def test_map_dependent_errors_are_rejected_before_any_run(tmp_path):
    """A start vertex outside the map or an unknown algorithm parameter fails before a run."""
    db = tmp_path / "x.sqlite"
    bad_vertex = StudySpec(config={"n_robots": 1, "start_vertices": (999,)})
    with pytest.raises(StudyError, match="not a vertex"):
        run_study(bad_vertex, db, workers=1, quiet=True)
    bad_param = StudySpec(algorithms=("RAND",), params={"RAND": {"speedy": 1}})
    with pytest.raises(StudyError, match="cannot be built"):
        run_study(bad_param, db, workers=1, quiet=True)
    assert not db.exists()


# ---- running, resume, failures -----------------------------------------------------------------
@pytest.mark.slow
def test_small_study_stores_one_done_row_per_job(tmp_path):
    """Every job of a small study ends as one 'done' row with its metrics and series."""
    db = tmp_path / "s.sqlite"
    spec = small_spec()
    res = run_study(spec, db, workers=2, quiet=True)
    df = load_results(db)
    assert res.done == res.ran == spec.n_jobs == len(df)
    assert set(df["status"]) == {"done"} and set(df["attempts"]) == {1}
    assert df["avg_idleness"].notna().all() and set(df["noise"]) == {0.0, 0.1}
    with sqlite3.connect(db) as con:
        kinds = con.execute("SELECT kind, COUNT(*) FROM series GROUP BY kind").fetchall()
    counts = dict(kinds)
    assert counts["series"] == counts["exchanges"] == spec.n_jobs
    assert counts["routes"] == spec.n_jobs // 2  # trajectory_seeds = (0,), half the runs


@pytest.mark.slow
def test_rerun_skips_finished_jobs_and_resumes_missing_ones(tmp_path):
    """A second run executes nothing; after deleting one row exactly that job runs again."""
    db = tmp_path / "r.sqlite"
    spec = small_spec()
    run_study(spec, db, workers=1, quiet=True)
    again = run_study(spec, db, workers=1, quiet=True)
    assert again.ran == 0 and again.skipped == spec.n_jobs
    victim = spec.jobs()[3].job_id
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM runs WHERE job_id = ?", (victim,))
    third = run_study(spec, db, workers=1, quiet=True)
    assert third.ran == 1
    assert set(load_results(db)["attempts"]) == {1}


def test_failing_run_is_stored_with_traceback_and_study_goes_on(tmp_path, boom):
    """BOOM runs are stored as failed with their traceback; the RAND runs still finish."""
    db = tmp_path / "f.sqlite"
    spec = StudySpec(algorithms=("RAND", "BOOM"), seeds=(0, 1), config=SHORT)
    res = run_study(spec, db, workers=1, quiet=True)
    df = load_results(db)
    assert (res.done, res.failed) == (2, 2)
    failed = df[df["status"] == "failed"]
    assert set(failed["algorithm"]) == {"BOOM"} and failed["avg_idleness"].isna().all()
    assert all("Traceback" in e and "RuntimeError: boom" in e for e in failed["error"])
    assert (df.loc[df["status"] == "done", "algorithm"] == "RAND").all()


def test_failed_runs_are_skipped_unless_retry_failed(tmp_path, boom):
    """A re-run leaves failed jobs alone; --retry-failed runs them again (attempts 2)."""
    db = tmp_path / "f.sqlite"
    spec = StudySpec(algorithms=("BOOM",), config=SHORT)
    run_study(spec, db, workers=1, quiet=True)
    assert run_study(spec, db, workers=1, quiet=True).ran == 0
    assert run_study(spec, db, workers=1, quiet=True, retry_failed=True).ran == 1
    assert load_results(db)["attempts"].tolist() == [2]


def test_interrupt_keeps_finished_runs_and_resume_completes(tmp_path, monkeypatch):
    """Ctrl-C after two runs leaves two rows; the re-run executes only the remaining jobs."""
    db = tmp_path / "i.sqlite"
    spec = small_spec(algorithms=("RAND",))
    calls = {"n": 0}
    real = runner_mod.run_job

    def flaky(job):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(runner_mod, "run_job", flaky)
    res = run_study(spec, db, workers=1, quiet=True)
    assert res.interrupted and n_rows(db) == 2
    monkeypatch.setattr(runner_mod, "run_job", real)
    assert run_study(spec, db, workers=1, quiet=True).ran == spec.n_jobs - 2
    assert n_rows(db) == spec.n_jobs


@pytest.mark.slow
def test_same_job_same_metrics_in_process_and_in_a_pool(tmp_path):
    """The metrics of every job are identical whether run in-process or on 2 worker processes."""
    spec = small_spec()
    run_study(spec, tmp_path / "a.sqlite", workers=1, quiet=True)
    run_study(spec, tmp_path / "b.sqlite", workers=2, quiet=True)
    drop = ["wall_time", "cpu_time", "started", "finished", "worker", "summary"]
    a = load_results(tmp_path / "a.sqlite").drop(columns=drop).sort_values("job_id")
    b = load_results(tmp_path / "b.sqlite").drop(columns=drop).sort_values("job_id")
    assert a.reset_index(drop=True).equals(b.reset_index(drop=True))


def test_run_job_twice_gives_identical_summaries():
    """run_job is deterministic: two executions of one job agree on every metric but wall time."""
    job = small_spec().jobs()[1]
    a, b = run_job(job), run_job(job)
    assert a["status"] == b["status"] == "done"
    a["summary"].pop("wall_time")
    b["summary"].pop("wall_time")
    assert a["summary"] == b["summary"] and a["series"] == b["series"]


def test_compact_series_resamples_long_series_with_sample_and_hold():
    """A 4-event series squeezed to 3 points holds the last value at or before each sample."""
    rows = [(0.0, 0.5, 0), (1.0, 0.4, 1), (3.0, 0.2, 2), (4.0, 0.1, 3)]
    out = compact_series(rows, max_points=3)
    np.testing.assert_allclose(out, [[0.0, 0.5, 0], [2.0, 0.4, 1], [4.0, 0.1, 3]])
    assert compact_series(rows, max_points=10).shape == (4, 3)


# ---- definitions from TOML and the command line ------------------------------------------------
def test_toml_study_file(tmp_path):
    """A TOML file gives the grid, seeds count, fixed config and per-algorithm parameters."""
    f = tmp_path / "s.toml"
    f.write_text(
        '[study]\nname = "t"\nalgorithms = ["RAND"]\nseeds = 3\n'
        '[study.grid]\nnoise = [0.0, 0.2]\nmap = ["office"]\n'
        "[study.config]\nduration = 600\nanomalies = [5]\n"
    )
    spec = load_toml(f)
    assert spec.seeds == (0, 1, 2) and spec.grid["noise"] == (0.0, 0.2)
    assert spec.config == {"duration": 600, "anomalies": (5,)} and spec.n_jobs == 6


def test_toml_with_unknown_key_is_rejected(tmp_path):
    """A misspelt study key in a TOML file raises StudyError naming it."""
    f = tmp_path / "s.toml"
    f.write_text('algoritms = ["RAND"]\n')
    with pytest.raises(StudyError, match="algoritms"):
        load_toml(f)


def test_cli_study_runs_and_rejects_bad_input(tmp_path, capsys):
    """`patrol-env study` stores the grid it is given; an unknown algorithm exits 2 untouched."""
    db = tmp_path / "c.sqlite"
    args = [
        "study",
        "--alg",
        "RAND",
        "--noise",
        "0,0.1",
        "--seeds",
        "2",
        "--duration",
        "120",
        "--robots",
        "3",
        "--db",
        str(db),
        "--workers",
        "1",
        "--quiet",
    ]
    assert cli_main(args) == 0
    df = load_results(db)
    assert len(df) == 4 and set(df["n_robots"]) == {3} and set(df["duration"]) == {120.0}
    assert cli_main(["study", "--alg", "XYZ", "--db", str(tmp_path / "d.sqlite")]) == 2
    assert "unknown algorithm" in capsys.readouterr().err
    assert not (tmp_path / "d.sqlite").exists()


def test_cli_reference_preset_dry_run(capsys):
    """The reference preset on cumberland expands to 10 x 4 x 20 = 800 jobs."""
    path = patrolling_sim_map("cumberland")
    assert cli_main(["study", "--preset", "reference", "--map", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert f"{len(baselines.CLASSIC) * 4 * 20} jobs" in out


def test_learned_model_is_one_more_algorithm_identified_by_content(tmp_path, monkeypatch):
    """A KIND:PATH algorithm runs through agents.load_policy; editing the file changes its ids."""
    import agents

    monkeypatch.setattr(agents, "load_policy", lambda kind, path, **kw: baselines.make("RAND"))
    model = tmp_path / "m.zip"
    model.write_bytes(b"weights v1")
    spec = StudySpec(algorithms=("RAND", f"fake:{model}"), config=SHORT)
    res = run_study(spec, tmp_path / "m.sqlite", workers=1, quiet=True)
    assert res.done == 2
    # results label a model by its kind and file (no env config here: PPO) and not its path
    assert set(load_results(tmp_path / "m.sqlite")["algorithm"]) == {"RAND", "PPO m"}
    before = spec.jobs()[1].job_id
    model.write_bytes(b"weights v2")
    assert (
        spec.jobs()[1].job_id != before
        and spec.jobs()[0].job_id == StudySpec(algorithms=("RAND",), config=SHORT).jobs()[0].job_id
    )


def test_baseline_names_are_case_insensitive_and_canonical():
    """'rand' and 'RAND' name the same algorithm and the same jobs."""
    assert StudySpec(algorithms=("rand",)).algorithms == ("RAND",)
    assert StudySpec(algorithms=("rand",)).jobs()[0].job_id == StudySpec().jobs()[0].job_id


def test_job_ids_do_not_depend_on_invalid_action():
    """The invalid-action default changed from "raise" to "keep" and changes no episode whose
    actions are valid: a job's id is the same under either mode (so a study stored under the
    old default is not run again for it)."""
    kw = dict(algorithms=("RAND", "CR"), seeds=(0, 1), grid={"noise": (0.0, 0.1)})
    spec = StudySpec(name="small", config={"duration": 600.0}, **kw)
    ids = [j.job_id for j in spec.jobs()]
    for mode in ("raise", "keep"):
        other = StudySpec(name="small", config={"duration": 600.0, "invalid_action": mode}, **kw)
        assert [j.job_id for j in other.jobs()] == ids


def test_stored_job_ids_survive_new_config_fields():
    """Job ids of event-simulator runs are those the store held before the body backend's
    fields existed (ids computed with the code of commit cee2edb), so a resumed study re-runs
    nothing; under backend="navground" the same job is another one."""
    assert StudySpec().jobs()[0].job_id == "d4aab9b6d948109c2ef3"
    spec = StudySpec(
        algorithms=("SEBS", "CBLS"),
        seeds=(0, 1),
        config={"map": "cumberland", "fidelity": "ros", "noise": 0.1},
    )
    assert [j.job_id for j in spec.jobs()] == [
        "40f7bc7736ff7a7afcfd",
        "86d1563c71d8308cf151",
        "7efc49a4fc0edf203a45",
        "42d2009312415df78f4a",
    ]
    bodies = StudySpec(config={"backend": "navground"}).jobs()[0]
    assert bodies.job_id != StudySpec().jobs()[0].job_id
