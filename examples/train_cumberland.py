"""Train MaskablePPO on cumberland with 8 robots, then compare it with the ten classic baselines
at the reference settings (the study's ``reference`` preset, ``patrol_env.study.spec.REFERENCE``:
fidelity "ros", anomaly at vertex 30, start vertices from initial_poses, comm range 5 m,
timeout 30 s, 3600 s; 20 seeds).

    python examples/train_cumberland.py [MAP.graph] [--minutes 20] [--n-envs 2] [--out DIR]
    python examples/train_cumberland.py --evaluate-only --out DIR     # an existing run

Training stops at ``--timesteps`` decisions or after ``--minutes`` of wall time, whichever
comes first; the model, its env config, checkpoints and CSV logs go to ``--out``.  The
evaluation prints two tables, ranked by time-averaged idleness: noise 0 and noise 0.1, and for
each headline metric whether the model beats the best baseline on it (time-averaged, average
and worst idleness at noise 0: lower is better; F-score at noise 0.1: at least as high).
Training uses the same reference config (at noise 0); ``--baselines all`` compares with every
registered baseline (the perceptive ones too) instead of ``baselines.CLASSIC``.
Needs the RL extras (``pip install 'patrol_env[rl]'``).
"""

from __future__ import annotations

import argparse
import time

DEFAULT_MAP = "cumberland"  # a packaged patrolling_sim map


def _mean(summaries: list[dict], key: str) -> float:
    vals = [s[key] for s in summaries if s.get(key) is not None]
    return sum(vals) / len(vals) if vals else float("inf")


def verdicts(results: dict, noisy: dict) -> list[str]:
    """One line per headline metric: the model against the best baseline on that metric."""
    lines = []
    for key, res, higher in (
        ("time_avg_idleness", results, False),
        ("avg_idleness", results, False),
        ("worst_idleness", results, False),
        ("f_score", noisy, True),
    ):
        sign = -1.0 if higher else 1.0
        best = min((k for k in res if k != "PPO"), key=lambda k: sign * _mean(res[k], key))
        a, b = _mean(res["PPO"], key), _mean(res[best], key)
        ok = a >= b if higher else a < b
        lines.append(
            f"{key}{' (noise 0.1)' if res is noisy else ''}: PPO {a:.4g} vs best "
            f"baseline {best} {b:.4g}: {'beats' if ok else 'does not beat'}"
            f"{' (or matches)' if higher and ok else ''}"
        )
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("map", nargs="?", default=str(DEFAULT_MAP), help="map name or .graph file")
    p.add_argument("--robots", type=int, default=8)
    p.add_argument("--timesteps", type=int, default=5_000_000)
    p.add_argument("--minutes", type=float, default=20.0, help="wall-time budget of training")
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default="subproc")
    p.add_argument("--attribution", choices=("robot", "event"), default="robot")
    p.add_argument(
        "--reward",
        choices=("idleness", "visit"),
        default="idleness",
        help="env reward (PatrolConfig.reward)",
    )
    p.add_argument(
        "--no-average-reward",
        action="store_true",
        help="plain rewards (default: differential, minus the running reward rate)",
    )
    p.add_argument("--gamma", type=float, default=0.99, help="PPO discount per decision")
    p.add_argument(
        "--reward-sq-weight",
        type=float,
        default=0.0,
        help="experimental decision-view term: minus this weight times the "
        "squared-idleness integral (agents.ExperimentalReward sq_weight)",
    )
    p.add_argument("--baselines", choices=("classic", "all"), default="classic")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(20)), help="evaluation seeds")
    p.add_argument("--out", default="runs/cumberland8")
    p.add_argument("--evaluate-only", action="store_true", help="evaluate the model in --out")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args()

    import baselines
    from agents.evaluate import compare, comparison_table
    from agents.train import TrainConfig, train
    from patrol_env.study.spec import REFERENCE

    ref = {**REFERENCE, "n_robots": args.robots}
    t0 = time.perf_counter()
    if not args.evaluate_only:
        env_options = {k: v for k, v in ref.items() if k != "n_robots"}
        config = TrainConfig(
            map=args.map,
            n_robots=args.robots,
            timesteps=args.timesteps,
            seed=args.seed,
            n_envs=args.n_envs,
            vec_env=args.vec_env,
            attribution=args.attribution,
            env_options={**env_options, "reward": args.reward},
            average_reward=not args.no_average_reward,
            experimental={"sq_weight": args.reward_sq_weight},
            ppo={"gamma": args.gamma},
            max_seconds=args.minutes * 60.0,
        )
        res = train(config, args.out, progress=not args.no_progress)
        print(
            f"trained {res.timesteps} decisions in {res.wall_time / 60:.1f} min "
            f"({res.timesteps / res.wall_time:.0f} decisions/s); model {res.model_path}"
        )
    every = list(baselines.registered() if args.baselines == "all" else baselines.CLASSIC)
    results = compare(args.out, seeds=args.seeds, baselines=every, name="PPO", **ref)
    print(comparison_table(results))
    noisy = compare(args.out, seeds=args.seeds, baselines=every, noise=0.1, name="PPO", **ref)
    print("noise 0.1:")
    print(comparison_table(noisy))
    for line in verdicts(results, noisy):
        print(line)
    print(f"total time {(time.perf_counter() - t0) / 60:.1f} min")


if __name__ == "__main__":
    main()
