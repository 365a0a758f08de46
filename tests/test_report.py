"""Study report: every table and figure rendered, best-two marks, Pearson, missing data."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from patrol_env.cli import main as cli_main
from patrol_env.study import StudySpec, export, run_study, write_report
from patrol_env.study.report import mean_error_curves, pearson, summary_table
from patrol_env.study.spec import available_algorithms
from patrol_env.study.store import ResultStore, encode_array
from patrol_env.study.tables import best_two

FIGURES = ("connectivity_boxplot", "consensus_vs_connectivity", "tp_fp", "system_error",
           "trajectory", "network", "tradeoff")  # tradeoff: detection metrics (issue 14)
TABLES = ("Summary: average graph idleness and F-score",
          "Consensus on the anomaly: TP proportion and FP count", "Time to 85 % consensus",
          "Consensus time vs algebraic connectivity (Pearson)")


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """A small real study: RAND (+ CR) x noise 0, 0.1 x 3 seeds, 900 s on the office map."""
    db = tmp_path_factory.mktemp("study") / "r.sqlite"
    algs = ("RAND", *available_algorithms(("CR",)))
    spec = StudySpec(name="r", algorithms=algs, seeds=(0, 1, 2), grid={"noise": (0.0, 0.1)},
                     config={"duration": 900.0})
    run_study(spec, db, workers=2, quiet=True)
    return db


@pytest.fixture(scope="module")
def report(study_db, tmp_path_factory):
    """The report of the small study."""
    return write_report(study_db, tmp_path_factory.mktemp("report"))


def frame(rows):
    """A results-like DataFrame from (algorithm, noise, idleness, f, consensus_time) rows."""
    return pd.DataFrame([{"job_id": f"j{k}", "status": "done", "algorithm": a, "noise": p,
                          "seed": k, "avg_idleness": i, "f_score": f, "consensus_time": ct,
                          "tp_consensus": 1, "fp_consensus": 0, "algebraic_connectivity": 1.0 + k,
                          "n_robots": 4, "duration": 100.0, "map": "office"}
                         for k, (a, p, i, f, ct) in enumerate(rows)])


def test_report_writes_every_figure_as_png_and_svg(report):
    """Each of the six figures exists as a non-empty PNG and SVG file."""
    out = report["markdown"].parent
    for name in FIGURES:
        for ext in ("png", "svg"):
            f = out / "figures" / f"{name}.{ext}"
            assert f.is_file() and f.stat().st_size > 1000, f


def test_markdown_mentions_every_table_and_figure(report):
    """The Markdown report has each table heading and links each figure file."""
    md = report["markdown"].read_text()
    for title in TABLES:
        assert f"### {title}" in md
    for name in FIGURES:
        assert f"(figures/{name}.png)" in md and f"(figures/{name}.svg)" in md


def test_html_is_self_contained_with_every_table_and_figure(report):
    """The HTML page has each table and embeds every figure as base64, no external files."""
    page = report["html"].read_text()
    for title in TABLES:
        assert f"<h3>{title}</h3>" in page
    assert page.count("src='data:image/png;base64,") == len(FIGURES)
    assert not re.search(r"src=['\"](?!data:)", page)


def test_summary_table_has_a_row_per_algorithm_and_f_per_noise(report, study_db):
    """The summary table lists each algorithm once with an F column pair per noise level."""
    table = report["tables"][0]
    algs = [r[0] for r in table.rows]
    assert algs[0] == "RAND" and len(algs) == len(set(algs))
    assert "F mean (noise 0)" in table.columns and "F σ (noise 0.1)" in table.columns


def test_best_two_marks_with_ties():
    """Competition ranking: ties share a rank; a tie for best leaves no "second" mark."""
    assert best_two([3.0, 1.0, 2.0, None], higher=False) == {1: 1, 2: 2}
    assert best_two([0.9, 0.95, 0.95, 0.5], higher=True) == {1: 1, 2: 1}
    assert best_two([0.9, 0.95, 0.8, 0.9], higher=True) == {1: 1, 0: 2, 3: 2}
    assert best_two([float("nan"), None], higher=True) == {}


def test_summary_table_marks_lowest_idleness_and_highest_f():
    """Idleness 10/20/30 marks A best, B second; F 0.9/0.8/0.95 marks C best, A second."""
    df = frame([("A", 0.0, 10.0, 0.9, None), ("B", 0.0, 20.0, 0.8, None),
                ("C", 0.0, 30.0, 0.95, None)])
    t = summary_table(df, ["A", "B", "C"], [0.0])
    idl, f = t.columns.index("avg idleness mean (s)"), t.columns.index("F mean (noise 0)")
    assert {(i, j): m for (i, j), m in t.marks.items() if j == idl} == {(0, idl): 1, (1, idl): 2}
    assert {(i, j): m for (i, j), m in t.marks.items() if j == f} == {(2, f): 1, (0, f): 2}
    assert t.rows[0][idl] == "10" and "**10**" in t.markdown() and "_20_" in t.markdown()


def test_pearson_known_answer_and_degenerate_inputs():
    """A perfect line gives r = 1; two points or a constant input give n/a with the reason."""
    st = pearson(np.array([1.0, 2.0, 3.0, 4.0]), np.array([3.0, 5.0, 7.0, 9.0]))
    assert st["r"] == pytest.approx(1.0) and st["p"] < 1e-6 and st["n"] == 4
    two = pearson(np.array([1.0, 2.0]), np.array([1.0, 2.0]))
    assert two["r"] is None and "needs at least 3" in two["why"]
    const = pearson(np.array([1.0, 1.0, 1.0]), np.array([1.0, 2.0, 3.0]))
    assert const["r"] is None and "constant" in const["why"]


def test_mean_error_curve_is_the_sample_and_hold_average(tmp_path):
    """Two runs E = 0.5 -> 0.1 at t=10 and 0.5 -> 0.3 at t=20 average to 0.5, 0.3, 0.2."""
    jobs = StudySpec(seeds=(0, 1), config={"duration": 30.0}).jobs()
    with ResultStore(tmp_path / "x.sqlite") as store:
        for job, t1, e1 in ((jobs[0], 10.0, 0.1), (jobs[1], 20.0, 0.3)):
            s = encode_array(np.array([[0.0, 0.5, 0], [t1, e1, 0]]))
            store.write(job, {"status": "done", "summary": {"x": 1}, "series": {"series": s}})
        df = pd.DataFrame({"job_id": [j.job_id for j in jobs], "algorithm": "RAND",
                           "noise": 0.0})
        curves = mean_error_curves(store, df, np.array([5.0, 15.0, 25.0]))
    np.testing.assert_allclose(curves[0.0]["RAND"], [0.5, 0.3, 0.2], rtol=1e-6)


def test_report_without_consensus_or_series_says_so(tmp_path):
    """No run reached consensus and no database: the report still renders and says why."""
    df = frame([("A", 0.0, 10.0, 0.9, None), ("A", 0.0, 11.0, 0.8, None),
                ("B", 0.1, 12.0, 0.7, None)])
    out = write_report(df, tmp_path)
    md = out["markdown"].read_text()
    assert "not reached (0/2)" in md and "n/a: 0 run(s) reached consensus" in md
    assert any("needs the results database" in n for n in out["notes"])
    assert (tmp_path / "figures" / "consensus_vs_connectivity.png").is_file()


def test_report_lists_failed_runs(tmp_path):
    """Failed runs appear in their own table with the last line of their traceback."""
    df = frame([("A", 0.0, 10.0, 0.9, 50.0)])
    bad = df.iloc[[0]].assign(job_id="jx", status="failed", error="Traceback\nValueError: bad")
    out = write_report(pd.concat([df, bad], ignore_index=True), tmp_path)
    md = out["markdown"].read_text()
    assert "### Failed runs" in md and "ValueError: bad" in md and "1 failed" in md


def test_report_command_on_a_csv_export(study_db, tmp_path, capsys):
    """`patrol-env report X.csv --out DIR` renders the tables and the figures without series."""
    csv = export(study_db, tmp_path / "r.csv")
    assert cli_main(["report", str(csv), "--out", str(tmp_path / "rep")]) == 0
    assert "Summary: average graph idleness" in capsys.readouterr().out
    assert (tmp_path / "rep" / "figures" / "tp_fp.svg").is_file()
    assert "needs the results database" in (tmp_path / "rep" / "report.md").read_text()


def test_demo_command_prints_the_table_and_writes_the_report(tmp_path, capsys):
    """`patrol-env demo` (1 seed here) prints the summary table and writes report.html."""
    rc = cli_main(["demo", "--out", str(tmp_path / "demo"), "--seeds", "1", "--quiet"])
    assert rc == 0
    assert "| algorithm | runs | avg idleness mean (s)" in capsys.readouterr().out
    assert (tmp_path / "demo" / "report.html").is_file()
    assert (tmp_path / "demo" / "demo.sqlite").is_file()
