"""The study report: Markdown and a self-contained HTML page (figures embedded as base64 PNG).

``write_report(RESULTS, OUT)`` reads a results database (or a CSV/Parquet export: tables and
the figures that need no time series) and writes ``OUT/report.md``, ``OUT/report.html`` and
``OUT/figures/*.png|svg``.  Contents, per scenario (a combination of the config fields that vary
other than noise and seed; most studies have one):

* Summary: per algorithm, mean and sigma of the average graph idleness (all noise levels), and
  F-score mean and sigma per noise level.  Best two per mean column marked (lower idleness,
  higher F).
* Consensus: per noise level, the proportion of runs with TP consensus on the anomalous vertex,
  the mean FP consensus count per run, the mean consensus time over the runs that reached it and
  how many did.
* Pearson r and p between time to 85 % consensus and algebraic connectivity per noise level
  ("n/a" with the reason when there are fewer than 3 points or an input is constant).
* Detection (when the runs carry the detection metrics, :mod:`patrol_env.study.tradeoff`):
  per algorithm and noise level, idleness, F-score and the detection times, and the
  coverage/perception trade-off figure.
* Figures: algebraic connectivity boxplot, consensus time vs connectivity, TP/FP bars, mean
  system error over time, one run's trajectory plot and its communication network plot.

Missing data (no run reached consensus, no stored trajectories, a map file that moved) never
stops the report: the affected table cell, panel or figure says what is missing.
"""

from __future__ import annotations

import base64
import html
import time
from pathlib import Path
from typing import Any

import numpy as np

from patrol_env.study import plots, tradeoff
from patrol_env.study.tables import Table, best_two, fmt_num, page

#: seconds of trajectory drawn by default (a whole hour of patrol is an unreadable tangle)
TRAJECTORY_WINDOW = 300.0
#: config columns that never define a scenario (they vary by design)
_NOT_SCENARIO = {"noise", "action_mode", "seed"}
#: config columns left out of a scenario label when the other varying columns determine them
_DERIVED = ("start_vertices", "anomalies", "robot_noise")


