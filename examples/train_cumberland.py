"""Train MaskablePPO on cumberland with 8 robots, then compare it with RAND, CR and the best
available baseline on the same env and seeds.

    python examples/train_cumberland.py [MAP.graph] [--minutes 20] [--n-envs 2] [--out DIR]

Training stops at ``--timesteps`` decisions or after ``--minutes`` of wall time, whichever
comes first; the model, its env config, checkpoints and CSV logs go to ``--out``.
Needs the RL extras (``pip install 'patrol_env[rl]'``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

DEFAULT_MAP = (Path(__file__).resolve().parents[1].parent / "shared" / "maps" / "patrolling_sim"
               / "cumberland.graph")


def _mean(summaries: list[dict], key: str) -> float:
    vals = [s[key] for s in summaries if s.get(key) is not None]
    return sum(vals) / len(vals) if vals else float("inf")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("map", nargs="?", default=str(DEFAULT_MAP), help="a .graph file")
    p.add_argument("--robots", type=int, default=8)
    p.add_argument("--timesteps", type=int, default=5_000_000)
    p.add_argument("--minutes", type=float, default=20.0, help="wall-time budget of training")
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default="subproc")
    p.add_argument("--attribution", choices=("robot", "event"), default="robot")
    p.add_argument("--reward", choices=("idleness", "visit"), default="idleness",
                   help="env reward (PatrolConfig.reward)")
    p.add_argument("--no-average-reward", action="store_true",
                   help="plain rewards (default: differential, minus the running reward rate)")
    p.add_argument("--gamma", type=float, default=0.99, help="PPO discount per decision")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                   help="evaluation seeds")
    p.add_argument("--out", default="runs/cumberland8")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args()
    if not Path(args.map).is_file():
        raise SystemExit(f"map {args.map} not found (pass the path of cumberland.graph)")

    from agents.evaluate import compare, comparison_table
    from agents.train import train

    t0 = time.perf_counter()
    res = train(args.map, args.robots, args.timesteps, args.out, seed=args.seed,
                n_envs=args.n_envs, vec_env=args.vec_env, attribution=args.attribution,
                env_options={"reward": args.reward}, average_reward=not args.no_average_reward,
                ppo_kwargs={"gamma": args.gamma}, max_seconds=args.minutes * 60.0,
                progress=not args.no_progress)
    print(f"trained {res.timesteps} decisions in {res.wall_time / 60:.1f} min "
          f"({res.timesteps / res.wall_time:.0f} decisions/s); model {res.model_path}")
    results = compare(res.model_path, seeds=args.seeds, baselines=["RAND", "CR"], best=True)
    print(comparison_table(results))
    # avg_idleness averages only the vertices that were revisited: a policy that neglects
    # vertices can look good on it, so a win also needs no more unrevisited vertices
    ppo = results["PPO"]
    for name in dict.fromkeys(["RAND", "CR", results.best]):
        if name and name in results:
            a, b = _mean(ppo, "avg_idleness"), _mean(results[name], "avg_idleness")
            ua, ub = (_mean(ppo, "vertices_not_revisited"),
                      _mean(results[name], "vertices_not_revisited"))
            verdict = "beats" if a < b and ua <= ub else "does not beat"
            print(f"PPO {verdict} {name} on avg_idleness: {a:.2f} vs {b:.2f} "
                  f"(vertices not revisited {ua:g} vs {ub:g}; time-averaged idleness "
                  f"{_mean(ppo, 'time_avg_idleness'):.2f} vs "
                  f"{_mean(results[name], 'time_avg_idleness'):.2f})")
    print(f"total time {(time.perf_counter() - t0) / 60:.1f} min")


if __name__ == "__main__":
    main()
