"""The conditions axis, the resilience preset and its report section (docs/study.md, The
resilience preset)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import fields

import numpy as np
import pandas as pd
import pytest

import baselines
from patrol_env.cli import main as cli_main
from patrol_env.config import PatrolConfig
from patrol_env.study import StudyError, StudySpec, load_results, load_toml, run_study
from patrol_env.study.analysis import (
    condition_failures,
    condition_order,
    degradation_rows,
    degradation_table,
    failure_times,
    fault_windows,
    value_at,
    window_mean,
    window_metrics,
)
from patrol_env.study.plots import resilience_figure
from patrol_env.study.report import scenarios, write_report
from patrol_env.study.runner import run_job
from patrol_env.study.spec import Job, canonical_json, preset
from patrol_env.study.store import ResultStore, encode_array

SHORT = {"duration": 300.0, "n_robots": 3}
CONDITIONS = {"none": {}, "short_range": {"comm_range": 2.5}}


def cond_spec(**kw) -> StudySpec:
    d = {
        "name": "cond",
        "algorithms": ("RAND", "CR"),
        "seeds": (0, 1),
        "config": dict(SHORT),
        "conditions": CONDITIONS,
    }
    d.update(kw)
    return StudySpec(**d)


# ---- the conditions axis -----------------------------------------------------------------------
def test_every_grid_point_runs_under_every_condition():
    """2 noise levels x 2 conditions x 2 algorithms x 2 seeds = 16 distinct jobs; a condition's
    overrides are in its jobs' config, the other jobs keep the default."""
    spec = cond_spec(grid={"noise": (0.0, 0.1)})
    jobs = spec.jobs()
    assert spec.n_jobs == len(jobs) == 16
    assert len({j.job_id for j in jobs}) == 16
    default = PatrolConfig().comm_range
    for j in jobs:
        assert j.condition in CONDITIONS
        want = 2.5 if j.condition == "short_range" else default
        assert j.config["comm_range"] == want
    assert {(j.condition, j.config["noise"]) for j in jobs} == {
        (c, p) for c in CONDITIONS for p in (0.0, 0.1)
    }


def test_condition_name_is_part_of_the_job_key():
    """The same overrides under another name are other runs; a study without conditions keeps
    its job ids (its key has no condition entry)."""
    a = cond_spec(conditions={"none": {}}).jobs()
    b = cond_spec(conditions={"baseline": {}}).jobs()
    plain = cond_spec(conditions={}).jobs()
    assert [j.config for j in a] == [j.config for j in b] == [j.config for j in plain]
    ids_a, ids_b, ids_p = ({j.job_id for j in x} for x in (a, b, plain))
    assert ids_a.isdisjoint(ids_b) and ids_a.isdisjoint(ids_p)
    for j in plain:
        assert "condition" not in j.key and j.condition is None
        want = hashlib.sha256(canonical_json(j.key).encode()).hexdigest()[:20]
        assert j.job_id == want
    assert all(j.key["condition"] == "none" for j in a)


@pytest.mark.parametrize(
    "conditions, match",
    [
        ({"x": {"no_such_field": 1}}, "unknown config field 'no_such_field'"),
        ({"x": {"duration": 60.0}}, "also fixed"),
        ({"x": {"record_series": False}}, "cannot be a condition"),
        ({"x": {"comm_range": -1.0}}, "invalid configuration"),
        ({"x": 2.5}, "must be a table"),
        ({"": {}}, "non-empty string"),
        ([("x", {})], "name -> overrides"),
    ],
)
def test_bad_conditions_are_rejected_at_definition(conditions, match):
    with pytest.raises(StudyError, match=match):
        cond_spec(conditions=conditions)


def test_a_condition_field_may_not_also_be_a_grid_axis():
    with pytest.raises(StudyError, match="also varied"):
        cond_spec(grid={"comm_range": (2.0, 3.0)})


def test_conditions_survive_to_dict_and_toml(tmp_path):
    """to_dict -> from_dict and a TOML [conditions.NAME] table give the same jobs."""
    spec = cond_spec()
    ids = [j.job_id for j in spec.jobs()]
    again = StudySpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert [j.job_id for j in again.jobs()] == ids
    toml = tmp_path / "c.toml"
    toml.write_text(
        'name = "cond"\nalgorithms = ["RAND", "CR"]\nseeds = 2\n'
        "[config]\nduration = 300.0\nn_robots = 3\n"
        "[conditions.none]\n[conditions.short_range]\ncomm_range = 2.5\n"
    )
    assert [j.job_id for j in load_toml(toml).jobs()] == ids


