"""The study report: Markdown and a self-contained HTML page (figures embedded as base64 PNG).

``write_report(RESULTS, OUT)`` reads a results database (or a CSV/Parquet export: tables and
the figures that need no time series) and writes ``OUT/report.md``, ``OUT/report.html`` and
``OUT/figures/*.png|svg``.  Everything is written into a temporary folder first and moved into
place at the end, so a report killed mid-write leaves the previous report (or nothing) behind,
never a half-written one.  Contents:

* Setup: where the results come from (database, study, package version), the algorithms and
  seeds, every PatrolConfig field that is the same in every run and the ones that vary.
* Per scenario (a combination of the config fields that vary other than noise and seed; most
  studies have one): the summary table (idleness measures and F-score per noise level and
  algorithm, mean ± 95 % CI, run counts), the consensus table (TP proportion with its Wilson
  interval, FP count, time to full consensus), Pearson r (and p from 10 points) of consensus
  time vs algebraic connectivity, and the figures: idleness distributions, idleness over time,
  connectivity, consensus time vs connectivity, TP/FP bars, system error over time, one run's
  trajectories and its communication network.  Each figure has a caption saying what it shows,
  what to look for and what it leaves out.

Missing data (no run reached consensus, no stored series, a map file that moved) never stops
the report: the affected cell, panel or figure says what is missing, and the Notes list it.
"""

from __future__ import annotations

import base64
import html
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from patrol_env.study import plots, tradeoff
from patrol_env.study.analysis import (
    IDLENESS,
    MIN_P_POINTS,
    PER_ALGORITHM_FIELDS,
    algorithm_order,
    condition_curves,
    condition_failures,
    condition_order,
    consensus_frame,
    consensus_tables,
    curves,
    degradation_rows,
    degradation_table,
    fault_windows,
    has_conditions,
    mean_error_curves,
    pearson,
    pearson_table,
    setup_tables,
    summary_table,
    window_metrics,
)
from patrol_env.study.tables import Table, fmt_num, page

__all__ = [
    "algorithm_order",
    "mean_error_curves",
    "pearson",
    "scenarios",
    "summary_table",
    "summary_text",
    "write_report",
]

#: seconds of trajectory drawn by default (a whole hour of patrol is an unreadable tangle)
TRAJECTORY_WINDOW = 300.0
#: points of the time grid of the curves over time
CURVE_POINTS = 361
#: config columns that never define a scenario (they vary by design; the observation fields
#: are set per algorithm, e.g. a graph model's obs_mode and max_vertices)
_NOT_SCENARIO = {"noise", "seed", *PER_ALGORITHM_FIELDS}
#: config columns left out of a scenario label when the other varying columns determine them
_DERIVED = ("start_vertices", "anomalies", "robot_noise")


def scenarios(df) -> list[tuple[str, Any]]:
    """(label, sub-frame) per combination of the config columns that vary (besides noise)."""
    return _split(df, scenario_columns(df))


def scenario_columns(df) -> list[str]:
    """The columns whose combinations are the report's scenarios: the config columns that vary
    (besides noise and seed), a study condition's name instead of the columns it determines,
    and no column the others determine (``_DERIVED``)."""
    from patrol_env.study.spec import CONFIG_FIELDS

    fields = dict.fromkeys(("map", *CONFIG_FIELDS))  # "map" is a config field too: once
    cols = [f"cfg_{f}" if f"cfg_{f}" in df.columns else f for f in fields]
    cand = [c for c in cols if c in df.columns and c not in _NOT_SCENARIO]
    varying = [c for c in cand if df[c].astype(str).nunique() > 1]
    if "condition" in df.columns and df["condition"].astype(str).nunique() > 1:
        # a named condition stands for its overrides: label the scenario by the name alone
        rest = [c for c in varying if _groups(df, ["condition", c]) != _groups(df, ["condition"])]
        varying = ["condition", *rest]
    for c in _DERIVED:  # e.g. default start vertices follow n_robots: not worth a label
        rest = [v for v in varying if v != c]
        if c in varying and rest and _groups(df, rest) == _groups(df, varying):
            varying = rest
    return varying


