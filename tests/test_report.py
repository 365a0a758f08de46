"""Study report: every table and figure rendered, best-two marks, Pearson, missing data."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from patrol_env.cli import main as cli_main
from patrol_env.study import StudySpec, export, load_results, run_study, write_report
from patrol_env.study.report import mean_error_curves, pearson, summary_table
from patrol_env.study.spec import available_algorithms
from patrol_env.study.store import ResultStore, encode_array
from patrol_env.study.tables import best_two

FIGURES = (
    "idleness",
    "idleness_over_time",
    "connectivity_boxplot",
    "consensus_vs_connectivity",
    "tp_fp",
    "tradeoff",
    "system_error",
    "trajectory",
    "network",
)  # tradeoff: detection metrics (docs/metrics.md, Detection)
TABLES = (
    "Study",
    "Configuration fixed for every run",
    "Configuration that varies",
    "Summary: idleness and F-score per noise level",
    "Consensus on the anomaly per noise level",
    "Consensus time vs algebraic connectivity (Pearson)",
    "Detection and the coverage/perception trade-off",
)


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """A small real study: RAND (+ CR) x noise 0, 0.1 x 3 seeds, 900 s on the office map."""
    db = tmp_path_factory.mktemp("study") / "r.sqlite"
    algs = ("RAND", *available_algorithms(("CR",)))
    spec = StudySpec(
        name="r",
        algorithms=algs,
        seeds=(0, 1, 2),
        grid={"noise": (0.0, 0.1)},
        config={"duration": 900.0},
    )
    run_study(spec, db, workers=2, quiet=True)
    return db


@pytest.fixture(scope="module")
def report(study_db, tmp_path_factory):
    """The report of the small study."""
    return write_report(study_db, tmp_path_factory.mktemp("report"))


def frame(rows):
    """A results-like DataFrame from (algorithm, noise, idleness, f, consensus_time) rows."""
    return pd.DataFrame(
        [
            {
                "job_id": f"j{k}",
                "status": "done",
                "algorithm": a,
                "noise": p,
                "seed": k,
                "avg_idleness": i,
                "f_score": f,
                "consensus_time": ct,
                "tp_consensus": 1,
                "fp_consensus": 0,
                "algebraic_connectivity": 1.0 + k,
                "n_robots": 4,
                "duration": 100.0,
                "map": "office",
            }
            for k, (a, p, i, f, ct) in enumerate(rows)
        ]
    )


@pytest.mark.slow
def test_report_writes_every_figure_as_png_and_svg(report):
    """Each of the six figures exists as a non-empty PNG and SVG file."""
    out = report["markdown"].parent
    for name in FIGURES:
        for ext in ("png", "svg"):
            f = out / "figures" / f"{name}.{ext}"
            assert f.is_file() and f.stat().st_size > 1000, f


@pytest.mark.slow
def test_markdown_mentions_every_table_and_figure(report):
    """The Markdown report has each table heading and links each figure file."""
    md = report["markdown"].read_text()
    for title in TABLES:
        assert f"### {title}" in md
    for name in FIGURES:
        assert f"(figures/{name}.png)" in md and f"(figures/{name}.svg)" in md


@pytest.mark.slow
def test_html_is_self_contained_with_every_table_and_figure(report):
    """The HTML page has each table and embeds every figure as base64, no external files."""
    page = report["html"].read_text()
    for title in TABLES:
        assert f"<h3>{title}</h3>" in page
    assert page.count("src='data:image/png;base64,") == len(FIGURES)
    assert not re.search(r"src=['\"](?!data:)", page)


@pytest.mark.slow
def test_summary_table_has_a_row_per_noise_and_algorithm(report, study_db):
    """The summary table has one row per (noise, algorithm) with its run count (3 seeds)."""
    table = next(t for t in report["tables"] if t.title.startswith("Summary"))
    keys = [(r[0], r[1]) for r in table.rows]
    assert keys[0] == ("0", "RAND") and len(keys) == len(set(keys))
    assert {r[0] for r in table.rows} == {"0", "0.1"} and {r[2] for r in table.rows} == {"3"}
    assert "time-avg idleness (s)" in table.columns and "F-score" in table.columns


def test_best_two_marks_with_ties():
    """Competition ranking: ties share a rank; a tie for best leaves no "second" mark."""
    assert best_two([3.0, 1.0, 2.0, None], higher=False) == {1: 1, 2: 2}
    assert best_two([0.9, 0.95, 0.95, 0.5], higher=True) == {1: 1, 2: 1}
    assert best_two([0.9, 0.95, 0.8, 0.9], higher=True) == {1: 1, 0: 2, 3: 2}
    assert best_two([float("nan"), None], higher=True) == {}


def test_summary_table_marks_lowest_idleness_and_highest_f():
    """Idleness 10/20/30 and F 0.9/0.8/0.95, one run per cell ("± n/a", no interval): the best
    means (A's idleness, C's F) are in italics, none in bold (nothing is best beyond an
    interval); one precision per column (3 significant digits of 30)."""
    df = frame(
        [("A", 0.0, 10.0, 0.9, None), ("B", 0.0, 20.0, 0.8, None), ("C", 0.0, 30.0, 0.95, None)]
    )
    t = summary_table(df, ["A", "B", "C"], [0.0])
    idl, f = t.columns.index("avg idleness (s)"), t.columns.index("F-score")
    assert {(i, j): m for (i, j), m in t.marks.items() if j == idl} == {(0, idl): 2}
    assert {(i, j): m for (i, j), m in t.marks.items() if j == f} == {(2, f): 2}
    assert t.rows[0][idl] == "10.0 ± n/a" and t.rows[1][f] == "0.800 ± n/a"
    assert "_10.0 ± n/a_" in t.markdown() and "**" not in t.markdown()


def test_summary_cells_are_mean_and_t_interval_per_noise_level():
    """Runs 10, 12, 14 of A: mean 12, half-width t(0.975, 2) * 2 / sqrt(3) = 4.97; the rows
    are per noise level and marked within each level: at noise 0 A's [7.0, 17.0] lies below
    B's single 20 (bold); at noise 0.1 the best, B's 40, is one run (italics)."""
    df = frame(
        [
            ("A", 0.0, 10.0, 0.9, None),
            ("A", 0.0, 12.0, 0.9, None),
            ("A", 0.0, 14.0, 0.9, None),
            ("B", 0.0, 20.0, 0.8, None),
            ("A", 0.1, 50.0, 0.5, None),
            ("B", 0.1, 40.0, 0.6, None),
        ]
    )
    t = summary_table(df, ["A", "B"], [0.0, 0.1])
    idl = t.columns.index("avg idleness (s)")
    assert [r[:3] for r in t.rows] == [
        ["0", "A", "3"],
        ["0", "B", "1"],
        ["0.1", "A", "1"],
        ["0.1", "B", "1"],
    ]
    assert t.rows[0][idl] == "12.0 ± 5.0"
    assert t.marks[(0, idl)] == 1 and t.marks[(3, idl)] == 2 and (2, idl) not in t.marks


def test_pearson_known_answer_and_degenerate_inputs():
    """A perfect line gives r = 1; two points or a constant input give n/a with the reason."""
    st = pearson(np.array([1.0, 2.0, 3.0, 4.0]), np.array([3.0, 5.0, 7.0, 9.0]))
    assert st["r"] == pytest.approx(1.0) and st["p"] is None and st["n"] == 4
    assert "p omitted: 4 points" in st["why"]
    x = np.arange(10.0)
    ten = pearson(x, 2 * x + 1)
    assert ten["r"] == pytest.approx(1.0) and ten["p"] < 1e-6 and ten["why"] == ""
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
        df = pd.DataFrame({"job_id": [j.job_id for j in jobs], "algorithm": "RAND", "noise": 0.0})
        curves = mean_error_curves(store, df, np.array([5.0, 15.0, 25.0]))
    np.testing.assert_allclose(curves[0.0]["RAND"], [0.5, 0.3, 0.2], rtol=1e-6)


@pytest.mark.slow
def test_report_without_consensus_or_series_says_so(tmp_path):
    """No run reached consensus and no database: the report still renders and says why."""
    df = frame(
        [("A", 0.0, 10.0, 0.9, None), ("A", 0.0, 11.0, 0.8, None), ("B", 0.1, 12.0, 0.7, None)]
    )
    out = write_report(df, tmp_path)
    md = out["markdown"].read_text()
    assert "| 0 | A | 2 |" in md and "not reached | 0/2 |" in md
    assert "n/a: 0 run(s) reached consensus" in md
    assert any("needs the results database" in n for n in out["notes"])
    assert (tmp_path / "figures" / "consensus_vs_connectivity.png").is_file()


@pytest.mark.slow
def test_report_lists_failed_runs(tmp_path):
    """Failed runs appear in their own table with the last line of their traceback."""
    df = frame([("A", 0.0, 10.0, 0.9, 50.0)])
    bad = df.iloc[[0]].assign(job_id="jx", status="failed", error="Traceback\nValueError: bad")
    out = write_report(pd.concat([df, bad], ignore_index=True), tmp_path)
    md = out["markdown"].read_text()
    assert "### Failed runs" in md and "ValueError: bad" in md and "1 failed" in md


@pytest.mark.slow
def test_report_command_on_a_csv_export(study_db, tmp_path, capsys):
    """`patrol-env report X.csv --out DIR` renders the tables and the figures without series."""
    csv = export(study_db, tmp_path / "r.csv")
    assert cli_main(["report", str(csv), "--out", str(tmp_path / "rep")]) == 0
    assert "Summary: idleness and F-score" in capsys.readouterr().out
    assert (tmp_path / "rep" / "figures" / "tp_fp.svg").is_file()
    assert "needs the results database" in (tmp_path / "rep" / "report.md").read_text()


@pytest.mark.slow
def test_demo_command_prints_the_table_and_writes_the_report(tmp_path, capsys):
    """`patrol-env demo` (1 seed here) prints the summary table and writes report.html."""
    rc = cli_main(["demo", "--out", str(tmp_path / "demo"), "--seeds", "1", "--quiet"])
    assert rc == 0
    assert "| noise | algorithm | runs | avg idleness (s)" in capsys.readouterr().out
    assert (tmp_path / "demo" / "report.html").is_file()
    assert (tmp_path / "demo" / "demo.sqlite").is_file()


@pytest.mark.slow
def test_every_run_stores_its_idleness_series(study_db, report):
    """Each run of a study has an `idleness` series: 361 samples from 0 to the duration, the
    last one the run's final mean instantaneous idleness; the report draws it without a note."""
    df = load_results(study_db)
    with ResultStore(study_db, readonly=True) as store:
        for jid, final in zip(df["job_id"], df["instant_idleness"]):
            s = store.series(jid, "idleness")
            assert s.shape == (361, 3) and s[0, 0] == 0.0 and s[-1, 0] == 900.0
            assert s[-1, 1] == pytest.approx(final, rel=1e-5)  # float32 storage
    assert not any("idleness series" in n for n in report["notes"])


@pytest.mark.slow
def test_report_of_runs_stored_without_idleness_series(study_db, tmp_path):
    """Runs stored before the idleness series existed: the figure says "no idleness series
    stored" and the Notes explain why; everything else is drawn."""
    import shutil
    import sqlite3

    db = tmp_path / "old.sqlite"
    shutil.copy(study_db, db)
    con = sqlite3.connect(db)
    con.execute("DELETE FROM series WHERE kind = 'idleness'")
    con.commit()
    con.close()
    out = write_report(db, tmp_path / "rep")
    assert any("no idleness series stored" in n for n in out["notes"])
    assert (tmp_path / "rep" / "figures" / "idleness_over_time.png").is_file()
    assert len(out["figures"]) == len(FIGURES)
