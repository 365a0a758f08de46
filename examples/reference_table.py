"""The decision-view table at the reference settings: saved models beside the ten classics.

    python examples/reference_table.py cumberland --seeds 0-19 --obs-knowledge channels \\
        --models MAPPO=examples/models/mappo_cumberland \\
                 graph_ft=examples/models/graph_cumberland_ft --out runs/reference_table.json

Every algorithm runs the reference preset (``patrol_env.study.spec.REFERENCE``: ``fidelity
"ros"``, 8 robots, starts 30 0 12 22 33 4 26 6, anomaly at 30, 3600 s) on each seed at noise
0 (time-averaged, average and worst idleness, vertices not revisited), at ``--f-noise``
(F-score) and at any further ``--noise`` levels (F-score and the time to true-positive
consensus, ``tp_consensus_time``).  A model runs with the fields it needs (``obs_mode``,
``max_vertices``; its ``LearnedPolicy.env_options``) on the observation ``--obs-knowledge``
names (default "channels", the honest one; "team" is the oracle one), greedy, through
``agents.mappo.evaluate_actor`` (all seeds in lockstep; the same actions as
``agents.load_policy``, tested in ``tests/test_mappo.py``).  The scripted policies
(``--baselines``: the ten classics by default, ``classic,PHPCC`` adds the perception policy)
read the coordination view, which ``obs_knowledge`` does not change.  Prints markdown tables,
mean and 95 % Student-t half-width over the seeds, ranked by time-averaged idleness; per model,
its paired difference (same seeds) with the best classic on each headline metric; and writes
every summary to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from patrol_env.intervals import paired_verdict, t_interval

IDLE = ("time_avg_idleness", "avg_idleness", "worst_idleness", "vertices_not_revisited")
KEEP = (*IDLE, "f_score", "tp_consensus_time")
#: the headline metrics: (name, noise key, lower is better)
HEADLINE = (
    ("time_avg_idleness", "0", True),
    ("avg_idleness", "0", True),
    ("worst_idleness", "0", True),
    ("f_score", "f", False),
)


def episodes(job):
    """Summaries of one algorithm on the seeds at one noise level."""
    import baselines
    import patrol_env
    from patrol_env.study.spec import REFERENCE

    name, path, map_, seeds, noise, knowledge = job
    cfg = dict(REFERENCE, noise=noise)
    if path is None:
        policy = baselines.make(name)
        env = patrol_env.make(map_, **cfg, action_mode=policy.action_mode)
        return [{k: patrol_env.rollout(env, policy, seed=s)[k] for k in KEEP} for s in seeds]
    from agents.mappo import evaluate_model

    out = evaluate_model(path, map_, seeds, name=name, **cfg, obs_knowledge=knowledge)
    return [{k: s[k] for k in KEEP} for s in out]


def stored_runs(db, names, seeds, noises):
    """``{name: {noise: [summary per seed]}}`` of the finished runs of a reference study
    (the same config and seeds as :func:`episodes`; ValueError for a run that is missing)."""
    from patrol_env.study.store import load_results

    df = load_results(db)
    df = df[df["status"] == "done"]
    out = {}
    for n in names:
        for p in noises:
            rows = []
            for s in seeds:
                r = df[
                    (df["algorithm"] == n) & (df["seed"] == s) & ((df["noise"] - p).abs() < 1e-9)
                ]
                if len(r) != 1:
                    raise ValueError(f"{db}: {len(r)} finished runs of {n}, seed {s}, noise {p}")
                rows.append({k: _number(r.iloc[0][k]) for k in KEEP})
            out.setdefault(n, {})[f"{p:g}"] = rows
    return out


def _number(v):
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def finite(values):
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def fmt(values, digits=4):
    """Mean ± the 95 % Student-t half-width of the finite values ("n/a" for none)."""
    mu, hw, _ = t_interval(finite(values))
    if mu is None:
        return "n/a"
    return f"{mu:.{digits}g} ± {'n/a' if hw is None else format(hw, '.2g')}"


def main() -> None:
    from baselines import CLASSIC
    from patrol_env.cliargs import ArgumentError, parse_seeds
    from patrol_env.policies import expand

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--models", nargs="*", default=[], help="NAME=DIR of saved models")
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--baselines", default="classic", help="scripted policies (default: classic)")
    ap.add_argument("--f-noise", type=float, default=0.1)
    ap.add_argument("--noise", default="", help="further noise levels (F, TP consensus time)")
    ap.add_argument(
        "--obs-knowledge",
        choices=("channels", "team"),
        default="channels",
        help="the models' observation of the team: channels (honest, default) or team (oracle)",
    )
    ap.add_argument(
        "--baselines-from",
        default=None,
        metavar="DB",
        help="read the scripted policies' runs from a reference study's database "
        "(patrol-env study --preset reference --alg classic,PHPCC --db DB) instead of running them",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    try:
        seeds = list(parse_seeds(a.seeds))
    except ArgumentError as e:
        ap.error(str(e))
    extra = [float(x) for x in a.noise.split(",") if x.strip()]
    noises = list(dict.fromkeys([0.0, a.f_noise, *extra]))
    algs = [tuple(m.split("=", 1)) for m in a.models]
    scripted = [] if a.no_baselines else list(expand(a.baselines.split(",")))
    res = {}
    if a.baselines_from:
        res = stored_runs(a.baselines_from, scripted, seeds, noises)
    else:
        algs += [(b, None) for b in scripted]
    jobs = [(n, p, a.map, seeds, noise, a.obs_knowledge) for n, p in algs for noise in noises]
    head = {"seeds": seeds, "f_noise": a.f_noise, "noises": noises}
    head["obs_knowledge"] = a.obs_knowledge
    head["baselines_from"] = a.baselines_from
    with ProcessPoolExecutor(a.workers) as pool:
        for (n, *_r, noise, _k), rows in zip(jobs, pool.map(episodes, jobs)):
            res.setdefault(n, {})[f"{noise:g}"] = rows
            if a.out:  # as they come
                Path(a.out).write_text(json.dumps({**head, "results": res}, indent=1))
    f = f"{a.f_noise:g}"
    order = sorted(res, key=lambda n: statistics.fmean(r["time_avg_idleness"] for r in res[n]["0"]))
    print(
        f"seeds {a.seeds}; F at noise {a.f_noise}; models on obs_knowledge={a.obs_knowledge}; "
        "mean ± 95 % half-width"
    )
    print(
        "| rank | algorithm | time-avg idleness | avg idleness | worst idleness | "
        f"not revisited | F (noise {a.f_noise:g}) |"
    )
    print("|---|---|---|---|---|---|---|")
    for k, n in enumerate(order, 1):
        r0, rf = res[n]["0"], res[n][f]
        cols = [fmt([r[m] for r in r0]) for m in IDLE[:3]]
        nr = statistics.fmean(r["vertices_not_revisited"] for r in r0)
        print(
            f"| {k} | {n} | "
            + " | ".join(cols)
            + f" | {nr:g} | "
            + fmt([r["f_score"] for r in rf])
            + " |"
        )
    if len(noises) > 2:
        levels = [f"{p:g}" for p in sorted(noises)]
        print("\n| algorithm | " + " | ".join(f"F ({p})" for p in levels), end=" | ")
        print(" | ".join(f"TP consensus time (s) ({p}), reached" for p in levels) + " |")
        print("|---|" + "---|" * (2 * len(levels)))
        for n in order:
            fs = [fmt([r["f_score"] for r in res[n][p]]) for p in levels]
            ts = []
            for p in levels:
                t = [r["tp_consensus_time"] for r in res[n][p]]
                ts.append(f"{fmt(t)}, {len(finite(t))}/{len(t)}")
            print(f"| {n} | " + " | ".join(fs + ts) + " |")
    classics = [n for n in res if n in CLASSIC]
    models = [n for n, p in algs if p is not None]
    if classics and models:
        print("\n| model | metric | best classic | model - best classic (paired) | verdict |")
        print("|---|---|---|---|---|")
        for n in models:
            for metric, key, low in HEADLINE:
                key = f if key == "f" else key
                sign = 1.0 if low else -1.0

                def mean(c, metric=metric, key=key):
                    return statistics.fmean(r[metric] for r in res[c][key])

                best = min(classics, key=lambda c: sign * mean(c))
                mu, hw, _, v = paired_verdict(
                    [r[metric] for r in res[n][key]], [r[metric] for r in res[best][key]], low
                )
                diff = (
                    "n/a"
                    if mu is None
                    else f"{mu:+.4g} ± " + ("n/a" if hw is None else f"{hw:.2g}")
                )
                print(f"| {n} | {metric} | {best} {mean(best):.4g} | {diff} | {v} |")


if __name__ == "__main__":
    main()
