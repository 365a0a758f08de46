"""Train PPO with RLlib (new API stack) on the patrol env: one policy shared by every robot,
invalid goals masked, only deciding robots sampled (:mod:`patrol_env.integrations.rllib`).

    python examples/train_rllib.py --map cumberland --robots 8 --fidelity ros \\
        --env-runners 2 --iterations 20
    python examples/train_rllib.py --address auto ...     # on a running Ray cluster

One line per training iteration::

    iter N  env_steps/s X  decisions/s Y  return Z  idleness W

env_steps/s: parallel-env steps sampled per wall-clock second of the iteration; decisions/s:
robot decisions (RLlib's agent steps) per second; return: RLlib's mean episode return (the sum
over robots of their rewards: differential ones, see :func:`masked_ppo_config`, so measured
against a moving reward rate) of the episodes finished recently; idleness: their mean
time-averaged idleness in seconds (the patrol's yardstick).  The PPO settings are those of
:func:`~patrol_env.integrations.rllib.masked_ppo_config` (the project's MaskablePPO trainer's).  ``--minutes`` is the wall-time
budget of training (no iteration starts that would overrun it at the last one's pace); ``--out DIR`` saves the shared RLModule (``DIR/module``) and
the per-iteration log (``DIR/log.csv``) for ``--evaluate``, which runs the saved policy and the
classic baselines on the same env with :func:`patrol_env.rollout` (one episode per seed).
Needs the ``rllib`` extra (``pip install 'patrol_env[rllib]'``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import time


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--map", default="cumberland", help="map name or .graph file")
    p.add_argument("--robots", type=int, default=8)
    p.add_argument("--fidelity", default="ros", help='"graph", "ros" or "fork"')
    p.add_argument("--duration", type=float, default=600.0, help="episode length (s)")
    p.add_argument(
        "--obs-knowledge",
        choices=("channels", "team"),
        default="channels",
        help="what a robot's observation knows of the team (PatrolConfig.obs_knowledge): "
        "'channels', the honest one (default), or 'team', the oracle one; saved with the run, "
        "so --evaluate compares the policy with the classics on the observation it learned from",
    )
    p.add_argument("--env-runners", type=int, default=2)
    p.add_argument("--envs-per-runner", type=int, default=1)
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--minutes", type=float, default=None, help="stop after this wall time")
    p.add_argument("--batch", type=int, default=4000, help="decisions per training batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--epochs", type=int, default=5, help="PPO epochs per batch")
    p.add_argument(
        "--no-average-reward",
        action="store_true",
        help="train on the plain rewards instead of the differential ones",
    )
    p.add_argument(
        "--sample-only",
        action="store_true",
        help="measure sampling through the env runners only (no learning)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch threads per process (driver/learner and each env runner)",
    )
    p.add_argument("--address", default=None, help='Ray cluster address ("auto": the running one)')
    p.add_argument("--out", default=None, help="save the module and log.csv here")
    p.add_argument("--evaluate", default=None, metavar="DIR", help="evaluate a saved run")
    p.add_argument("--seeds", type=int, default=10, help="evaluation seeds")
    p.add_argument(
        "--stochastic",
        action="store_true",
        help="evaluate by sampling the masked policy (default: its most probable goal)",
    )
    p.add_argument(
        "--baselines",
        default=",".join(
            ("RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS", "DTAG", "DTAP")
        ),
    )
    return p.parse_args(argv)


def env_config(args: argparse.Namespace) -> dict:
    return {
        "map": args.map,
        "n_robots": args.robots,
        "fidelity": args.fidelity,
        "duration": args.duration,
        "obs_knowledge": args.obs_knowledge,
    }


def saved_config(run_dir: str):
    """(map, PatrolConfig) of a saved run's ``env_config.json``: the env the policy and the
    classics are evaluated on (a run saved without ``obs_knowledge`` learned from the oracle
    observation, the PatrolConfig default)."""
    from patrol_env.config import PatrolConfig

    with open(os.path.join(run_dir, "env_config.json")) as f:
        cfg = json.load(f)
    the_map = cfg.pop("map")
    return the_map, PatrolConfig(map=the_map, **cfg)


def train(args: argparse.Namespace) -> None:
    import ray
    import torch

    from patrol_env.integrations.rllib import masked_ppo_config

    # small networks: more threads only add synchronisation, worse on a busy machine
    torch.set_num_threads(args.torch_threads)
    threads = str(args.torch_threads)
    ray.init(
        address=args.address,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}},
    )
    config = (
        masked_ppo_config(
            env_config(args),
            env_runners=args.env_runners,
            envs_per_runner=args.envs_per_runner,
            average_reward=not args.no_average_reward,
        )
        .training(
            train_batch_size_per_learner=args.batch,
            minibatch_size=min(256, args.batch),
            num_epochs=args.epochs,
            lr=args.lr,
        )
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    if args.sample_only:
        sample_only(algo, args)
        algo.stop()
        ray.shutdown()
        return
    log = []
    t_start = time.perf_counter()
    env_prev = agent_prev = 0
    for it in range(1, args.iterations + 1):
        t0 = time.perf_counter()
        res = algo.train()
        dt = time.perf_counter() - t0
        runners = res["env_runners"]
        env_steps = runners["num_env_steps_sampled_lifetime"]
        agent_steps = _total(runners["num_agent_steps_sampled_lifetime"])
        ret = runners.get("episode_return_mean", math.nan)
        idleness = runners.get("patrol", {}).get("time_avg_idleness", math.nan)
        row = {
            "iter": it,
            "wall": time.perf_counter() - t_start,
            "env_steps_per_s": (env_steps - env_prev) / dt,
            "decisions_per_s": (agent_steps - agent_prev) / dt,
            "return": ret,
            "time_avg_idleness": idleness,
            "env_steps": env_steps,
            "decisions": agent_steps,
        }
        env_prev, agent_prev = env_steps, agent_steps
        log.append(row)
        print(
            f"iter {it}  env_steps/s {row['env_steps_per_s']:.0f}  "
            f"decisions/s {row['decisions_per_s']:.0f}  return {ret:.4g}  "
            f"idleness {idleness:.4g}",
            flush=True,
        )
        if args.out:
            _save(algo, args, log)
        # stop before an iteration as long as the last one would overrun the budget
        if args.minutes is not None and time.perf_counter() - t_start + dt > 60 * args.minutes:
            break
    algo.stop()
    ray.shutdown()


def sample_only(algo, args: argparse.Namespace) -> None:
    """Time the env runners' sampling alone (the policy's forward passes included, no
    learning): each iteration every runner samples ``--batch`` / runners decisions."""
    group = algo.env_runner_group
    runners = max(1, args.env_runners)
    per_runner = args.batch // runners
    for it in range(1, args.iterations + 1):
        t0 = time.perf_counter()
        episodes = group.foreach_env_runner(
            lambda r: r.sample(num_timesteps=per_runner),
            local_env_runner=args.env_runners == 0,
        )
        dt = time.perf_counter() - t0
        flat = [e for eps in episodes for e in eps]
        env_steps = sum(e.env_steps() for e in flat)
        decisions = sum(e.agent_steps() for e in flat)
        done = [e.get_return() for e in flat if e.is_done and e.env_t_started == 0]
        ret = statistics.mean(done) if done else math.nan
        print(
            f"iter {it}  env_steps/s {env_steps / dt:.0f}  decisions/s {decisions / dt:.0f}  "
            f"return {ret:.4g}",
            flush=True,
        )


def _total(value) -> float:
    """RLlib reports agent steps per agent id (a dict) or as one number."""
    return sum(value.values()) if isinstance(value, dict) else value


def _save(algo, args: argparse.Namespace, log: list[dict]) -> None:
    os.makedirs(args.out, exist_ok=True)
    module = algo.get_module("shared")
    module.save_to_path(os.path.join(args.out, "module"))
    with open(os.path.join(args.out, "env_config.json"), "w") as f:
        json.dump(env_config(args), f)
    with open(os.path.join(args.out, "log.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(log[0]))
        w.writeheader()
        w.writerows(log)


class RLlibPolicy:
    """A saved shared RLModule as a team policy (the :mod:`baselines.base` protocol): each
    deciding robot takes the most probable valid goal."""

    name = "RLlib-PPO"
    action_mode = "neighbors"

    def __init__(self, path: str, stochastic: bool = False) -> None:
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.module = RLModule.from_checkpoint(path)
        self.stochastic = stochastic
        if stochastic:
            self.name = "RLlib-PPO-sampled"

    def reset(self, env, seed=None) -> None:
        import torch

        self.env = env.unwrapped
        self.gen = torch.Generator().manual_seed(0 if seed is None else int(seed))

    def act(self, observations, infos):
        import numpy as np
        import torch

        base = self.env
        actions = {a: int(infos[a]["goal"]) for a in base.agents}
        deciding = sorted(base.sim.pending)
        if not deciding:
            return actions
        obs = np.stack([observations[base.possible_agents[i]]["observation"] for i in deciding])
        mask = np.stack([base.action_mask(i) for i in deciding]).astype(np.float32)
        batch = {
            "obs": {"observations": torch.from_numpy(obs), "action_mask": torch.from_numpy(mask)}
        }
        with torch.no_grad():
            logits = self.module.forward_inference(batch)["action_dist_inputs"]
        if self.stochastic:  # masked logits: invalid goals have probability ~0
            probs = torch.softmax(logits, -1)
            goals = torch.multinomial(probs, 1, generator=self.gen).squeeze(-1).tolist()
        else:
            goals = logits.argmax(-1).tolist()
        for i, g in zip(deciding, goals):
            actions[base.possible_agents[i]] = int(g)
        return actions


def _ci(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t)."""
    from scipy import stats

    mu = statistics.mean(values)
    if len(values) < 2:
        return mu, math.nan
    half = stats.t.ppf(0.975, len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))
    return mu, half


def evaluate(args: argparse.Namespace) -> None:
    import patrol_env
    from agents.evaluate import evaluate_baseline

    the_map, config = saved_config(args.evaluate)
    seeds = list(range(1000, 1000 + args.seeds))
    policy = RLlibPolicy(os.path.join(args.evaluate, "module"), stochastic=args.stochastic)
    env = patrol_env.make(the_map, config=config)
    rows = {policy.name: [patrol_env.rollout(env, policy, seed=s) for s in seeds]}
    for name in filter(None, args.baselines.split(",")):
        rows[name] = evaluate_baseline(name, the_map, config, seeds)
    print(
        f"{len(seeds)} seeds; obs_knowledge={config.env.observation.knowledge}; time-averaged idleness (s), "
        "mean +- 95 % CI"
    )
    for name, summaries in sorted(
        rows.items(), key=lambda kv: statistics.mean(s["time_avg_idleness"] for s in kv[1])
    ):
        mu, half = _ci([s["time_avg_idleness"] for s in summaries])
        print(f"{name:<10} {mu:8.2f} +- {half:.2f}")


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.evaluate:
        evaluate(args)
    else:
        train(args)


if __name__ == "__main__":
    main()
