"""Wall time of one navground-backend episode: cumberland, 8 robots, 3600 s, and where it goes.

    python benchmarks/bench_navground.py [--algorithm CR] [--fidelity ros] [--planner ORCA]
        [--duration 3600] [--seed 0] [--repeats 1] [--profile]

Prints the wall and CPU time of each repeat and their medians, the time inside navground's world step
(``World.update``), in the backend's own Python (positions, waypoints, contacts) and in the
policy and env around it, plus the episode's visits, decisions, recoveries and abandoned legs.
Needs the optional extra ``nav``.  The target (docs/model.md, "The navground backend"): at most
15 s of wall time for the default episode.
"""

from __future__ import annotations

import argparse
import statistics
import time


def run(args) -> dict:
    import baselines
    import patrol_env
    from patrol_env.sim import navground_backend as nb

    env = patrol_env.make(
        "cumberland",
        n_robots=8,
        fidelity=args.fidelity,
        backend="navground",
        local_planner=args.planner,
        duration=args.duration,
    )
    clock = {"world": 0.0, "step": 0.0}
    step = nb.NavgroundMotion._step
    update_world = None

    def timed_step(self, t):
        nonlocal update_world
        if update_world is None:
            real = self.world.update

            def update_world(dt):
                t0 = time.perf_counter()
                real(dt)
                clock["world"] += time.perf_counter() - t0

            self.world.update = update_world
        t0 = time.perf_counter()
        step(self, t)
        clock["step"] += time.perf_counter() - t0

    nb.NavgroundMotion._step = timed_step
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        out = patrol_env.rollout(env, baselines.make(args.algorithm), seed=args.seed)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        nb.NavgroundMotion._step = step
    sim = env.sim
    return {
        "wall": wall,
        "cpu": cpu,
        "world": clock["world"],
        "backend": clock["step"] - clock["world"],
        "rest": wall - clock["step"],
        "visits": sim.n_visits,
        "decisions": sum(sim.decisions),
        "recoveries": sum(sim.recoveries),
        "abandoned": sum(sim.aborted),
        "avg_idleness": out["avg_idleness"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algorithm", default="CR")
    ap.add_argument("--fidelity", default="ros")
    ap.add_argument("--planner", default="ORCA")
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--profile", action="store_true", help="cProfile the first repeat")
    args = ap.parse_args(argv)
    rows = []
    for k in range(args.repeats):
        if args.profile and k == 0:
            import cProfile
            import pstats

            prof = cProfile.Profile()
            row = prof.runcall(run, args)
            pstats.Stats(prof).sort_stats("tottime").print_stats(15)
        else:
            row = run(args)
        rows.append(row)
        print(
            f"repeat {k}: {row['wall']:.2f} s wall, {row['cpu']:.2f} s CPU (world.update {row['world']:.2f} s, backend "
            f"{row['backend']:.2f} s, env and policy {row['rest']:.2f} s); visits "
            f"{row['visits']}, decisions {row['decisions']}, recoveries {row['recoveries']}, "
            f"abandoned {row['abandoned']}, avg idleness {row['avg_idleness']:.1f} s"
        )
    med = statistics.median(r["wall"] for r in rows)
    cpu = statistics.median(r["cpu"] for r in rows)
    print(
        f"cumberland, 8 robots, {args.duration:g} s, {args.algorithm}, {args.fidelity}, "
        f"{args.planner}: median {med:.2f} s wall, {cpu:.2f} s CPU over {len(rows)} repeat(s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