def pearson(x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """Pearson r and p of two samples, or r = p = None with the reason (fewer than 3 points,
    constant input)."""
    from scipy.stats import pearsonr

    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n < 3:
        return {"r": None, "p": None, "n": n, "why": f"n/a: {n} run(s) reached consensus "
                                                     "(needs at least 3)"}
    for name, v in (("algebraic connectivity", x), ("consensus time", y)):
        if np.ptp(v) == 0:
            return {"r": None, "p": None, "n": n, "why": f"n/a: {name} is constant"}
    r, p = pearsonr(x, y)
    return {"r": float(r), "p": float(p), "n": n, "why": ""}


def scenarios(df) -> list[tuple[str, Any]]:
    """(label, sub-frame) per combination of the config columns that vary (besides noise)."""
    from patrol_env.study.spec import CONFIG_FIELDS

    cols = [f"cfg_{f}" if f"cfg_{f}" in df.columns else f for f in ("map", *CONFIG_FIELDS)]
    cand = [c for c in cols if c in df.columns and c not in _NOT_SCENARIO]
    varying = [c for c in cand if df[c].astype(str).nunique() > 1]
    for c in _DERIVED:  # e.g. default start vertices follow n_robots: not worth a label
        rest = [v for v in varying if v != c]
        if c in varying and rest and _groups(df, rest) == _groups(df, varying):
            varying = rest
    if not varying:
        return [("", df)]
    out = []
    for key, sub in df.groupby(varying, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        out.append((", ".join(f"{c}={Path(str(v)).name if c == 'map' else v}"
                              for c, v in zip(varying, key)), sub))
    return out


def _groups(df, cols: list[str]) -> int:
    return len(df[cols].astype(str).drop_duplicates())


def algorithm_order(names) -> list[str]:
    """Distinct algorithm names: registry order (``baselines.ALGORITHMS``), then the rest
    (learned models) alphabetically."""
    import baselines

    reg = {a: k for k, a in enumerate(baselines.ALGORITHMS)}
    uniq = list(dict.fromkeys(names))
    return sorted(uniq, key=lambda a: (reg.get(a.upper(), len(reg)), a))


def summary_table(df, algs: list[str], noises: list[float]) -> Table:
    """Per algorithm: idleness mean/sigma, F-score mean/sigma per noise level, run count."""
    cols = ["algorithm", "runs", "avg idleness mean (s)", "avg idleness σ"]
    for p in noises:
        cols += [f"F mean (noise {p:g})", f"F σ (noise {p:g})"]
    rows, vals = [], {}
    for a in algs:
        s = df[df["algorithm"] == a]
        idl = s["avg_idleness"].dropna()
        row = [a, str(len(s)), fmt_num(idl.mean()), fmt_num(idl.std(ddof=0))]
        vals.setdefault(2, []).append(idl.mean() if len(idl) else None)
        for k, p in enumerate(noises):
            f = s.loc[s["noise"] == p, "f_score"].dropna()
            row += [fmt_num(f.mean()), fmt_num(f.std(ddof=0))]
            vals.setdefault(4 + 2 * k, []).append(f.mean() if len(f) else None)
        rows.append(row)
    marks = {}
    for j, v in vals.items():
        marks.update({(i, j): m for i, m in best_two(v, higher=j != 2).items()})
    return Table("Summary: average graph idleness and F-score", cols, rows, marks,
                 "Idleness over every run of the algorithm; F-score per noise level; σ is the "
                 "population standard deviation over runs. Best two per mean column: bold, "
                 "italic (lower idleness, higher F is better).")


def consensus_frame(df, algs: list[str], noises: list[float]):
    """Per (algorithm, noise): TP proportion, mean FP count, consensus time mean and counts."""
    import pandas as pd

    recs = []
    for a in algs:
        for p in noises:
            s = df[(df["algorithm"] == a) & (df["noise"] == p)]
            if s.empty:
                continue
            ct = s["consensus_time"].dropna()
            recs.append({"algorithm": a, "noise": p, "runs": len(s),
                         "tp": float((s["tp_consensus"] > 0).mean()),
                         "fp": float(s["fp_consensus"].mean()),
                         "ct": float(ct.mean()) if len(ct) else None, "reached": len(ct)})
    return pd.DataFrame(recs, columns=["algorithm", "noise", "runs", "tp", "fp", "ct",
                                       "reached"]).set_index(["algorithm", "noise"])


def consensus_tables(cf, algs: list[str], noises: list[float]) -> list[Table]:
    """The TP/FP table and the consensus-time table (best two marked per column)."""
    def get(a, p, k):
        return cf.loc[(a, p), k] if (a, p) in cf.index else None

    cols = ["algorithm"] + [f"{w} (noise {p:g})" for p in noises for w in ("TP runs", "FP mean")]
    rows, marks = [], {}
    for a in algs:
        row = [a]
        for p in noises:
            row += [fmt_num(get(a, p, "tp"), 3), fmt_num(get(a, p, "fp"), 3)]
        rows.append(row)
    for k, p in enumerate(noises):
        for j, key, hi in ((1 + 2 * k, "tp", True), (2 + 2 * k, "fp", False)):
            col = [get(a, p, key) for a in algs]
            marks.update({(i, j): m for i, m in best_two(col, hi).items()})
    t1 = Table("Consensus on the anomaly: TP proportion and FP count", cols, rows, marks,
               "TP runs: proportion of runs ending with positive consensus (>= q robots hold 1) "
               "on an anomalous vertex. FP mean: non-anomalous vertices with positive consensus "
               "at the end, mean per run.")
    cols2 = ["algorithm"] + [f"consensus time (noise {p:g})" for p in noises]
    rows2, marks2, vals = [], {}, {}
    for a in algs:
        row = [a]
        for k, p in enumerate(noises):
            ct, n, reached = get(a, p, "ct"), get(a, p, "runs"), get(a, p, "reached")
            row.append("-" if n is None else
                       f"{fmt_num(ct)} s ({reached}/{n})" if reached else f"not reached (0/{n})")
            vals.setdefault(1 + k, []).append(ct)
        rows2.append(row)
    for j, v in vals.items():
        marks2.update({(i, j): m for i, m in best_two(v, higher=False).items()})
    t2 = Table("Time to 85 % consensus", cols2, rows2, marks2,
               "Mean over the runs that reached consensus (>= q robots with every belief "
               "correct); in brackets: runs that reached it / runs. Lower is better.")
    return [t1, t2]


def pearson_table(df, noises: list[float]) -> tuple[Table, dict[float, dict]]:
    """Pearson r, p of consensus time vs algebraic connectivity per noise level."""
    stats, rows = {}, []
    for p in noises:
        s = df[(df["noise"] == p) & df["consensus_time"].notna()]
        st = pearson(s["algebraic_connectivity"].to_numpy(), s["consensus_time"].to_numpy())
        stats[p] = st
        rows.append([f"{p:g}", str(st["n"]), fmt_num(st["r"], 3), fmt_num(st["p"], 3),
                     st["why"] or "-"])
    return Table("Consensus time vs algebraic connectivity (Pearson)",
                 ["noise", "runs reaching consensus", "r", "p", "note"], rows), stats


def mean_error_curves(store, df, grid: np.ndarray) -> dict[float, dict[str, np.ndarray]]:
    """Mean system error per (noise, algorithm) on ``grid`` (sample-and-hold of each run)."""
    acc: dict[tuple[float, str], list[np.ndarray]] = {}
    for jid, a, p in zip(df["job_id"], df["algorithm"], df["noise"]):
        s = store.series(jid, "series")
        if s is None or len(s) == 0:
            continue
        idx = np.clip(np.searchsorted(s[:, 0], grid, side="right") - 1, 0, len(s) - 1)
        acc.setdefault((p, a), []).append(s[idx, 1])
    out: dict[float, dict[str, np.ndarray]] = {}
    for (p, a), runs in acc.items():
        out.setdefault(p, {})[a] = np.mean(runs, axis=0)
    return out


def _pick_run(store, df, run: str | None):
    kinds = store.series_kinds() if store is not None else {}
    if run is not None:
        hit = df[df["job_id"].str.startswith(run)]
        return (hit.iloc[0] if len(hit) else None), kinds
    with_routes = df[[("routes" in kinds.get(j, ())) for j in df["job_id"]]]
    order = {a: k for k, a in enumerate(algorithm_order(df["algorithm"]))}
    with_routes = with_routes.assign(_o=with_routes["algorithm"].map(order)).sort_values(
        ["seed", "_o", "noise"], kind="stable")
    return (with_routes.iloc[0] if len(with_routes) else None), kinds


def _figure_runs(store, df, run, stem, figs, notes, window) -> None:
    from patrol_env.maps import resolve_map

    if store is None:
        notes.append("Trajectory and network plots need the results database (the time "
                     "series are not in CSV/Parquet exports).")
        return
    row, kinds = _pick_run(store, df, run)
    if row is None:
        notes.append(f"No run {'matching ' + run if run else 'with stored trajectories'}: "
                     "trajectory and network plots skipped (set trajectory_seeds).")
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
        figs.append((f"Trajectories ({span}), {what}", plots.trajectory(
            graph, routes, n, anomalies, f"Trajectories ({span}): {what}",
            stem("trajectory"), window=window)))
    elif graph is not None:
        notes.append(f"Trajectory plot skipped: no trajectory stored for {what}.")
    ex = store.series(row["job_id"], "exchanges")
    if ex is None:
        notes.append(f"Network plot skipped: no exchange log stored for {what}.")
    else:
        figs.append((f"Communication network, {what}", plots.network(
            ex, n, f"Communication network: {what}", stem("network"))))


def write_report(results, out: str | Path, study: str | None = None, run: str | None = None,
                 window: float | None = TRAJECTORY_WINDOW) -> dict[str, Any]:
    """Write the report of ``results`` (a database path, CSV/Parquet path or DataFrame) to
    ``out``; ``run`` (a job id prefix) picks the trajectory/network run (default: the first
    run with a stored trajectory: lowest seed, first algorithm, lowest noise) and ``window``
    the seconds of trajectory drawn (None: all).  Returns the paths (``markdown``, ``html``,
    ``figures``), the tables and the notes on missing data."""
    import pandas as pd

    from patrol_env.study.store import ResultStore, load_results, read_table

    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    store = None
    if isinstance(results, pd.DataFrame):
        df_all, source = results, "DataFrame"
    else:
        p = Path(results)
        if p.suffix in (".csv", ".parquet", ".pq"):
            df_all = read_table(p)
        else:
            df_all = load_results(p, study=study)
            store = ResultStore(p, readonly=True)
        source = str(p)
    try:
        return _render(df_all, out, store, run, source, study, window)
    finally:
        if store is not None:
            store.close()


def _render(df_all, out: Path, store, run, source: str, study, window) -> dict[str, Any]:
    done = df_all[df_all["status"] == "done"] if "status" in df_all else df_all
    failed = df_all[df_all["status"] == "failed"] if "status" in df_all else df_all.iloc[:0]
    title = f"Study report{f': {study}' if study else ''}"
    md = [f"# {title}", "", f"Results: `{source}`; {len(done)} finished run(s), "
          f"{len(failed)} failed; generated {time.strftime('%Y-%m-%d %H:%M:%S')}.", ""]
    parts_html = [f"<h1>{html.escape(title)}</h1><p>{html.escape(md[2])}</p>"]
    tables, figs, notes = [], [], []
    if done.empty:
        notes.append("No finished runs: nothing to tabulate or plot.")
    for k_sc, (label, df) in enumerate(scenarios(done) if not done.empty else []):
        algs = algorithm_order(df["algorithm"])
        noises = sorted(df["noise"].unique())
        suffix = f"_{k_sc}" if label else ""

        def stem(name: str, suffix=suffix) -> Path:
            return out / "figures" / f"{name}{suffix}"

        sec_figs: list[tuple[str, dict]] = []
        sec_notes: list[str] = []
        cf = consensus_frame(df, algs, noises)
        ptab, stats = pearson_table(df, noises)
        sec_tables = [summary_table(df, algs, noises), *consensus_tables(cf, algs, noises), ptab]
        sec_figs.append(("Algebraic connectivity per algorithm",
                         plots.connectivity_boxplot(df, algs, stem("connectivity_boxplot"))))
        sec_figs.append(("Time to 85 % consensus vs algebraic connectivity",
                         plots.consensus_vs_connectivity(df, algs, noises, stats,
                                                         stem("consensus_vs_connectivity"))))
        sec_figs.append(("TP consensus proportion and FP consensus count",
                         plots.tp_fp_bars(cf, algs, noises, stem("tp_fp"))))
        if tradeoff.has_detection(df):  # detection metrics (issue 14): study/tradeoff.py
            sec_tables.append(tradeoff.detection_table(df, algs, noises))
            sec_figs.append(("Coverage/perception trade-off: idleness against F-score and "
                             "time to TP consensus", tradeoff.figure(df, algs, noises,
                                                                     stem("tradeoff"))))
        if store is not None:
            grid = np.linspace(0.0, float(df["duration"].max()), 361)
            curves = mean_error_curves(store, df, grid)
            if not curves:
                sec_notes.append("System error over time: no series stored for these runs.")
            sec_figs.append(("Mean system error over time",
                             plots.system_error(curves, grid, algs, stem("system_error"))))
        else:
            sec_notes.append("System error over time needs the results database.")
        _figure_runs(store, df, run, stem, sec_figs, sec_notes, window)
        head = f"## Scenario: {label}" if label else "## Results"
        md += [head, ""] + [t.markdown() for t in sec_tables]
        parts_html.append(f"<h2>{html.escape(head[3:])}</h2>" +
                          "".join(t.html() for t in sec_tables))
        md += ["### Figures", ""]
        parts_html.append("<h3>Figures</h3>")
        for cap, paths in sec_figs:
            rel = paths["png"].relative_to(out)
            md += [f"![{cap}]({rel.as_posix()})", "",
                   f"*{cap}* ([SVG]({paths['svg'].relative_to(out).as_posix()}))", ""]
            data = base64.b64encode(paths["png"].read_bytes()).decode()
            parts_html.append(f"<figure><img alt='{html.escape(cap)}' "
                              f"src='data:image/png;base64,{data}'/>"
                              f"<figcaption>{html.escape(cap)}</figcaption></figure>")
        tables += sec_tables
        figs += sec_figs
        notes += sec_notes
    if len(failed):
        rows = [[r["algorithm"], str(r["seed"]), fmt_num(r.get("noise")), r["job_id"],
                 (str(r.get("error") or "").strip().splitlines() or ["?"])[-1][:120]]
                for _, r in failed.iterrows()]
        ft = Table("Failed runs", ["algorithm", "seed", "noise", "job", "error"], rows,
                   note="Full tracebacks are in the runs.error column of the database.")
        md.append(ft.markdown())
        parts_html.append(ft.html())
        tables.append(ft)
    if notes:
        md += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
        parts_html.append("<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>"
                                                          for n in notes) + "</ul>")
    md_path, html_path = out / "report.md", out / "report.html"
    md_path.write_text("\n".join(md))
    html_path.write_text(page(title, "".join(parts_html)))
    return {"markdown": md_path, "html": html_path, "figures": [f for _, f in figs],
            "tables": tables, "notes": notes}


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
        parts += [t.markdown() for t in consensus_tables(consensus_frame(sub, algs, noises),
                                                         algs, noises)]
    return "\n".join(parts)