def test_conditions_are_cached_and_replayable_from_the_stored_config(tmp_path):
    """A second run stores nothing new; the condition is a results column; a job rebuilt from
    a stored row (its config and condition) has the stored id and gives the stored metrics."""
    spec = cond_spec(seeds=(0,))
    db = tmp_path / "c.sqlite"
    first = run_study(spec, db, workers=1, quiet=True)
    assert first.done == 4
    again = run_study(spec, db, workers=1, quiet=True)
    assert again.ran == 0 and again.skipped == 4
    df = load_results(db)
    assert sorted(df["condition"]) == ["none", "none", "short_range", "short_range"]
    assert set(df[df["condition"] == "short_range"]["comm_range"]) == {2.5}
    import sqlite3

    with sqlite3.connect(db) as con:
        row = con.execute(
            "SELECT job_id, map, map_id, algorithm, params, seed, config, condition, "
            "avg_idleness, worst_idleness FROM runs WHERE condition = 'short_range' "
            "AND algorithm = 'CR'"
        ).fetchone()
    jid, m, mid, alg, params, seed, cfg, cond, avg, worst = row
    job = Job(m, json.loads(cfg), alg, json.loads(params), seed, mid, condition=cond)
    assert job.job_id == jid
    res = run_job(job)
    assert res["status"] == "done"
    assert res["summary"]["avg_idleness"] == pytest.approx(avg, rel=1e-12)
    assert res["summary"]["worst_idleness"] == pytest.approx(worst, rel=1e-12)


# ---- the resilience preset ---------------------------------------------------------------------
def test_resilience_preset_definition():
    """The preset as documented: cumberland, 6 robots, 1800 s, ros, the classics, 20 seeds and
    the five fault conditions with robot_2 failing at 300 s and robot_4 at 1100 s."""
    d = preset("resilience")
    assert d["grid"]["map"] == ("cumberland",)
    assert d["config"] == {"fidelity": "ros", "n_robots": 6, "duration": 1800.0}
    assert d["algorithms"] == tuple(baselines.CLASSIC) and len(d["algorithms"]) == 10
    assert d["seeds"] == tuple(range(20))
    fails = ((300.0, 2), (1100.0, 4))
    assert d["conditions"] == {
        "none": {},
        "failures": {"failures": fails},
        "loss_0.5": {"message_loss": 0.5, "exchange_loss": 0.5},
        "loss_0.9": {"message_loss": 0.9, "exchange_loss": 0.9},
        "both": {"failures": fails, "message_loss": 0.9, "exchange_loss": 0.9},
    }


def test_resilience_preset_is_validated_through_patrol_config():
    """The preset's override fields are checked against PatrolConfig's fields: refused by name
    while a fault field is missing from this build, accepted (1000 jobs) once all exist."""
    d = preset("resilience")
    known = {f.name for f in fields(PatrolConfig)}
    missing = sorted({k for over in d["conditions"].values() for k in over} - known)
    if missing:
        with pytest.raises(StudyError, match="unknown config field '(" + "|".join(missing) + ")'"):
            StudySpec.from_dict(d)
    else:
        assert StudySpec.from_dict(d).n_jobs == 1000


def test_resilience_preset_expands_to_1000_jobs(capsys):
    spec = StudySpec.from_dict(preset("resilience"))
    jobs = spec.jobs()
    assert spec.n_jobs == len(jobs) == 10 * 5 * 20
    by = {j.condition: j.config for j in jobs if j.seed == 0 and j.algorithm == "CR"}
    assert json.loads(json.dumps(by["failures"]["failures"])) == [[300.0, 2], [1100.0, 4]]
    assert by["both"]["message_loss"] == by["both"]["exchange_loss"] == 0.9
    assert by["none"]["failure_mode"] == "stop"
    assert cli_main(["study", "--preset", "resilience", "--dry-run"]) == 0
    assert "1000 jobs" in capsys.readouterr().out


