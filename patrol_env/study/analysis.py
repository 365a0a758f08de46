"""The report's numbers: setup, summary and consensus tables, Pearson, curves over time.

Every table cell is computed from the runs (pandas rows of :func:`~patrol_env.study.store.
load_results`); means come with the half-width of their 95 % Student-t confidence interval and
proportions with their 95 % Wilson interval; each column has one precision (three significant
digits of its largest value, :func:`~patrol_env.study.tables.decimals`).
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from patrol_env.sim.registry import metric
from patrol_env.study.tables import (
    MARK_RULE,
    Table,
    decimals,
    fmt_ci,
    fmt_fixed,
    interval_marks,
    t_interval,
    t_stats,
    wilson,
)

#: config fields set per algorithm, not per scenario: the action mode and a graph model's
#: observation fields (``LearnedPolicy.env_options``) and its training observation of the team
#: (``LearnedPolicy.trained_options``); study/spec.py applies them per job
PER_ALGORITHM_FIELDS = (
    "action_mode",
    "obs_mode",
    "max_vertices",
    "obs_visit_stats",
    "obs_idleness",
    "obs_knowledge",
)

#: fewest points for which a Pearson p-value is reported (r is given from 3 points on)
MIN_P_POINTS = 10
#: idleness metrics of the summary table and figures: (column, label)
IDLENESS = tuple(
    (k, metric(k).heading) for k in ("avg_idleness", "time_avg_idleness", "worst_idleness")
)
#: field/value pairs per row of the fixed-configuration table (a compact block)
SETUP_PAIRS_PER_ROW = 3
#: config fields never shown in the setup (the runner sets them, they do not change a run)
_HIDDEN = ("record_series", "record_trajectories")


def algorithm_order(names) -> list[str]:
    """Distinct algorithm names: registry order (``baselines.registered()``), then the rest
    (learned models) alphabetically."""
    import baselines

    reg = {a: k for k, a in enumerate(baselines.registered())}
    uniq = list(dict.fromkeys(names))
    return sorted(uniq, key=lambda a: (reg.get(a.upper(), len(reg)), a))


def pearson(x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """Pearson r and p of two samples.  r needs 3 points and non-constant inputs (else r = p =
    None and ``why`` says so); p is reported from ``MIN_P_POINTS`` points on (``why`` names
    the omission below that)."""
    from scipy.stats import pearsonr

    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n < 3:
        return {
            "r": None,
            "p": None,
            "n": n,
            "why": f"n/a: {n} run(s) reached consensus (needs at least 3)",
        }
    for name, v in (("algebraic connectivity", x), ("consensus time", y)):
        if np.ptp(v) == 0:
            return {"r": None, "p": None, "n": n, "why": f"n/a: {name} is constant"}
    r, p = pearsonr(x, y)
    if n < MIN_P_POINTS:
        return {
            "r": float(r),
            "p": None,
            "n": n,
            "why": f"p omitted: {n} points (reported from {MIN_P_POINTS})",
        }
    return {"r": float(r), "p": float(p), "n": n, "why": ""}


def config_columns(df) -> list[tuple[str, str]]:
    """(PatrolConfig field, its column in ``df``) for every field present as a column."""
    from patrol_env.config import RENAMED_OPTIONS, PatrolConfig

    former = {new: old for old, new in RENAMED_OPTIONS.items()}  # runs stored before a rename
    out = []
    for f in fields(PatrolConfig):
        if f.name in _HIDDEN:
            continue
        names = (f.name, former[f.name]) if f.name in former else (f.name,)
        col = next(
            (c for n in names for c in (f"cfg_{n}", n) if c in df.columns),
            None,
        )
        if col is not None:
            out.append((f.name, col))
    return out


def _text(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "None"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _seeds_text(seeds) -> str:
    s = sorted({int(x) for x in seeds})
    if s and s == list(range(s[0], s[-1] + 1)) and len(s) > 2:
        return f"{s[0]}..{s[-1]} ({len(s)} seeds)"
    return f"{', '.join(map(str, s))} ({len(s)} seed{'s' if len(s) != 1 else ''})"


def setup_tables(df, source: str, study: str | None, specs: dict[str, Any]) -> list[Table]:
    """The study's setup: what produced the results, every config field that is the same in
    every run, and the ones that vary (with their values).  Generic over PatrolConfig fields:
    a field added to the config shows up here as soon as runs store it."""
    import patrol_env

    rows = [["results", source]]
    if study:
        rows.append(["study", study])
    algs = algorithm_order(df["algorithm"]) if "algorithm" in df else []
    rows.append(["algorithms", ", ".join(algs) or "none"])
    if "params" in df:
        ps = sorted(
            {
                (a, p)
                for a, p in zip(df["algorithm"], df["params"])
                if isinstance(p, str) and p not in ("{}", "")
            }
        )
        for a, p in ps:
            rows.append(
                [
                    f"parameters of {a}",
                    ", ".join(f"{k}={_text(v)}" for k, v in json.loads(p).items()),
                ]
            )
    if "seed" in df:
        rows.append(["seeds", _seeds_text(df["seed"])])
    if has_conditions(df):
        rows.append(["conditions", ", ".join(condition_order(df))])
    rows.append(["runs", str(len(df))])
    if "version" in df:
        vs = sorted({str(v) for v in df["version"].dropna()})
        rows.append(["patrol_env version of the runs", ", ".join(vs) or "unknown"])
    rows.append(["report written by", f"patrol_env {patrol_env.__version__}"])
    if study and study in specs:
        tr = specs[study].get("trajectory_seeds")
        if tr is not None:
            rows.append(["trajectories kept for seeds", ", ".join(map(str, tr)) or "none"])
    what = Table("Study", ["item", "value"], rows, text_columns=(0, 1))
    fixed, varied = [], []
    for name, col in config_columns(df):
        vals = sorted({_text(v) for v in df[col]}, key=_natural)
        if name in PER_ALGORITHM_FIELDS and "algorithm" in df and len(vals) > 1:
            per = {a: _text(m) for a, m in zip(df["algorithm"], df[col])}
            groups = {
                m: [a for a in algs if per[a] == m] for m in dict.fromkeys(per[a] for a in algs)
            }
            varied.append(
                [
                    name,
                    "per algorithm: "
                    + "; ".join(f"{m} ({', '.join(a)})" for m, a in groups.items()),
                ]
            )
        elif len(vals) == 1:
            fixed.append([name, vals[0]])
        else:
            varied.append([name, ", ".join(vals)])
    if "map" in df:
        paths = sorted({str(m) for m in df["map"]})
        fixed = [r if r[0] != "map" else ["map", ", ".join(paths)] for r in fixed]
    per = SETUP_PAIRS_PER_ROW
    wide = [sum(fixed[k : k + per], []) for k in range(0, len(fixed), per)]
    if wide and len(wide[-1]) < 2 * per:
        wide[-1] += [""] * (2 * per - len(wide[-1]))
    out = [
        what,
        Table(
            "Configuration fixed for every run",
            ["field", "value"] * per,
            wide,
            note="Every PatrolConfig field stored with the runs, read across "
            "(docs/model.md explains each); times in s, lengths in m.",
            text_columns=tuple(range(2 * per)),
        ),
    ]
    out.append(
        Table(
            "Configuration that varies",
            ["field", "values"],
            varied or [["(none)", "every run has the same configuration"]],
            note="Each combination of the varying fields other than noise and seed "
            "is a section of its own below.",
            text_columns=(0, 1),
        )
    )
    return out


def _natural(s: str):
    try:
        return (0, float(s), s)
    except ValueError:
        return (1, 0.0, s)


def _finite(v: Any) -> float | None:
    return None if v is None or not math.isfinite(float(v)) else float(v)


def _cells(df, col: str) -> list[float]:
    return df[col].dropna().astype(float).tolist() if col in df else []


def summary_table(df, algs: list[str], noises: list[float]) -> Table:
    """Per noise level and algorithm: runs, the three idleness measures and the F-score, each
    as mean ± 95 % CI half-width; best two per noise level and column marked (lower idleness,
    higher F)."""
    metrics = [*IDLENESS, ("f_score", metric("f_score").heading)]
    cols = ["noise", "algorithm", "runs", *[lab for _, lab in metrics]]
    cells: list[list[tuple]] = []
    keys: list[tuple[float, str]] = []
    for p in noises:
        for a in algs:
            s = df[(df["algorithm"] == a) & (df["noise"] == p)]
            if s.empty:
                continue
            keys.append((p, a))
            cells.append([t_interval(_cells(s, c)) for c, _ in metrics])
    places = [
        decimals([c[k][0] for c in cells] + [c[k][1] for c in cells]) for k in range(len(metrics))
    ]
    rows = [
        [
            f"{p:g}",
            a,
            str(max(c[k][2] for k in range(len(metrics)))),
            *[fmt_ci(c[k][0], c[k][1], places[k]) for k in range(len(metrics))],
        ]
        for (p, a), c in zip(keys, cells)
    ]
    marks: dict[tuple[int, int], int] = {}
    for p in noises:
        idx = [i for i, (q, _) in enumerate(keys) if q == p]
        for k, (col, _) in enumerate(metrics):
            best = interval_marks(
                [t_stats(cells[i][k][0], cells[i][k][1]) for i in idx],
                higher=metric(col).higher_is_better,
            )
            marks.update({(idx[i], 3 + k): m for i, m in best.items()})
    return Table(
        "Summary: idleness and F-score per noise level",
        cols,
        rows,
        marks,
        note="Each cell: mean ± half-width of the 95 % Student-t confidence interval over "
        "the runs of the row ('± n/a': a single run). Avg idleness: mean over vertices "
        "of each vertex's mean revisit interval; time-avg: time average of the mean "
        "instantaneous idleness; worst: longest revisit interval. F-score of the team's "
        "beliefs at the end. Lower idleness, higher F is better; per noise level and "
        "column: " + MARK_RULE,
        text_columns=(0, 1),
    )


def cells(df, algs: list[str], noises: list[float]):
    """``(algorithm, noise, runs)`` for every combination with at least one run, in order."""
    for a in algs:
        for p in noises:
            s = df[(df["algorithm"] == a) & (df["noise"] == p)]
            if not s.empty:
                yield a, p, s


def consensus_frame(df, algs: list[str], noises: list[float]):
    """Per (algorithm, noise): runs, TP runs and proportion, FP mean and CI half-width,
    consensus-time mean, CI half-width and how many runs reached consensus."""
    import pandas as pd

    recs = []
    for a, p, s in cells(df, algs, noises):
        k = int((s["tp_consensus"] > 0).sum())
        fp, fph, _ = t_interval(_cells(s, "fp_consensus"))
        ct, cth, reached = t_interval(_cells(s, "consensus_time"))
        recs.append(
            {
                "algorithm": a,
                "noise": p,
                "runs": len(s),
                "tp_runs": k,
                "tp": k / len(s),
                "fp": fp,
                "fp_ci": fph,
                "ct": ct,
                "ct_ci": cth,
                "reached": reached,
            }
        )
    return pd.DataFrame(
        recs,
        columns=[
            "algorithm",
            "noise",
            "runs",
            "tp_runs",
            "tp",
            "fp",
            "fp_ci",
            "ct",
            "ct_ci",
            "reached",
        ],
    ).set_index(["algorithm", "noise"])


def consensus_tables(cf, algs: list[str], noises: list[float]) -> list[Table]:
    """One table per (noise, algorithm): TP consensus proportion with its Wilson interval, FP
    consensus count and time to full consensus (mean ± CI, over the runs that reached it)."""
    keys = [(p, a) for p in noises for a in algs if (a, p) in cf.index]
    recs = [cf.loc[(a, p)] for p, a in keys]
    dfp = decimals([r["fp"] for r in recs] + [r["fp_ci"] for r in recs])
    dct = decimals([r["ct"] for r in recs] + [r["ct_ci"] for r in recs])
    rows, marks = [], {}
    for (p, a), r in zip(keys, recs):
        lo, hi = wilson(int(r["tp_runs"]), int(r["runs"]))
        reached = int(r["reached"])
        rows.append(
            [
                f"{p:g}",
                a,
                str(int(r["runs"])),
                f"{r['tp']:.2f} [{lo:.2f}, {hi:.2f}]",
                fmt_ci(r["fp"], r["fp_ci"], dfp),
                fmt_ci(r["ct"], r["ct_ci"], dct) if reached else "not reached",
                f"{reached}/{int(r['runs'])}",
            ]
        )
    for p in noises:
        idx = [i for i, (q, _) in enumerate(keys) if q == p]
        for j, key, hi in ((3, "tp", True), (4, "fp", False), (5, "ct", False)):
            stats = []
            for i in idx:
                r = recs[i]
                if key == "tp":
                    lo_w, hi_w = wilson(int(r["tp_runs"]), int(r["runs"]))
                    stats.append((float(r["tp"]), lo_w, hi_w))
                elif key == "ct" and not int(r["reached"]):
                    stats.append(None)
                else:
                    stats.append(t_stats(_finite(r[key]), _finite(r[f"{key}_ci"])))
            marks.update({(idx[i], j): m for i, m in interval_marks(stats, hi).items()})
    return [
        Table(
            "Consensus on the anomaly per noise level",
            [
                "noise",
                "algorithm",
                "runs",
                "TP consensus [95 % CI]",
                "FP consensus",
                metric("consensus_time").heading,
                "reached",
            ],
            rows,
            marks,
            "TP consensus: proportion of runs ending with positive consensus (>= q robots "
            "hold 1) on an anomalous vertex, with its 95 % Wilson interval. FP consensus: "
            "non-anomalous vertices with positive consensus at the end, mean ± 95 % CI "
            "per run. Time to full consensus (the first time >= q robots, 85 % of the "
            "team by default, hold the true state on every vertex; not the time to TP "
            "consensus on the anomaly): mean ± 95 % CI over the runs that reached it "
            "('reached' counts them). Higher TP, lower FP and time are better; per noise "
            "level: " + MARK_RULE,
            text_columns=(0, 1),
        )
    ]


def pearson_table(df, noises: list[float]) -> tuple[Table, dict[float, dict]]:
    """Pearson r, p of consensus time vs algebraic connectivity per noise level."""
    stats, rows = {}, []
    for p in noises:
        s = df[(df["noise"] == p) & df["consensus_time"].notna()]
        st = pearson(s["algebraic_connectivity"].to_numpy(), s["consensus_time"].to_numpy())
        stats[p] = st
        rows.append(
            [
                f"{p:g}",
                str(st["n"]),
                fmt_fixed(st["r"], 2),
                "n/a" if st["p"] is None else f"{st['p']:.2g}",
                st["why"] or "-",
            ]
        )
    return Table(
        "Consensus time vs algebraic connectivity (Pearson)",
        ["noise", "runs reaching consensus", "r", "p", "note"],
        rows,
        text_columns=(0, 4),
        note=f"Over every run of the noise level that reached consensus (all "
        f"algorithms pooled). r needs 3 points; p is given only from "
        f"{MIN_P_POINTS} points (it assumes bivariate normality, which a few "
        f"points cannot support).",
    ), stats


def curves(
    store, df, grid: np.ndarray, kind: str, column: int, hold: bool
) -> dict[float, dict[str, np.ndarray]]:
    """Per (noise, algorithm) the runs' values of ``kind`` column ``column`` on ``grid``
    (an (runs, len(grid)) array): sample-and-hold (``hold``) or linear interpolation."""
    acc: dict[tuple[float, str], list[np.ndarray]] = {}
    for jid, a, p in zip(df["job_id"], df["algorithm"], df["noise"]):
        s = store.series(jid, kind)
        if s is None or len(s) == 0:
            continue
        if hold:
            idx = np.clip(np.searchsorted(s[:, 0], grid, side="right") - 1, 0, len(s) - 1)
            acc.setdefault((p, a), []).append(s[idx, column])
        else:
            acc.setdefault((p, a), []).append(np.interp(grid, s[:, 0], s[:, column]))
    out: dict[float, dict[str, np.ndarray]] = {}
    for (p, a), runs in acc.items():
        out.setdefault(p, {})[a] = np.asarray(runs, dtype=np.float64)
    return out


def mean_error_curves(store, df, grid: np.ndarray) -> dict[float, dict[str, np.ndarray]]:
    """Mean system error per (noise, algorithm) on ``grid`` (sample-and-hold of each run)."""
    return {
        p: {a: r.mean(axis=0) for a, r in d.items()}
        for p, d in curves(store, df, grid, "series", 1, hold=True).items()
    }


def map_label(spec: Any) -> str:
    """A map's short name (a file's stem)."""
    return Path(str(spec)).name


# ---- resilience: named fault conditions (docs/study.md, The resilience preset) ----------------
#: the condition every other one is compared with (its runs have no fault)
BASELINE_CONDITION = "none"


def has_conditions(df) -> bool:
    """True when the runs belong to named conditions (a study with a ``conditions`` axis)."""
    return "condition" in df and df["condition"].notna().any()


def condition_order(df) -> list[str]:
    """The conditions of the runs: the fault-free baseline first, then by name."""
    names = {str(c) for c in df["condition"].dropna()}
    return sorted(names, key=lambda c: (c != BASELINE_CONDITION, c))


def failure_times(value: Any) -> tuple[float, ...]:
    """The sorted distinct times of a ``failures`` schedule ((time, robot id) pairs): a
    sequence, its JSON text, or the text of a results-table cell (``[300.0, 2],[1100.0, 4]``);
    () for None, NaN or an empty schedule."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ()
    if isinstance(value, str):
        text = value.strip()
        if not text:
            return ()
        value = json.loads(text if text.startswith("[[") or text == "[]" else f"[{text}]")
    return tuple(sorted({float(t) for t, _ in value}))


