"""Learned models against the classic algorithms in a ``--preset resilience`` study.

::

    patrol-env study --preset resilience --alg classic,ppo:examples/models/graph_resilience \\
        --db runs/resilience.sqlite --workers 2
    python examples/resilience_learned.py runs/resilience.sqlite

Per condition and algorithm: the time-averaged idleness over the whole run (the stored summary
``time_avg_idleness``), over the window after the last failure of the preset (``[1100, 1800]``
s, the time average of the stored ``idleness`` series: patrol_env.study.analysis.window_mean)
and the final F-score, mean (sample std) over the seeds (and the window's median: a few
seeds where the failures trap robots dominate the mean); then, per learned model, the classics
it beats in each condition and its gap to the best classic without faults
(docs/agents.md, "Learned patrollers under faults").  ``--intervals`` shows mean ± the 95 %
Student-t half-width instead of the sample std, and adds per learned model and condition its
difference with the best classic of each column (whole run, window), paired by seed, with the
verdict: "ahead" or "behind" when the 95 % interval of the difference excludes 0, else "level".
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from baselines import CLASSIC
from patrol_env.intervals import paired_verdict, t_interval
from patrol_env.study.analysis import condition_order, window_metrics
from patrol_env.study.store import ResultStore, load_results


def _ms(values, intervals: bool = False) -> str:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if not len(v):
        return "n/a"
    if intervals:
        mu, hw, _ = t_interval(v)
        return f"{mu:.4g} ± {'n/a' if hw is None else format(hw, '.2g')}"
    sd = v.std(ddof=1) if len(v) > 1 else 0.0
    return f"{v.mean():.4g} ({sd:.2g})"


def _paired(mine, best) -> str:
    """``mine - best`` (two seed -> value maps) over their common seeds: mean ± 95 % half-width
    and the verdict (lower is better)."""
    seeds = sorted(set(mine) & set(best))
    mu, hw, n, verdict = paired_verdict([mine[s] for s in seeds], [best[s] for s in seeds])
    if mu is None:
        return "n/a"
    half = "n/a" if hw is None else f"{hw:.2g}"
    return f"{mu:+.4g} ± {half} ({verdict}, {n} seeds)"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("db", help="the study's results database")
    ap.add_argument("--window", default="1100,1800", help="START,END (s) (default 1100,1800)")
    ap.add_argument(
        "--intervals", action="store_true", help="95 %% intervals and paired differences"
    )
    args = ap.parse_args(argv)
    lo, hi = (float(x) for x in args.window.split(","))
    df = load_results(args.db)
    df = df[df["status"] == "done"] if "status" in df else df
    store = ResultStore(args.db, readonly=True)
    wm = window_metrics(store, df, [(lo, hi)])
    algs = list(dict.fromkeys(df["algorithm"]))
    classics = [a for a in algs if a in CLASSIC]  # learned models show by their labels
    learned = [a for a in algs if a not in CLASSIC]
    conds = condition_order(df)
    means: dict[tuple[str, str], tuple[float, float]] = {}
    per_seed: dict[tuple[str, str], tuple[dict, dict]] = {}
    ci = args.intervals
    print(
        f"| condition | algorithm | runs | TAI whole run (s) | TAI [{lo:g}, {hi:g}] (s) "
        f"| its median | F |"
    )
    print("|---|---|---|---|---|---|---|")
    for c in conds:
        rows = []
        for a in algs:
            s = df[(df["condition"] == c) & (df["algorithm"] == a)]
            w = wm[(wm["condition"] == c) & (wm["algorithm"] == a)]
            if s.empty:
                continue
            means[c, a] = (float(s["time_avg_idleness"].mean()), float(w["idleness"].mean()))
            per_seed[c, a] = (
                dict(zip(s["seed"], s["time_avg_idleness"])),
                dict(zip(w["seed"], w["idleness"])),
            )
            rows.append(
                (
                    means[c, a][1],
                    f"| {c} | {a} | {len(s)} | {_ms(s['time_avg_idleness'], ci)} "
                    f"| {_ms(w['idleness'], ci)} | {w['idleness'].median():.4g} "
                    f"| {_ms(s['f_score'], ci)} |",
                )
            )
        for _, line in sorted(rows):
            print(line)
    print()
    for m in learned:
        print(f"{m}:")
        for c in conds:
            if (c, m) not in means:
                continue
            mine = means[c, m][1]
            beaten = [a for a in classics if (c, a) in means and mine < means[c, a][1]]
            lost = [a for a in classics if (c, a) in means and a not in beaten]
            print(
                f"  {c}: window TAI {mine:.4g}; below {len(beaten)} of "
                f"{len(beaten) + len(lost)} classics"
                + (f" (not: {', '.join(lost)})" if lost else "")
            )
            here = [a for a in classics if (c, a) in means]
            if ci and here:
                for k, what in ((0, "whole run"), (1, "window")):
                    best = min(here, key=lambda a, k=k: means[c, a][k])
                    diff = _paired(per_seed[c, m][k], per_seed[c, best][k])
                    print(f"    {what}: minus best classic {best}: {diff}")
        if ("none", m) in means:
            best = min((means["none", a][0], a) for a in classics if ("none", a) in means)
            gap = 100.0 * (means["none", m][0] - best[0]) / best[0]
            print(
                f"  none, whole run: {means['none', m][0]:.4g} vs best classic {best[1]} "
                f"{best[0]:.4g} ({gap:+.1f} %)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
