"""The decision-view table at the reference settings: saved models beside the ten classics.

    python examples/reference_table.py cumberland --seeds 0-19 \\
        --models MAPPO=examples/models/mappo_cumberland \\
                 graph_ft=examples/models/graph_cumberland_ft --out runs/reference_table.json

Every algorithm runs the reference preset (``patrol_env.study.spec.REFERENCE``: ``fidelity
"ros"``, 8 robots, starts 30 0 12 22 33 4 26 6, anomaly at 30, 3600 s) on each seed at noise
0 (time-averaged, average and worst idleness, vertices not revisited) and at ``--f-noise``
(F-score).  A model runs with the fields it needs (``obs_mode``, ``max_vertices``; its
``LearnedPolicy.env_options``), greedy, through ``agents.mappo.evaluate_actor`` (all seeds
in lockstep; the same actions as ``agents.load_policy``, tested in ``tests/test_mappo.py``).  Prints a markdown table, mean (std) over the seeds,
ranked by time-averaged idleness, and writes every summary to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

IDLE = ("time_avg_idleness", "avg_idleness", "worst_idleness", "vertices_not_revisited")


def episodes(job):
    """Summaries of one algorithm on the seeds at one noise level."""
    import agents
    import baselines
    import patrol_env
    from patrol_env.study.spec import REFERENCE

    name, path, map_, seeds, noise = job
    cfg = dict(REFERENCE, noise=noise)
    keep = (*IDLE, "f_score")
    if path is None:
        policy = baselines.make(name)
        env = patrol_env.make(map_, **cfg, action_mode=policy.action_mode)
        return [{k: patrol_env.rollout(env, policy, seed=s)[k] for k in keep} for s in seeds]
    from agents.mappo import actor_from_model, evaluate_actor

    opts = agents.load_policy("ppo", path, name=name).env_options
    obs = opts.get("obs_mode", "flat")
    actor = actor_from_model(path, obs=obs)
    out = evaluate_actor(actor, map_, seeds, obs=obs, **cfg, **opts)
    return [{k: s[k] for k in keep} for s in out]


def fmt(values, digits=4):
    mu = statistics.fmean(values)
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{mu:.{digits}g} ({sd:.2g})"


def main() -> None:
    from baselines import CLASSIC
    from patrol_env.cliargs import parse_seeds

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--models", nargs="*", default=[], help="NAME=DIR of saved models")
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--f-noise", type=float, default=0.1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    seeds = list(parse_seeds(a.seeds))
    algs = [tuple(m.split("=", 1)) for m in a.models]
    if not a.no_baselines:
        algs += [(b, None) for b in CLASSIC]
    jobs = [(n, p, a.map, seeds, noise) for n, p in algs for noise in (0.0, a.f_noise)]
    res = {}
    with ProcessPoolExecutor(a.workers) as pool:
        for (n, _p, _m, _s, noise), rows in zip(jobs, pool.map(episodes, jobs)):
            res.setdefault(n, {})["noise_0" if noise == 0.0 else "noise_f"] = rows
            if a.out:  # as they come
                Path(a.out).write_text(
                    json.dumps({"seeds": seeds, "f_noise": a.f_noise, "results": res}, indent=1)
                )
    order = sorted(
        res, key=lambda n: statistics.fmean(r["time_avg_idleness"] for r in res[n]["noise_0"])
    )
    print(f"seeds {a.seeds}; F at noise {a.f_noise}")
    print(
        "| rank | algorithm | time-avg idleness | avg idleness | worst idleness | "
        f"not revisited | F (noise {a.f_noise:g}) |"
    )
    print("|---|---|---|---|---|---|---|")
    for k, n in enumerate(order, 1):
        r0, rf = res[n]["noise_0"], res[n]["noise_f"]
        cols = [fmt([r[m] for r in r0]) for m in IDLE[:3]]
        nr = statistics.fmean(r["vertices_not_revisited"] for r in r0)
        print(
            f"| {k} | {n} | "
            + " | ".join(cols)
            + f" | {nr:g} | "
            + fmt([r["f_score"] for r in rf])
            + " |"
        )


if __name__ == "__main__":
    main()