def _split(df, varying: list[str]) -> list[tuple[str, Any]]:
    """(label ``col=value, ...``, sub-frame) per combination of the ``varying`` columns."""
    if not varying:
        return [("", df)]
    out = []
    for key, sub in df.groupby(varying, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        out.append(
            (
                ", ".join(
                    f"{c}={Path(str(v)).name if c == 'map' else v}" for c, v in zip(varying, key)
                ),
                sub,
            )
        )
    return out


def _groups(df, cols: list[str]) -> int:
    return len(df[cols].astype(str).drop_duplicates())


def _pick_run(store, df, run: str | None):
    kinds = store.series_kinds() if store is not None else {}
    if run is not None:
        hit = df[df["job_id"].str.startswith(run)]
        return (hit.iloc[0] if len(hit) else None), kinds
    with_routes = df[[("routes" in kinds.get(j, ())) for j in df["job_id"]]]
    order = {a: k for k, a in enumerate(algorithm_order(df["algorithm"]))}
    with_routes = with_routes.assign(_o=with_routes["algorithm"].map(order)).sort_values(
        ["seed", "_o", "noise"], kind="stable"
    )
    return (with_routes.iloc[0] if len(with_routes) else None), kinds


def _figure_runs(store, df, run, add, notes, window) -> None:
    from patrol_env.maps import resolve_map

    if store is None:
        notes.append(
            "Trajectory and network plots need the results database (the time "
            "series are not in CSV/Parquet exports)."
        )
        return
    row, kinds = _pick_run(store, df, run)
    if row is None:
        notes.append(
            f"No run {'matching ' + run if run else 'with stored trajectories'}: "
            "trajectory and network plots skipped (set trajectory_seeds)."
        )
        return
    n = int(row["n_robots"])
    what = f"{row['algorithm']}, noise {row['noise']:g}, seed {row['seed']} ({row['job_id']})"
    routes = store.series(row["job_id"], "routes")
    try:
        graph = resolve_map(row["map"])
    except (ValueError, OSError) as e:
        graph = None
        notes.append(f"Trajectory plot skipped: map {row['map']!r} unavailable ({e}).")
    if graph is not None and routes is not None:
        anomalies = [int(v) for v in str(row.get("anomalies", "")).split(",") if v.strip()]
        span = f"first {window:g} s" if window else "whole episode"
        add(
            "trajectory",
            f"Trajectories ({span}) of one run: {what}",
            f"A panel per robot: its route over the {span} on the map (grey edges), from its "
            "start vertex (square) to where it is at the end of the window (white circle); "
            "anomalous vertices are gold stars. Look for how the team splits the map (routes "
            "that overlap waste visits), parts of the map no robot reaches in the window, and "
            "whether the anomaly lies on frequently travelled routes. The report options "
            "--run JOB_ID and --window SECONDS pick another run and span.",
            plots.trajectory(
                graph,
                routes,
                n,
                anomalies,
                f"Trajectories ({span}): {what}",
                add.stem("trajectory"),
                window=window,
            ),
        )
    elif graph is not None:
        notes.append(f"Trajectory plot skipped: no trajectory stored for {what}.")
    ex = store.series(row["job_id"], "exchanges")
    if ex is None:
        notes.append(f"Network plot skipped: no exchange log stored for {what}.")
    else:
        add(
            "network",
            f"Communication network of the same run: {what}",
            f"Robots on a circle; a line joins every pair that exchanged beliefs during the "
            f"episode, its width and shade growing with the number of exchanges "
            f"({len(ex)} in all). Look for isolated robots or separate cliques: beliefs "
            "spread slowly across weak links, which shows as low algebraic connectivity.",
            plots.network(ex, n, f"Communication network\n{what}", add.stem("network")),
        )


class _Figures:
    """Collects a section's figures: (name, title, caption, paths); ``bar`` (a tqdm bar or
    None) advances by one per figure drawn."""

    def __init__(self, out: Path, suffix: str, bar: Any = None) -> None:
        self.out, self.suffix, self.bar = out, suffix, bar
        self.items: list[tuple[str, str, str, dict]] = []

    def stem(self, name: str) -> Path:
        return self.out / "figures" / f"{name}{self.suffix}"

    def __call__(self, name: str, title: str, caption: str, paths: dict) -> None:
        self.items.append((name + self.suffix, title, caption, paths))
        if self.bar is not None:
            self.bar.update(1)


#: what each preset is for: the report opens with it (a study named after a preset)
PURPOSES = {
    "reference": "Reproduces the reference study (Madin, Lawry and Hunt, SAC 2024): the ten "
    "classic patrol algorithms at four sensor-noise levels. Read the summary table first "
    "(idleness and F-score per noise level), then the consensus table and the Pearson r of "
    "consensus time against algebraic connectivity.",
    "demo": "A short study on the built-in map that checks the installation and shows what a "
    "report holds: the summary table comes first, then consensus and the figures.",
    "perception": "Compares the belief-aware patrollers with the classic ones on how fast "
    "and how reliably the team perceives the anomaly: read the consensus table and the "
    "coverage/perception trade-off.",
    "resilience": "How the patrol algorithms degrade when robots fail and messages are lost: "
    "the resilience summary comes first (each algorithm's change in idleness and F-score "
    "against its own fault-free runs, as a chart and a table, and the idleness over time per "
    "condition), then a section per condition, the fault-free one first.",
}


def _purpose(study: str | None, specs: dict) -> str:
    """The purpose of the report's preset (by study name; the only study of the database
    when none is named), or ""."""
    name = study if study is not None else (next(iter(specs)) if len(specs) == 1 else None)
    return PURPOSES.get(str(name), "")


def _figure_count(scenario_count: int, resilience_groups: int, store) -> int:
    """An upper estimate of the figures a report draws (for the progress bar's total)."""
    per = 6 + (4 if store is not None else 0)  # + over time, system error, trajectory, network
    return scenario_count * per + 3 * resilience_groups


def _listing(missing: dict[float, list[str]]) -> str:
    return "; ".join(f"noise {p:g}: {', '.join(a)}" for p, a in missing.items() if a)


def _section_figures(df, algs, noises, cf, stats, store, run, window, add, notes) -> None:
    def cell(a: str, p: float):
        return df[(df["algorithm"] == a) & (df["noise"] == p)]

    def absent(col: str) -> dict[float, list[str]]:
        """Per noise level, the algorithms without a single value of ``col``."""
        return {
            p: [a for a in algs if col not in df or cell(a, p)[col].notna().sum() == 0]
            for p in noises
        }

    gaps = "; ".join(
        f"{lab.split(' (')[0]}: {m}" for c, lab in IDLENESS if (m := _listing(absent(c)))
    )
    add(
        "idleness",
        "Idleness per run: average, time-averaged and worst",
        "For each algorithm one box per noise level (median, quartiles, whiskers to 1.5 IQR) "
        "with every run drawn as a point. Average: mean over vertices of each vertex's mean "
        "revisit interval; time-averaged: time average of the mean instantaneous idleness; "
        "worst: the longest revisit interval of the run. Lower is better. Look for the "
        "algorithms with low and tight boxes, and whether noise moves them (it should not for "
        "algorithms that ignore beliefs)." + (f" Not shown (no value): {gaps}." if gaps else ""),
        plots.idleness_distributions(df, algs, noises, IDLENESS, add.stem("idleness")),
    )
    grid = np.linspace(0.0, float(df["duration"].max()), CURVE_POINTS)
    if store is not None:
        idl_mean = curves(store, df, grid, "idleness", 1, hold=False)
        idl_max = curves(store, df, grid, "idleness", 2, hold=False)
        lacking = {p: [a for a in algs if a not in idl_mean.get(p, {})] for p in noises}
        if not idl_mean:
            notes.append(
                "Idleness over time: no idleness series stored for these runs (they "
                "were stored by a version before the series existed)."
            )
        add(
            "idleness_over_time",
            "Instantaneous idleness over time",
            "Top: mean over vertices of the instantaneous idleness (time since the last "
            "visit); bottom: its maximum (the most neglected vertex). Lines: mean over the "
            "runs of each algorithm; shading: 25th to 75th percentile of the runs. A column "
            "per noise level. Look for the level each curve settles at (the steady patrol "
            "quality), how fast it gets there, and saw-teeth in the maximum: the most "
            "neglected vertex waiting for its next visit."
            + (f" No series stored for: {_listing(lacking)}." if _listing(lacking) else ""),
            plots.idleness_over_time(idl_mean, idl_max, grid, algs, add.stem("idleness_over_time")),
        )
    else:
        notes.append(
            "Idleness and system error over time: each needs the results database "
            "(the time series are not in CSV/Parquet exports)."
        )
    conn_gaps = _listing(absent("algebraic_connectivity"))
    add(
        "connectivity_boxplot",
        "Algebraic connectivity of the communication network",
        "λ2 of the Laplacian of each run's exchange network (pairs weighted by their exchange "
        "counts), a panel per noise level, a box per algorithm with every run as a point (a "
        "row of equal points: runs with the same network). Higher means a better-connected "
        "team, which should spread beliefs faster; 0 means some robots never linked up."
        + (f" Not shown (no value): {conn_gaps}." if conn_gaps else ""),
        plots.connectivity_boxplot(df, algs, noises, add.stem("connectivity_boxplot")),
    )
    never = _listing(
        {
            p: [
                a
                for a in algs
                if len(cell(a, p)) and cell(a, p)["consensus_time"].notna().sum() == 0
            ]
            for p in noises
        }
    )
    add(
        "consensus_vs_connectivity",
        "Time to full consensus vs algebraic connectivity",
        "Each point is a run that reached full consensus (>= q robots, quorum_fraction of "
        "the team, with every belief correct), "
        "a marker per algorithm, a panel per noise level; the title gives Pearson r over the "
        f"panel's points, and p only from {MIN_P_POINTS} points. Look for a falling cloud: "
        "better-connected teams should agree sooner. "
        + (
            f"Not shown, no run reached consensus: {never} (also named under each panel's title)."
            if never
            else "Every algorithm reached consensus in some run."
        ),
        plots.consensus_vs_connectivity(
            df, algs, noises, stats, add.stem("consensus_vs_connectivity")
        ),
    )
    add(
        "tp_fp",
        "True- and false-positive consensus",
        "Left: proportion of runs ending with positive consensus on the anomaly (error bars: "
        "95 % Wilson interval); right: mean number of non-anomalous vertices with positive "
        "consensus per run (95 % t interval). A short dash with '0' is a measured zero, 'n/a' "
        "a combination with no runs. Look for high bars on the left and low ones on the right, "
        "and how both degrade with noise.",
        plots.tp_fp_bars(cf, algs, noises, add.stem("tp_fp")),
    )
    if tradeoff.has_detection(df):  # detection metrics: study/tradeoff.py
        add(
            "tradeoff",
            "Coverage/perception trade-off",
            "Each point is one algorithm at one noise level (mean over its runs): time-averaged "
            "idleness against the F-score (left) and against the time to detect by consensus "
            "(from an anomaly's onset to TP consensus on it; right). Look for the frontier: "
            "algorithms that buy perception "
            "(higher F, faster detection) with idleness, and those that get both.",
            tradeoff.figure(df, algs, noises, add.stem("tradeoff")),
        )
    if store is not None:
        err = mean_error_curves(store, df, grid)
        if not err:
            notes.append("System error over time: no series stored for these runs.")
        lacking = {p: [a for a in algs if a not in err.get(p, {})] for p in noises}
        add(
            "system_error",
            "System error over time",
            "Mean over runs of the team's belief error E(t) = mean over robots and vertices of "
            "|belief - truth| (0.5 before any measurement; docs/metrics.md), sample-and-hold "
            "between events, a panel per noise level. Look for how fast the error falls (belief "
            "spreading) and where it settles (noise keeps it above 0)."
            + (f" No series stored for: {_listing(lacking)}." if _listing(lacking) else ""),
            plots.system_error(err, grid, algs, add.stem("system_error")),
        )
    _figure_runs(store, df, run, add, notes, window)


def write_report(
    results,
    out: str | Path,
    study: str | None = None,
    run: str | None = None,
    window: float | None = TRAJECTORY_WINDOW,
    progress: bool = False,
) -> dict[str, Any]:
    """Write the report of ``results`` (a database path, CSV/Parquet path or DataFrame) to
    ``out``; ``run`` (a job id prefix) picks the trajectory/network run (default: the first
    run with a stored trajectory: lowest seed, first algorithm, lowest noise) and ``window``
    the seconds of trajectory drawn (None: all); ``progress``: a tqdm bar (stderr) over the
    figures.  Returns the paths (``markdown``, ``html``, ``figures``), the tables and the
    notes on missing data."""
    import pandas as pd

    from patrol_env.study.store import ResultStore, load_results, read_table

    out = Path(out)
    store, specs = None, {}
    if isinstance(results, pd.DataFrame):
        df_all, source = results, "DataFrame"
    else:
        p = Path(results)
        if p.suffix in (".csv", ".parquet", ".pq"):
            df_all = read_table(p)
        else:
            df_all = load_results(p, study=study)
            store = ResultStore(p, readonly=True)
            specs = store.studies()
        source = str(p.resolve())
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"report folder {str(out)!r} exists and is not a folder")
    fresh = not out.exists()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(
        tempfile.mkdtemp(
            prefix=f".{out.name}.partial-" if fresh else ".partial-",
            dir=out.parent if fresh else out,
        )
    )
    try:
        res = _render(df_all, tmp, store, run, source, study, window, specs, progress)
        _publish(tmp, out, fresh)
    finally:
        if store is not None:
            store.close()
        shutil.rmtree(tmp, ignore_errors=True)

    def moved(p: Path) -> Path:
        return out / p.relative_to(tmp)

    res["markdown"], res["html"] = moved(res["markdown"]), moved(res["html"])
    res["figures"] = [{k: moved(v) for k, v in f.items()} for f in res["figures"]]
    return res