@pytest.mark.slow
def test_resilience_preset_smoke_run_and_report(tmp_path):
    """Two algorithms, one seed, 1200 s: the report's figure marks 300 and 1100 s and the table
    has the windows [300, 1100] and [1100, 1200]."""
    db, out = tmp_path / "r.sqlite", tmp_path / "rep"
    args = ["study", "--preset", "resilience", "--alg", "RAND,CR", "--seeds", "1"]
    args += ["--duration", "1200", "--db", str(db), "--report", str(out), "--quiet"]
    assert cli_main(args) == 0
    md = (out / "report.md").read_text()
    assert "## Resilience" in md
    assert "| [300, 1100] | failures | RAND |" in md and "| [1100, 1200] | both | CR |" in md
    assert "failures: 300 s, 1100 s" in md


# ---- window metrics on known curves ------------------------------------------------------------
def test_failure_times_and_windows():
    assert failure_times(((1100.0, 4), (300.0, 2))) == (300.0, 1100.0)
    assert failure_times("[300.0, 2],[1100.0, 4]") == (300.0, 1100.0)  # a results-table cell
    assert failure_times("[[300.0, 2], [300.0, 4]]") == (300.0,)
    assert failure_times(None) == failure_times(math.nan) == failure_times("") == ()
    assert fault_windows((300.0, 1100.0), 1800.0) == [(300.0, 1100.0), (1100.0, 1800.0)]
    assert fault_windows((), 600.0) == [(0.0, 600.0)]
    assert fault_windows((900.0,), 600.0) == [(0.0, 600.0)]  # after the end: no window
    df = pd.DataFrame(
        {
            "condition": ["none", "failures", "both", "none"],
            "failures": [None, "[300.0, 2],[1100.0, 4]", "[1100.0, 4]", None],
        }
    )
    assert condition_failures(df) == {
        "none": (),
        "failures": (300.0, 1100.0),
        "both": (1100.0,),
    }
    assert condition_order(df) == list(condition_failures(df)) == ["none", "both", "failures"]


