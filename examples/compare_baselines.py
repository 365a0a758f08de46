"""Run a few baselines on a map and print their idleness and perception figures side by side.

    python examples/compare_baselines.py [MAP] [--seeds 5] [--noise 0.1]

MAP is a built-in name (default "office"), a packaged patrolling_sim map name (e.g.
"cumberland") or a .graph path.
"""

from __future__ import annotations

import argparse
import statistics

import baselines
import patrol_env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map", nargs="?", default="office")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--algorithms", default="RAND,CR,CGG,SEBS,DTAG")
    args = ap.parse_args()
    print(
        f"{'alg':<6} {'avg idleness':>13} {'worst':>8} {'F-score':>8} {'consensus':>10} "
        f"{'alg. conn.':>10}"
    )
    for name in args.algorithms.split(","):
        rows = []
        for seed in range(args.seeds):
            policy = baselines.make(name)
            env = patrol_env.make(
                args.map, n_robots=8, noise=args.noise, action_mode=policy.action_mode
            )
            rows.append(patrol_env.rollout(env, policy, seed=seed))
        ct = [r["consensus_time"] for r in rows if r["consensus_time"] is not None]
        print(
            f"{name:<6} {statistics.mean(r['avg_idleness'] for r in rows):13.1f} "
            f"{statistics.mean(r['worst_idleness'] for r in rows):8.0f} "
            f"{statistics.mean(r['f_score'] for r in rows):8.3f} "
            f"{(f'{statistics.mean(ct):.0f} s' if ct else 'never'):>10} "
            f"{statistics.mean(r['algebraic_connectivity'] for r in rows):10.1f}"
        )


if __name__ == "__main__":
    main()