def _publish(tmp: Path, out: Path, fresh: bool) -> None:
    """Move the finished report from ``tmp`` into ``out``: one rename of the whole folder when
    ``out`` is new, else the figures folder, then report.md, then report.html, each by an
    atomic rename (files beside the report in ``out``, such as the demo's database, stay)."""
    if fresh:
        os.replace(tmp, out)
        return
    figs, old = out / "figures", None
    if figs.exists():
        old = Path(tempfile.mkdtemp(prefix=".figures-old-", dir=out))
        os.replace(figs, old / "figures")
    os.replace(tmp / "figures", figs)
    os.replace(tmp / "report.md", out / "report.md")
    os.replace(tmp / "report.html", out / "report.html")
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _place_figures(items, num: int, out: Path, md: list, parts: list, figs: list) -> int:
    """Number the figures ``items`` ((id, title, caption, paths)) from ``num`` + 1 and add each
    to the markdown lines ``md``, the HTML ``parts`` and ``figs``; the last number used."""
    for fid, ftitle, cap, paths in items:
        num += 1
        rel, svg = paths["png"].relative_to(out), paths["svg"].relative_to(out)
        md += [
            f"![{ftitle}]({rel.as_posix()})",
            "",
            f"**Figure {num}. {ftitle}.** {cap} ([SVG]({svg.as_posix()}))",
            "",
        ]
        parts.append(_figure_html(num, fid, ftitle, cap, paths))
        figs.append(paths)
    return num