def condition_failures(df) -> dict[str, tuple[float, ...]]:
    """Condition -> the failure times of its runs (read from their ``failures`` config column;
    () when the column is absent: a build without robot failures)."""
    out = {}
    for c in condition_order(df):
        s = df[df["condition"] == c]
        times: set[float] = set()
        if "failures" in s:
            for v in s["failures"]:
                times.update(failure_times(v))
        out[c] = tuple(sorted(times))
    return out


def fault_windows(times, duration: float) -> list[tuple[float, float]]:
    """The windows after each failure: [t_k, t_(k+1)) for consecutive failure times, the last
    up to ``duration``; the whole episode [0, duration] when there is no failure time within
    it."""
    ts = sorted({float(t) for t in times if 0.0 <= float(t) < float(duration)})
    if not ts:
        return [(0.0, float(duration))]
    return list(zip(ts, [*ts[1:], float(duration)]))


def window_mean(t: np.ndarray, y: np.ndarray, a: float, b: float) -> float:
    """Time average over [a, b] of the curve through the samples (t, y), joined linearly
    (trapezoid rule; the ends interpolated, a jump sampled twice at an end taken from the
    window's side): exact for the stored instantaneous idleness between visits, which grows
    linearly."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if not b > a:
        raise ValueError(f"window_mean: empty window [{a}, {b}]")
    inside = (t > a) & (t < b)
    # a jump sampled twice at an end (two samples at one time): the side inside the window
    k = int(np.searchsorted(t, a, side="right")) - 1
    ya = y[k] if k >= 0 and t[k] == a else np.interp(a, t, y)
    k = int(np.searchsorted(t, b, side="left"))
    yb = y[k] if k < len(t) and t[k] == b else np.interp(b, t, y)
    ts = np.concatenate([[a], t[inside], [b]])
    ys = np.concatenate([[ya], y[inside], [yb]])
    return float(np.sum((ts[1:] - ts[:-1]) * (ys[1:] + ys[:-1]) / 2.0) / (b - a))


def value_at(series: np.ndarray, t: float, column: int = 1) -> float:
    """The value of a piecewise-constant (event) series at time ``t``: the last sample at or
    before ``t`` (the first sample before the series starts)."""
    k = int(np.searchsorted(series[:, 0], t, side="right")) - 1
    return float(series[max(k, 0), column])


def window_metrics(store, df, windows: list[tuple[float, float]]):
    """One row per run and window: condition, algorithm, seed, the window, the time-averaged
    mean instantaneous idleness over the window (stored ``idleness`` series) and the F-score
    of the team's beliefs at the window's end (stored ``f_score`` series; NaN when a run has
    no such series)."""
    import pandas as pd

    recs = []
    for jid, a, c, seed in zip(df["job_id"], df["algorithm"], df["condition"], df["seed"]):
        idl = store.series(jid, "idleness")
        fs = store.series(jid, "f_score")
        for lo, hi in windows:
            recs.append(
                {
                    "condition": c,
                    "algorithm": a,
                    "seed": int(seed),
                    "start": lo,
                    "end": hi,
                    "idleness": (
                        window_mean(idl[:, 0], idl[:, 1], lo, hi)
                        if idl is not None and len(idl)
                        else math.nan
                    ),
                    "f_score": value_at(fs, hi) if fs is not None and len(fs) else math.nan,
                }
            )
    return pd.DataFrame(
        recs, columns=["condition", "algorithm", "seed", "start", "end", "idleness", "f_score"]
    )


def _change(value, base) -> tuple[float | None, float | None]:
    """(value - base, the same relative to base in %) of two means (None where undefined)."""
    if value is None or base is None or not (math.isfinite(value) and math.isfinite(base)):
        return None, None
    return value - base, (100.0 * (value - base) / base if base != 0 else None)


def degradation_rows(wm, algs: list[str], conditions: list[str], windows) -> list[dict]:
    """Per window, condition (other than the baseline) and algorithm: the runs, the mean
    window idleness and F of the condition and of the same algorithm's baseline runs, and the
    absolute and relative changes (relative to the baseline mean)."""
    out = []
    for w in windows:
        in_w = wm[(wm["start"] == w[0]) & (wm["end"] == w[1])]
        for c in conditions:
            if c == BASELINE_CONDITION:
                continue
            for a in algs:
                s = in_w[(in_w["condition"] == c) & (in_w["algorithm"] == a)]
                if s.empty:
                    continue
                b = in_w[(in_w["condition"] == BASELINE_CONDITION) & (in_w["algorithm"] == a)]
                r = {"window": w, "condition": c, "algorithm": a, "runs": len(s)}
                for m in ("idleness", "f_score"):
                    mean, half, _ = t_interval(s[m].tolist())
                    base, _, _ = t_interval(b[m].tolist())
                    d, rel = _change(mean, base)
                    r.update({m: mean, f"{m}_ci": half, f"{m}_base": base})
                    r.update({f"{m}_change": d, f"{m}_rel": rel})
                out.append(r)
    return out


def _pct(x) -> str:
    return "n/a" if x is None else f"{x:+.1f} %"


def degradation_table(wm, algs: list[str], conditions: list[str], windows) -> Table:
    """The degradation table: per window after a failure, condition and algorithm, the
    time-averaged idleness over the window and F at its end against the algorithm's
    fault-free (``none``) runs, as absolute and relative change."""
    rows_ = degradation_rows(wm, algs, conditions, windows)
    di = decimals([r[k] for r in rows_ for k in ("idleness", "idleness_ci", "idleness_base")])
    rows = []
    for r in rows_:
        lo, hi = r["window"]
        rows.append(
            [
                f"[{lo:g}, {hi:g}]",
                r["condition"],
                r["algorithm"],
                str(r["runs"]),
                fmt_fixed(r["idleness_base"], di),
                fmt_ci(r["idleness"], r["idleness_ci"], di),
                "n/a" if r["idleness_change"] is None else f"{r['idleness_change']:+.{di}f}",
                _pct(r["idleness_rel"]),
                fmt_fixed(r["f_score_base"], 3),
                fmt_ci(r["f_score"], r["f_score_ci"], 3),
                "n/a" if r["f_score_change"] is None else f"{r['f_score_change']:+.3f}",
                _pct(r["f_score_rel"]),
            ]
        )
    return Table(
        "Degradation under faults against the fault-free runs",
        [
            "window (s)",
            "condition",
            "algorithm",
            "runs",
            f"idleness, {BASELINE_CONDITION} (s)",
            "idleness (s)",
            "Δ idleness (s)",
            "Δ idleness (%)",
            f"F, {BASELINE_CONDITION}",
            "F",
            "Δ F",
            "Δ F (%)",
        ],
        rows or [["n/a", "(no condition besides none)", "", "", *[""] * 8]],
        note="Windows: from each failure time of the study's conditions to the next (the "
        "last to the end of the episode; the whole episode when no condition has a failure). "
        "Idleness: time average over the window of the mean instantaneous idleness over the "
        "vertices (trapezoid rule over the stored idleness series), mean ± 95 % CI over the "
        "runs; F: F-score of the team's beliefs at the end of the window. The "
        f"'{BASELINE_CONDITION}' columns: the same algorithm's fault-free runs (mean over "
        "their seeds); Δ = condition mean - fault-free mean, % relative to the fault-free "
        "mean (idleness up and F down are worse).",
        text_columns=(0, 1, 2),
    )


def condition_curves(store, df, grid: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Per condition and algorithm the runs' mean instantaneous idleness on ``grid`` (an
    (runs, len(grid)) array; linear between the stored samples)."""
    acc: dict[tuple[str, str], list[np.ndarray]] = {}
    for jid, a, c in zip(df["job_id"], df["algorithm"], df["condition"]):
        s = store.series(jid, "idleness")
        if s is None or len(s) == 0:
            continue
        acc.setdefault((str(c), a), []).append(np.interp(grid, s[:, 0], s[:, 1]))
    out: dict[str, dict[str, np.ndarray]] = {}
    for (c, a), runs in acc.items():
        out.setdefault(c, {})[a] = np.asarray(runs, dtype=np.float64)
    return out