def test_window_mean_of_known_curves():
    """Linear ramps have the mean of their end values; a sawtooth sampled at its corners has
    the mean of its teeth; window ends between samples are interpolated."""
    t = np.arange(0.0, 1801.0, 5.0)
    ramp = 10.0 + 0.5 * t
    assert window_mean(t, ramp, 300.0, 1100.0) == pytest.approx(10.0 + 0.5 * 700.0)
    assert window_mean(t, ramp, 1100.0, 1800.0) == pytest.approx(10.0 + 0.5 * 1450.0)
    assert window_mean(t, t, 302.0, 398.0) == pytest.approx(350.0)
    # idleness that grows 0 -> 100 s and drops to 0 every 100 s (drops sampled twice)
    ts = np.repeat(np.arange(0.0, 1801.0, 100.0), 2)[1:-1]
    ys = np.tile([0.0, 100.0], len(ts) // 2)
    assert window_mean(ts, ys, 300.0, 1100.0) == pytest.approx(50.0)
    # one tooth of 200 s from 1100 s: 1100..1300 rises 0 -> 200, then flat at 0 to 1800
    tt, yy = np.array([0.0, 1100.0, 1300.0, 1300.0, 1800.0]), np.array([0, 0, 200, 0, 0.0])
    assert window_mean(tt, yy, 1100.0, 1800.0) == pytest.approx(200.0 * 200.0 / 2.0 / 700.0)
    with pytest.raises(ValueError, match="empty window"):
        window_mean(t, t, 5.0, 5.0)


def test_value_at_holds_the_last_event():
    s = np.array([[0.0, 0.1], [500.0, 0.4], [1100.0, 0.9]])
    assert [value_at(s, x) for x in (0.0, 499.9, 500.0, 1099.0, 1100.0, 1800.0)] == [
        0.1,
        0.1,
        0.4,
        0.4,
        0.9,
        0.9,
    ]


def _synthetic_db(tmp_path):
    """Runs with hand-made series: idleness constant per run, F a step per run."""
    db = tmp_path / "syn.sqlite"
    t = np.linspace(0.0, 1800.0, 361)
    idle = {("none", 0): 100.0, ("none", 1): 120.0, ("failures", 0): 150.0, ("failures", 1): 180.0}
    # F: none 0.8 throughout; failures 0.6, dropping to 0.4 at 1000 s (seed 0) / 1500 s (seed 1)
    f_series = {
        ("none", 0): [(0.0, 0.8)],
        ("none", 1): [(0.0, 0.8)],
        ("failures", 0): [(0.0, 0.6), (1000.0, 0.4)],
        ("failures", 1): [(0.0, 0.6), (1500.0, 0.4)],
    }
    with ResultStore(db) as store:
        for (cond, seed), level in idle.items():
            job = Job(
                "office",
                {"duration": 1800.0, "n_robots": 6, "noise": 0.0},
                "CR",
                {},
                seed,
                "builtin:office",
                condition=cond,
            )
            curve = np.column_stack([t, np.full_like(t, level), np.full_like(t, 2 * level)])
            store.write(
                job,
                {
                    "status": "done",
                    "summary": {"avg_idleness": level},
                    "series": {
                        "idleness": encode_array(curve),
                        "f_score": encode_array(np.array(f_series[cond, seed])),
                    },
                },
            )
    return db


def test_degradation_against_the_fault_free_runs_by_hand(tmp_path):
    """Idleness: none 100, 120 -> 110; failures 150, 180 -> 165: +55 s, +50 %.  F at 1100 s:
    none 0.8; failures 0.4 (seed 0) and 0.6 (seed 1) -> 0.5: -0.3, -37.5 %; at 1800 s both
    seeds 0.4: -0.4, -50 %."""
    db = _synthetic_db(tmp_path)
    df = load_results(db)
    windows = fault_windows((300.0, 1100.0), 1800.0)
    with ResultStore(db, readonly=True) as store:
        wm = window_metrics(store, df, windows)
    assert len(wm) == 4 * 2
    rows = degradation_rows(wm, ["CR"], ["none", "failures"], windows)
    assert [(r["window"], r["condition"]) for r in rows] == [
        ((300.0, 1100.0), "failures"),
        ((1100.0, 1800.0), "failures"),
    ]
    for r in rows:
        assert r["runs"] == 2
        assert r["idleness_base"] == pytest.approx(110.0)
        assert r["idleness"] == pytest.approx(165.0)
        assert r["idleness_change"] == pytest.approx(55.0)
        assert r["idleness_rel"] == pytest.approx(50.0)
        assert r["f_score_base"] == pytest.approx(0.8)
    first, last = rows
    assert first["f_score"] == pytest.approx(0.5)
    assert first["f_score_change"] == pytest.approx(-0.3)
    assert first["f_score_rel"] == pytest.approx(-37.5)
    assert last["f_score"] == pytest.approx(0.4)
    assert last["f_score_rel"] == pytest.approx(-50.0)
    table = degradation_table(wm, ["CR"], ["none", "failures"], windows)
    assert table.rows[0][:5] == ["[300, 1100]", "failures", "CR", "2", "110"]
    assert table.rows[0][6:] == ["+55", "+50.0 %", "0.800", "0.500 ± 1.271", "-0.300", "-37.5 %"]
    assert table.rows[1][7] == "+50.0 %" and table.rows[1][11] == "-50.0 %"


def test_figure_marks_each_conditions_failure_times():
    grid = np.linspace(0.0, 1800.0, 7)
    runs = np.vstack([grid, grid + 10.0])
    curves = {c: {"CR": runs, "RAND": runs * 2} for c in ("none", "failures", "both")}
    fails = {"none": (), "failures": (300.0, 1100.0), "both": (1100.0,)}
    fig = resilience_figure(curves, grid, ["RAND", "CR"], fails, ["none", "failures", "both"])
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_title()]
    assert [ax.get_title() for ax in axes] == [
        "condition none",
        "condition failures",
        "condition both",
    ]
    for ax, cond in zip(axes, ("none", "failures", "both")):
        marks = sorted(
            float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_gid() == "failure"
        )
        assert marks == list(fails[cond])
        algo = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_gid() != "failure"}
        np.testing.assert_allclose(algo["CR"].get_ydata(), grid + 5.0)  # mean over the runs
        np.testing.assert_allclose(algo["RAND"].get_ydata(), 2 * grid + 10.0)
    # one y-scale for every panel: the highest mean curve (RAND, 2 * 1800 + 10) and 5 % room
    assert {ax.get_ylim() for ax in axes} == {(0.0, 1.05 * 3610.0)}