def _figure_html(num: int, fid: str, title: str, caption: str, paths: dict) -> str:
    data = base64.b64encode(paths["png"].read_bytes()).decode()
    return (
        f"<figure id='fig-{fid}'><img alt='{html.escape(title)}' "
        f"src='data:image/png;base64,{data}'/><figcaption><strong>Figure {num}. "
        f"{html.escape(title)}.</strong> {html.escape(caption)}</figcaption></figure>"
    )


def _ordered_scenarios(done) -> list[tuple[str, Any]]:
    """:func:`scenarios` with a study's conditions in :func:`condition_order` (the fault-free
    one first) rather than by name."""
    sc = scenarios(done)
    if "condition" not in scenario_columns(done):
        return sc
    rank = {c: k for k, c in enumerate(condition_order(done))}

    def key(item):
        label, sub = item
        conds = sub["condition"].dropna().astype(str).unique()
        return rank.get(conds[0], len(rank)) if len(conds) else len(rank)

    return sorted(sc, key=key)  # stable: the other columns keep their order


def _render(
    df_all, out: Path, store, run, source: str, study, window, specs: dict, progress=False
) -> dict[str, Any]:
    (out / "figures").mkdir(parents=True, exist_ok=True)
    done = df_all[df_all["status"] == "done"] if "status" in df_all else df_all
    failed = df_all[df_all["status"] == "failed"] if "status" in df_all else df_all.iloc[:0]
    title = f"Study report{f': {study}' if study else ''}"
    when = time.strftime("%Y-%m-%d %H:%M:%S")
    intro = f"{len(done)} finished run(s), {len(failed)} failed; generated {when}. Results: "
    md = [f"# {title}", "", f"{intro}`{source}`.", ""]
    body = [
        f"<h1>{html.escape(title)}</h1><p>{html.escape(intro)}<code>"
        f"{html.escape(source)}</code>.</p>"
    ]
    purpose = _purpose(study, specs)
    if purpose:
        md += [f"**Purpose.** {purpose}", ""]
        body.append(f"<p><strong>Purpose.</strong> {html.escape(purpose)}</p>")
    resilience = has_conditions(done) and store is not None
    groups = []
    if resilience:
        rest = [c for c in scenario_columns(done) if c != "condition"]
        if done["noise"].nunique() > 1:
            rest.append("noise")
        groups = _split(done, rest)  # one section per combination of the other grid axes
    sc_list = _ordered_scenarios(done) if not done.empty else []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=_figure_count(len(sc_list), len(groups), store),
            desc="report figures",
            unit="figure",
            dynamic_ncols=True,
        )
    toc: list[tuple[str, str]] = [("setup", "Setup")]
    sections: list[str] = []
    tables: list[Table] = []
    figs: list[dict] = []
    notes: list[str] = []
    setup = setup_tables(df_all, source, study, specs) if not df_all.empty else []
    md += ["## Setup", ""] + [t.markdown() for t in setup]
    sections.append(
        "<section id='setup'><h2>Setup</h2>" + "".join(t.html() for t in setup) + "</section>"
    )
    tables += setup
    if done.empty:
        notes.append("No finished runs: nothing to tabulate or plot.")
    num = 0
    for k, (label, sub) in enumerate(groups):  # the resilience summary leads
        num = _resilience_section(
            sub,
            label,
            f"_{k}" if label else "",
            out,
            store,
            num,
            md,
            sections,
            toc,
            tables,
            figs,
            bar,
        )
    if has_conditions(done) and store is None:
        notes.append(
            "Resilience section skipped: it reads the time series, which need the results "
            "database (they are not in CSV/Parquet exports)."
        )
    for k_sc, (label, df) in enumerate(sc_list):
        algs = algorithm_order(df["algorithm"])
        noises = sorted(df["noise"].unique())
        add = _Figures(out, f"_{k_sc}" if label else "", bar)
        sec_notes: list[str] = []
        cf = consensus_frame(df, algs, noises)
        ptab, stats = pearson_table(df, noises)
        sec_tables = [summary_table(df, algs, noises), *consensus_tables(cf, algs, noises), ptab]
        if tradeoff.has_detection(df):
            sec_tables.append(tradeoff.detection_table(df, algs, noises))
        _section_figures(df, algs, noises, cf, stats, store, run, window, add, sec_notes)
        head = f"Scenario: {label}" if label else "Results"
        sid = f"results-{k_sc}" if label else "results"
        toc.append((sid, head))
        md += [f"## {head}", ""] + [t.markdown() for t in sec_tables] + ["### Figures", ""]
        parts = [
            f"<section id='{sid}'><h2>{html.escape(head)}</h2>",
            *[t.html() for t in sec_tables],
            "<h3>Figures</h3>",
        ]
        num = _place_figures(add.items, num, out, md, parts, figs)
        sections.append("".join(parts) + "</section>")
        tables += sec_tables
        notes += sec_notes
    if len(failed):
        rows = [
            [
                r["algorithm"],
                str(r["seed"]),
                fmt_num(r.get("noise")),
                r["job_id"],
                (str(r.get("error") or "").strip().splitlines() or ["?"])[-1][:120],
            ]
            for _, r in failed.iterrows()
        ]
        ft = Table(
            "Failed runs",
            ["algorithm", "seed", "noise", "job", "error"],
            rows,
            note="Full tracebacks are in the runs.error column of the database.",
            text_columns=(0, 3, 4),
        )
        md += ["## Failed runs", "", ft.markdown()]
        toc.append(("failed", "Failed runs"))
        sections.append(f"<section id='failed'><h2>Failed runs</h2>{ft.html()}</section>")
        tables.append(ft)
    if notes:
        md += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
        toc.append(("notes", "Notes"))
        sections.append(
            "<section id='notes'><h2>Notes</h2><ul>"
            + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
            + "</ul></section>"
        )
    body.append(
        "<nav><ul>"
        + "".join(f"<li><a href='#{i}'>{html.escape(t)}</a></li>" for i, t in toc)
        + "</ul></nav>"
    )
    if bar is not None:  # a bar left open by an error closes when it is collected
        bar.total = bar.n  # the estimate was an upper bound
        bar.close()
    md_path, html_path = out / "report.md", out / "report.html"
    md_path.write_text("\n".join(md))
    html_path.write_text(page(title, "".join(body + sections)))
    return {
        "markdown": md_path,
        "html": html_path,
        "figures": figs,
        "tables": tables,
        "notes": notes,
        "sections": [i for i, _ in toc],
    }


