"""What the honest observation costs: one env.step episode per run, oracle and honest
interleaved.

    python benchmarks/bench_honest_obs.py [--map cumberland] [--robots 8] [--obs graph]
        [--fidelity ros] [--duration 3600] [--repeats 5] [--message-loss 0.0]

Each repeat runs one episode with ``obs_knowledge="team"`` (the oracle observation) and one with
``obs_knowledge="channels"`` (the honest one), in alternating order, driven by RAND (which reads
no observation, so both runs take the same trajectory), every step's observations read in full
(as a learner's rollout does).  Prints the median wall time of each and the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import time


def episode(map_: str, opts: dict, seed: int) -> tuple[float, int]:
    import patrol_env
    from patrol_env.policies import resolve_policy

    env = patrol_env.make(map_, **opts)
    policy = resolve_policy("RAND")
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed=seed)
    steps = 0
    while env.agents:
        for o in obs.values():  # every observation read, as a rollout buffer does
            o["observation"]
        obs, _, _, _, infos = env.step(policy.act(obs, infos))
        steps += 1
    return time.perf_counter() - t0, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="cumberland")
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--obs", default="graph", choices=("flat", "graph"))
    ap.add_argument("--fidelity", default="ros")
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--message-loss", type=float, default=0.0)
    a = ap.parse_args()
    base = dict(n_robots=a.robots, obs_mode=a.obs, fidelity=a.fidelity, duration=a.duration)
    if a.message_loss > 0:
        base.update(message_channel="agent_loop", message_loss=a.message_loss)
    times: dict[str, list[float]] = {"team": [], "channels": []}
    steps = {}
    for r in range(a.repeats):
        order = ("team", "channels") if r % 2 == 0 else ("channels", "team")
        for mode in order:
            dt, n = episode(a.map, {**base, "obs_knowledge": mode}, seed=r)
            times[mode].append(dt)
            steps[mode] = n
    med = {k: statistics.median(v) for k, v in times.items()}
    for k in ("team", "channels"):
        print(
            f"obs_knowledge={k:<8} median {med[k]:.3f} s per episode ({steps[k]} steps; "
            f"runs {', '.join(f'{x:.3f}' for x in times[k])})"
        )
    print(f"honest / oracle: {med['channels'] / med['team']:.3f}")


if __name__ == "__main__":
    main()