# ---- end to end --------------------------------------------------------------------------------
@pytest.mark.slow
def test_tiny_study_with_conditions_writes_the_resilience_section(tmp_path):
    """2 algorithms x 2 seeds x 2 conditions (an existing field): the report has one scenario
    per condition and the resilience section, whose fault-free columns are the none runs'
    window means recomputed from their stored series."""
    spec = cond_spec()
    db, out = tmp_path / "t.sqlite", tmp_path / "rep"
    assert run_study(spec, db, workers=1, quiet=True).done == 8
    res = write_report(db, out, study="cond")
    assert res["sections"][:3] == ["setup", "resilience", "results-0"]  # the summary leads
    df = load_results(db)
    assert [label for label, _ in scenarios(df)] == [
        "condition=none",
        "condition=short_range",
    ]
    table = next(t for t in res["tables"] if t.title.startswith("Degradation"))
    assert [r[:4] for r in table.rows] == [
        ["[0, 300]", "short_range", "RAND", "2"],
        ["[0, 300]", "short_range", "CR", "2"],
    ]
    with ResultStore(db, readonly=True) as store:
        for row in table.rows:
            base = df[(df["condition"] == "none") & (df["algorithm"] == row[2])]
            means = [
                window_mean(s[:, 0], s[:, 1], 0.0, 300.0)
                for s in (store.series(j, "idleness") for j in base["job_id"])
            ]
            assert float(row[4]) == pytest.approx(np.mean(means), abs=0.06)
            f_end = [store.series(j, "f_score")[-1, 1] for j in base["job_id"]]
            assert float(row[8]) == pytest.approx(np.mean(f_end), abs=6e-4)
            assert float(row[8]) == pytest.approx(base["f_score"].mean(), abs=6e-4)
    md, page = (out / "report.md").read_text(), (out / "report.html").read_text()
    assert "## Resilience: faults against the fault-free runs" in md
    assert "### Degradation under faults against the fault-free runs" in md
    assert "figures/resilience_idleness.png" in md
    assert "**Figure 1. Change under faults against the fault-free runs, in %.**" in md
    assert md.index("## Resilience") < md.index("## Scenario: condition=none")
    assert (out / "figures" / "resilience_change.svg").is_file()
    assert "<section id='resilience'>" in page and "Idleness over time per fault condition" in page
    assert (out / "figures" / "resilience_idleness.svg").is_file()


@pytest.mark.slow
def test_report_without_conditions_has_no_resilience_section(tmp_path):
    spec = cond_spec(conditions={}, seeds=(0,), algorithms=("RAND",))
    db = tmp_path / "p.sqlite"
    run_study(spec, db, workers=1, quiet=True)
    res = write_report(db, tmp_path / "rep")
    assert "resilience" not in res["sections"]
    assert "Resilience" not in (tmp_path / "rep" / "report.md").read_text()


@pytest.mark.slow
def test_cli_runs_a_study_with_conditions_from_toml(tmp_path, capsys):
    toml = tmp_path / "c.toml"
    toml.write_text(
        'name = "cond"\nalgorithms = ["RAND"]\nseeds = 1\n'
        "[config]\nduration = 120.0\nn_robots = 3\n"
        "[conditions.none]\n[conditions.short_range]\ncomm_range = 2.5\n"
    )
    assert cli_main(["study", "--config", str(toml), "--dry-run"]) == 0
    assert "2 jobs" in capsys.readouterr().out
    db, out = tmp_path / "c.sqlite", tmp_path / "rep"
    args = ["study", "--config", str(toml), "--db", str(db), "--report", str(out), "--quiet"]
    assert cli_main(args) == 0
    assert "## Resilience" in (out / "report.md").read_text()


@pytest.mark.slow
def test_resilience_section_per_combination_of_the_other_grid_axes(tmp_path):
    """Conditions crossed with two noise levels: a resilience section per noise level, each
    comparing only the runs of its level."""
    spec = cond_spec(grid={"noise": (0.0, 0.1)}, seeds=(0,), algorithms=("RAND",))
    db, out = tmp_path / "n.sqlite", tmp_path / "rep"
    run_study(spec, db, workers=1, quiet=True)
    res = write_report(db, out)
    assert [s for s in res["sections"] if s.startswith("resilience")] == [
        "resilience-0",
        "resilience-1",
    ]
    tabs = [t for t in res["tables"] if t.title.startswith("Degradation")]
    assert [[r[:4] for r in t.rows] for t in tabs] == [
        [["[0, 300]", "short_range", "RAND", "1"]]
    ] * 2
    md = (out / "report.md").read_text()
    assert "## Resilience: faults against the fault-free runs (noise=0.0)" in md
    assert "## Resilience: faults against the fault-free runs (noise=0.1)" in md
    for k in (0, 1):
        assert (out / "figures" / f"resilience_idleness_{k}.png").is_file()