def _resilience_section(
    df, label: str, suffix: str, out: Path, store, num, md, sections, toc, tables, figs, bar=None
) -> int:
    """The section of a study with named conditions (docs/study.md, The resilience preset):
    the change-in-% chart, the degradation table and the idleness-over-time figure per
    condition, for the runs of ``df`` (one combination ``label`` of the other varying
    fields); returns the last figure number."""
    algs = algorithm_order(df["algorithm"])
    conds = condition_order(df)
    fails = condition_failures(df)
    duration = float(df["duration"].max())
    windows = fault_windows({t for ts in fails.values() for t in ts}, duration)
    wm = window_metrics(store, df, windows)
    table = degradation_table(wm, algs, conds, windows)
    grid = np.linspace(0.0, duration, CURVE_POINTS)
    add = _Figures(out, suffix, bar)
    add(
        "resilience_change",
        "Change under faults against the fault-free runs, in %",
        "Top: the change of each algorithm's time-averaged idleness over the window against "
        "its own fault-free runs (mean over seeds, in % of the fault-free mean; above 0 is "
        "worse); bottom: the change of the F-score at the window's end (above 0 is better). "
        "A column per window after a failure, a group of bars per condition, a bar per "
        "algorithm; the table below gives the values with their 95 % intervals. Look for the "
        "algorithms whose bars stay short: they lose least when robots fail and messages are "
        "lost.",
        plots.degradation_chart(
            degradation_rows(wm, algs, conds, windows), algs, add.stem("resilience_change")
        ),
    )
    marked = "; ".join(f"{c}: {', '.join(f'{t:g} s' for t in ts)}" for c, ts in fails.items() if ts)
    add(
        "resilience_idleness",
        "Idleness over time per fault condition",
        "A panel per condition: the mean over seeds of the instantaneous average idleness "
        "(mean over vertices of the time since the last visit), a line per algorithm, every "
        "panel on the same scale; dashed "
        "vertical lines mark the condition's robot failures ("
        + (marked if marked else "no condition has a failure schedule")
        + "). Look for the jump after each failure (fewer robots share the map), whether the "
        "curve settles at a new level or keeps growing, and how message loss alone moves the "
        "curves against the fault-free panel.",
        plots.resilience_idleness(
            condition_curves(store, df, grid),
            grid,
            algs,
            fails,
            conds,
            add.stem("resilience_idleness"),
        ),
    )
    head = "Resilience: faults against the fault-free runs" + (f" ({label})" if label else "")
    sid = f"resilience{suffix.replace('_', '-')}"
    toc.append((sid, head))
    md += [f"## {head}", "", table.markdown(), "### Figures", ""]
    parts = [f"<section id='{sid}'><h2>{html.escape(head)}</h2>", table.html()]
    parts.append("<h3>Figures</h3>")
    num = _place_figures(add.items, num, out, md, parts, figs)
    sections.append("".join(parts) + "</section>")
    tables.append(table)
    return num


def summary_text(results, study: str | None = None) -> str:
    """The summary and consensus tables as Markdown text (for the terminal)."""
    from patrol_env.study.store import load_results, read_table

    df = results
    if isinstance(results, (str, Path)):
        df = read_table(results) if study is None else load_results(results, study=study)
    done = df[df["status"] == "done"] if "status" in df else df
    if done.empty:
        return "no finished runs\n"
    parts = []
    for label, sub in scenarios(done):
        algs = algorithm_order(sub["algorithm"])
        noises = sorted(sub["noise"].unique())
        if label:
            parts.append(f"## {label}\n")
        parts.append(summary_table(sub, algs, noises).markdown())
        parts += [
            t.markdown() for t in consensus_tables(consensus_frame(sub, algs, noises), algs, noises)
        ]
    return "\n".join(parts)
