"""Learned models against the ten classics on the held-out maps (``patrol_env.maps.heldout``).

    python benchmarks/heldout_eval.py --models mappo_3m=examples/models/mappo_cumberland_3m \\
        --seeds 0-9 --out runs/heldout.json

Every map of the split (or ``--maps``) at the reference settings except the map-specific ones
(``fidelity "ros"``, 8 robots, 3600 s; start vertices and the anomaly by the map's default
rules): each model (greedy, through ``agents.mappo.evaluate_actor``, on the observation
``--obs-knowledge`` names, default "channels", the honest one) and each classic on every seed
at noise 0 (time-averaged, average and worst idleness) and at ``--f-noise`` (F-score).  Prints
per map the four metrics, mean ± 95 % Student-t half-width over the seeds, and per model its
difference with the best classic on each metric, paired by seed, with the verdict: "ahead" or
"behind" when the 95 % interval of the difference excludes 0, else "level".  Nothing here
trains or chooses anything: the split is for evaluation only.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from patrol_env.intervals import paired_verdict, t_interval

#: the four headline metrics: (summary key, noise key "0" or "f", lower is better)
HEADLINE = (
    ("time_avg_idleness", "0", True),
    ("avg_idleness", "0", True),
    ("worst_idleness", "0", True),
    ("f_score", "f", False),
)
KEEP = ("time_avg_idleness", "avg_idleness", "worst_idleness", "vertices_not_revisited", "f_score")


def settings(noise: float) -> dict:
    """The reference settings without its cumberland start vertices and anomaly."""
    from patrol_env.study.spec import REFERENCE

    cfg = {k: v for k, v in REFERENCE.items() if k not in ("start_vertices", "anomalies")}
    return {**cfg, "noise": noise}


def episodes(job) -> list[dict]:
    """Summaries of one algorithm (a classic, or a model when ``path``) on one map and noise."""
    import baselines
    import patrol_env
    from patrol_env.maps.heldout import heldout_map

    name, path, map_name, seeds, noise, knowledge = job
    the_map = heldout_map(map_name)
    cfg = settings(noise)
    if path is None:
        policy = baselines.make(name)
        env = patrol_env.make(the_map, **cfg, action_mode=policy.action_mode)
        return [{k: patrol_env.rollout(env, policy, seed=s)[k] for k in KEEP} for s in seeds]
    from agents.mappo import evaluate_model

    out = evaluate_model(path, the_map, seeds, name=name, **cfg, obs_knowledge=knowledge)
    return [{k: s[k] for k in KEEP} for s in out]


def fmt(values, digits=4) -> str:
    x = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    mu, hw, _ = t_interval(x)
    return (
        "n/a" if mu is None else f"{mu:.{digits}g} ± {'n/a' if hw is None else format(hw, '.2g')}"
    )


def verdicts(res: dict, model: str, classics: list[str]) -> list[tuple]:
    """(metric, best classic, its mean, paired mean difference, half-width, verdict)."""
    out = []
    for metric, key, low in HEADLINE:
        sign = 1.0 if low else -1.0

        def mean(c, metric=metric, key=key):
            return statistics.fmean(r[metric] for r in res[c][key])

        best = min(classics, key=lambda c: sign * mean(c))
        mu, hw, _, v = paired_verdict(
            [r[metric] for r in res[model][key]], [r[metric] for r in res[best][key]], low
        )
        out.append((metric, best, mean(best), mu, hw, v))
    return out


def main() -> None:
    from baselines import CLASSIC
    from patrol_env.cliargs import ArgumentError, parse_seeds
    from patrol_env.maps.heldout import HELDOUT_MAPS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", required=True, help="NAME=DIR of saved models")
    ap.add_argument("--maps", default=",".join(HELDOUT_MAPS), help="held-out map names")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--f-noise", type=float, default=0.1)
    ap.add_argument("--obs-knowledge", choices=("channels", "team"), default="channels")
    ap.add_argument(
        "--baselines-from",
        default=None,
        metavar="JSON",
        help="take the classics' episodes from an earlier --out of this script (same maps, "
        "seeds and noise) instead of running them again",
    )
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=None)
    ap.add_argument(
        "--report",
        default=None,
        metavar="JSON",
        help="only print the tables of an earlier --out (its maps that hold every algorithm)",
    )
    a = ap.parse_args()
    if a.report:
        saved = json.loads(Path(a.report).read_text())
        names = [m.split("=", 1)[0] for m in a.models]
        done = [
            m
            for m, r in saved["results"].items()
            if all(len(r.get(n, {})) == 2 for n in [*names, *CLASSIC])
        ]
        report(saved, done, names)
        return
    try:
        seeds = list(parse_seeds(a.seeds))
    except ArgumentError as e:
        ap.error(str(e))
    maps = [m for m in a.maps.split(",") if m]
    bad = sorted(set(maps) - set(HELDOUT_MAPS))
    if bad:
        ap.error(f"--maps: {bad} not in the held-out split {HELDOUT_MAPS}")
    models = [tuple(m.split("=", 1)) for m in a.models]
    algs = list(models)
    noises = {"0": 0.0, "f": a.f_noise}
    res: dict = {}
    if a.baselines_from:
        old = json.loads(Path(a.baselines_from).read_text())
        if old["seeds"] != seeds or old["f_noise"] != a.f_noise:
            ap.error(f"--baselines-from {a.baselines_from}: other seeds or F noise")
        for m in maps:
            res[m] = {c: old["results"][m][c] for c in CLASSIC}
    else:
        algs += [(c, None) for c in CLASSIC]
    jobs = [
        (n, p, m, seeds, noise, a.obs_knowledge)
        for m in maps
        for n, p in algs
        for noise in noises.values()
    ]
    head = {"seeds": seeds, "f_noise": a.f_noise, "obs_knowledge": a.obs_knowledge}
    with ProcessPoolExecutor(a.workers) as pool:
        for (n, _p, m, _s, noise, _k), rows in zip(jobs, pool.map(episodes, jobs)):
            res.setdefault(m, {}).setdefault(n, {})["0" if noise == 0.0 else "f"] = rows
            if a.out:  # as they come
                Path(a.out).write_text(json.dumps({**head, "results": res}, indent=1))
    report({**head, "results": res}, maps, [n for n, _ in models])


def report(saved: dict, maps: list[str], models: list[str]) -> None:
    """Print the tables of ``saved`` (an ``--out`` file's content) for ``maps``."""
    from baselines import CLASSIC

    seeds = saved["seeds"]
    print(
        f"seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}); idleness at noise 0, F at noise "
        f"{saved['f_noise']:g}; models on obs_knowledge={saved['obs_knowledge']}; "
        "mean ± 95 % half-width"
    )
    for m in maps:
        r = saved["results"][m]
        order = sorted(r, key=lambda n: statistics.fmean(x["time_avg_idleness"] for x in r[n]["0"]))
        print(f"\n### {m}\n")
        print("| algorithm | time-avg idleness | avg idleness | worst idleness | F |")
        print("|---|---|---|---|---|")
        for n in order:
            cols = [fmt([x[k] for x in r[n][key]]) for k, key, _ in HEADLINE]
            print(f"| {n} | " + " | ".join(cols) + " |")
        print("\n| model | metric | best classic | model - best (paired) | verdict |")
        print("|---|---|---|---|---|")
        for n in models:
            for metric, best, bm, mu, hw, v in verdicts(r, n, list(CLASSIC)):
                half = "n/a" if hw is None else f"{hw:.2g}"
                diff = "n/a" if mu is None else f"{mu:+.4g} ± {half}"
                print(f"| {n} | {metric} | {best} {bm:.4g} | {diff} | {v} |")


if __name__ == "__main__":
    main()
