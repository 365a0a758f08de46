"""MAPPO with TorchRL on the patrol env: a shared masked actor per robot, a centralised critic
reading the state.

    python examples/mappo_torchrl.py [--map office] [--robots 4] [--envs 16] [--minutes 3]
                                     [--obs flat|graph] [--backend native|pettingzoo] [--out DIR]

Two ways to give TorchRL the env:

``--backend native`` (default)
    :class:`patrol_env.integrations.torchrl.PatrolTorchRLEnv`: ``--envs`` episodes stepped
    together by the batched env (:func:`patrol_env.make_batch`), trained by
    :func:`agents.mappo.train_mappo` (the reusable trainer: the actor runs on the deciding
    robots only, one critic value per episode and step; ``python -m agents.mappo --help`` has
    all its options, e.g. the graph actor and a warm start).  The model is saved as
    ``OUT/model.zip`` + ``env_config.json``, which ``patrol-env evaluate OUT`` reads.
``--backend pettingzoo``
    TorchRL's ``PettingZooWrapper(..., use_mask=True, return_state=True)`` over one parallel
    env (:func:`patrol_env.make`), with only two info scalars kept (``time`` and
    ``time_avg_idleness``; the wrapper otherwise converts all ~40 to tensors every step).
    The same training, about an order of magnitude slower to collect (``docs/performance.md``).

The pettingzoo backend's loop (below) is TorchRL's own recipe; each robot's action is drawn from a ``MaskedCategorical`` over its ``action_mask`` (a robot
that is not deciding has the one-hot mask of its current goal, so its action is forced and its
log-probability is 0).  The actor (shared parameters) reads the robot's flat observation; the
critic reads the global ``state`` (every vertex's true idleness, every robot's position, goal
and beliefs) and gives one value per robot.  Loss: ``ClipPPOLoss`` with GAE, the standard
TorchRL multi-agent recipe (``torchrl/tutorials/multiagent_ppo.py`` in pytorch/rl).  One step
of the TorchRL env is one step of the parallel env (the next instant some robot decides), so
the discount is per event.  Three choices (docs/agents.md, "MAPPO with TorchRL"):

* **Only deciding robots train the actor.**  The loss is computed per (step, robot) entry
  (``reduction="none"``); advantages are normalised over the deciding entries and the clipped
  objective and the entropy bonus are averaged over them only.  The critic fits every entry of
  a robot that exists.
* **Differential rewards** (as the decision view's ``average_reward``): the reward of a step
  becomes r - rho * dt, rho the mean team reward per simulated second of the previous batches.
* **One value head per robot** on a shared critic body (the state already holds every robot).

Needs ``pip install 'patrol_env[marl]'`` (torch, torchrl, tensordict; in ``all``).  Shows a
progress bar (frames, frames/s, time-averaged idleness of the finished episodes; ``--quiet``:
none), writes one JSON line per batch to ``OUT/log.jsonl`` and, at the end, prints the
policy's summaries on the evaluation seeds (greedy and sampled) and writes them to
``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

#: the info scalars kept for TorchRL's PettingZooWrapper (the time for the differential reward,
#: and the metric)
KEPT_INFOS = ("time", "time_avg_idleness")


def lean_infos(par):
    """The parallel env with only :data:`KEPT_INFOS` in its infos (state() passes through)."""
    from pettingzoo.utils import BaseParallelWrapper

    class LeanInfos(BaseParallelWrapper):
        def _lean(self, infos):
            return {a: {k: float(infos[a][k]) for k in KEPT_INFOS} for a in infos}

        def reset(self, seed=None, options=None):
            obs, infos = self.env.reset(seed=seed, options=options)
            return obs, self._lean(infos)

        def step(self, actions):
            obs, rew, term, trunc, infos = self.env.step(actions)
            return obs, rew, term, trunc, self._lean(infos)

        @property
        def state_space(self):
            return self.env.state_space

    return LeanInfos(par)


class Keys:
    """Where each backend puts what the loop reads."""

    def __init__(self, backend: str) -> None:
        native = backend == "native"
        self.obs = ("robot", "observation") if native else ("robot", "observation", "observation")
        self.time = ("time",) if native else ("robot", "info", "time")
        self.tai = (
            ("episode", "time_avg_idleness") if native else ("robot", "info", "time_avg_idleness")
        )
        self.native = native


def build(
    map_name: str,
    robots: int,
    duration: float,
    hidden: int,
    backend: str = "native",
    envs: int = 16,
    **options,
):
    """(TorchRL env, parallel env for evaluation, actor, critic, keys)."""
    import torch
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import MaskedCategorical, ProbabilisticActor

    import patrol_env

    par = patrol_env.make(map_name, n_robots=robots, duration=duration, **options)
    keys = Keys(backend)
    if keys.native:
        from patrol_env.integrations.torchrl import PatrolTorchRLEnv

        env = PatrolTorchRLEnv(
            map_name,
            envs,
            n_robots=robots,
            duration=duration,
            episode_metrics=("time_avg_idleness",),
            **options,
        )
    else:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper

        env = PettingZooWrapper(
            lean_infos(par), use_mask=True, categorical_actions=True, return_state=True
        )
    obs_dim = par.observation_space("robot_0")["observation"].shape[0]
    n_act = par.action_space("robot_0").n
    state_dim = par.state_space.shape[0]

    actor_net = nn.Sequential(
        nn.Linear(obs_dim, hidden),
        nn.Tanh(),
        nn.Linear(hidden, hidden),
        nn.Tanh(),
        nn.Linear(hidden, n_act),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[keys.obs], out_keys=[("robot", "logits")]),
        in_keys={"logits": ("robot", "logits"), "mask": ("robot", "action_mask")},
        out_keys=[("robot", "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=("robot", "sample_log_prob"),
    )

    class Critic(nn.Module):
        """V(state) of each robot: a shared body, one output per robot."""

        def __init__(self) -> None:
            super().__init__()
            self.net = nn.Sequential(
                nn.Linear(state_dim, hidden),
                nn.Tanh(),
                nn.Linear(hidden, hidden),
                nn.Tanh(),
                nn.Linear(hidden, robots),
            )

        def forward(self, state: torch.Tensor) -> torch.Tensor:
            return self.net(state).unsqueeze(-1)

    critic = TensorDictModule(Critic(), in_keys=["state"], out_keys=[("robot", "state_value")])
    return env, par, actor, critic, keys


def policy_summary(par, actor_net, seeds, sample: bool = False):
    """Roll the actor out on the plain parallel env (the baselines' metrics): the most probable
    valid goal (greedy), or with ``sample`` a draw from the masked softmax (the policy as it
    was trained; numpy generator seeded by the episode seed)."""
    import numpy as np
    import torch

    out = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        obs, infos = par.reset(seed=seed)
        while par.agents:
            acts = dict(zip(infos.agents, infos.goals))
            for i in infos.deciding:
                a = infos.agents[i]
                mask = obs[a]["action_mask"].astype(bool)
                with torch.no_grad():
                    logits = actor_net(torch.as_tensor(obs[a]["observation"])).numpy()
                valid = np.flatnonzero(mask)
                if sample:
                    z = logits[valid].astype(np.float64)
                    p = np.exp(z - z.max())
                    acts[a] = int(rng.choice(valid, p=p / p.sum()))
                else:
                    acts[a] = int(valid[np.argmax(logits[mask])])
            obs, _, _, _, infos = par.step(acts)
        s = par.summary()
        out.append(
            {
                k: s[k]
                for k in (
                    "time_avg_idleness",
                    "avg_idleness",
                    "worst_idleness",
                    "longest_gap",
                    "vertices_not_revisited",
                    "f_score",
                )
            }
        )
    return out


def weighted_losses(loss, mb):
    """(clipped objective, entropy bonus, critic loss) of a minibatch: the first two averaged
    over the deciding robots' entries only (``("robot", "w_actor")``), the critic's over the
    robots that exist (``("robot", "w_critic")``)."""
    parts = loss(mb)
    w = mb.get(("robot", "w_actor")).reshape(-1)
    wc = mb.get(("robot", "w_critic")).reshape(-1)
    n_dec = w.sum().clamp(min=1.0)
    obj = (parts["loss_objective"].reshape(-1) * w).sum() / n_dec
    ent = (parts["loss_entropy"].reshape(-1) * w).sum() / n_dec
    crit = (parts["loss_critic"].reshape(-1) * wc).sum() / wc.sum().clamp(min=1.0)
    return obj, ent, crit


class BatchProgress:
    """A tqdm bar (stderr) over the budget in force, advanced once per batch: the larger of
    the wall-time and frame fractions, as ``patrol-env train``'s bar; the postfix shows the
    frames, frames/s and the finished episodes' time-averaged idleness.  Every batch's row
    also goes to ``OUT/log.jsonl``."""

    def __init__(self, minutes: float | None, max_frames: int | None, quiet: bool) -> None:
        from tqdm import tqdm

        self.seconds = minutes * 60.0 if minutes else None
        self.max_frames = max_frames
        self.bar = None
        if not quiet:
            self.bar = tqdm(
                total=100.0,
                desc="MAPPO",
                dynamic_ncols=True,
                bar_format="{l_bar}{bar}| [{elapsed}<{remaining}]{postfix}",
            )
        self.shown = 0.0

    def __call__(self, row: dict) -> None:
        if self.bar is None:
            return
        from agents.train import budget_fraction

        frac = budget_fraction(
            int(row["frames"]), int(self.max_frames or 0), float(row["seconds"]), self.seconds
        )
        self.bar.update(100.0 * frac - self.shown)
        self.shown = 100.0 * frac
        post = {"frames": f"{int(row['frames']):,}", "frames/s": f"{row['frames_per_s']:,.0f}"}
        if row.get("time_avg_idleness") is not None:
            post["time_avg_idleness"] = f"{row['time_avg_idleness']:.4g} s"
        self.bar.set_postfix(post)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def parser() -> argparse.ArgumentParser:
    from patrol_env.cliargs import Parser

    p = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--map", default="office", help="map name or .graph path")
    p.add_argument("--robots", type=int, default=4, help="team size")
    p.add_argument(
        "--backend",
        choices=("native", "pettingzoo"),
        default="native",
        help="native: the batched TorchRL env; pettingzoo: PettingZooWrapper over one parallel env",
    )
    p.add_argument("--envs", type=int, default=16, help="episodes stepped together (native)")
    p.add_argument(
        "--obs",
        choices=("flat", "graph"),
        default="flat",
        help="native: the actor's observation (flat MLP or the graph policy)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=3600.0,
        help="episode length (s): PatrolConfig's, the length evaluate and the studies use",
    )
    p.add_argument("--minutes", type=float, default=3.0, help="wall-time budget")
    p.add_argument("--max-frames", type=int, default=None, help="frame budget (optional)")
    p.add_argument("--frames", type=int, default=4096, help="env steps per batch")
    p.add_argument("--hidden", type=int, default=128, help="hidden width of the networks")
    p.add_argument("--lr", type=float, default=3e-4, help="learning rate")
    p.add_argument("--epochs", type=int, default=4, help="passes over each batch")
    p.add_argument("--minibatch", type=int, default=1024, help="env steps per gradient step")
    p.add_argument("--gamma", type=float, default=0.99, help="discount per env step (event)")
    p.add_argument(
        "--no-average-reward",
        dest="average_reward",
        action="store_false",
        help="plain rewards (default: differential, minus the running reward rate)",
    )
    p.add_argument(
        "--no-normalize-advantage",
        dest="normalize_advantage",
        action="store_false",
        help="raw advantages (default: normalised over the deciding entries)",
    )
    p.add_argument("--seed", type=int, default=0, help="training seed")
    p.add_argument(
        "--eval-seeds",
        default="3",
        help="seeds of the final evaluation: N (0..N-1), A-B or a comma list, as in patrol-env",
    )
    p.add_argument(
        "--out",
        default="runs/mappo",
        help="the model, its env config, the per-batch log (log.jsonl) and summary.json",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def train_native(args) -> dict:
    """The native backend: :func:`agents.mappo.train_mappo`, then the saved model's greedy
    summaries on the evaluation seeds (``agents.load_policy``, the baselines' metrics)."""
    import agents
    import patrol_env
    from agents import mappo

    cfg = mappo.MappoConfig(
        map=args.map,
        n_robots=args.robots,
        env_options={"duration": args.duration},
        obs=args.obs,
        num_envs=args.envs,
        steps=max(1, args.frames // args.envs),
        epochs=args.epochs,
        minibatch=args.minibatch,
        lr=args.lr,
        gamma=args.gamma,
        hidden=max(1, args.hidden // 4) if args.obs == "flat" else 32,
        seed=args.seed,
        minutes=args.minutes,
        max_frames=args.max_frames,
    )
    bar = BatchProgress(args.minutes, args.max_frames, getattr(args, "quiet", False))
    try:
        res = mappo.train_mappo(cfg, args.out, log=bar)
    finally:
        bar.close()
    mappo.save_model(cfg, res["actor"], args.out)
    policy = agents.load_policy("ppo", args.out, name="MAPPO")
    env = patrol_env.make(args.map, **mappo._env_options(cfg))
    keys = (
        "time_avg_idleness",
        "avg_idleness",
        "worst_idleness",
        "longest_gap",
        "vertices_not_revisited",
        "f_score",
    )
    greedy = []
    for seed in eval_seeds(args):
        s = patrol_env.rollout(env, policy, seed=seed)
        greedy.append({k: s[k] for k in keys})
    summary = {"greedy": greedy}
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2))
    return {
        "frames": res["frames"],
        "seconds": res["seconds"],
        "rows": res["rows"],
        "summary": summary,
    }


def train(args) -> dict:
    """Train as ``args`` say; returns {"frames", "seconds", "rows", "summary"}."""
    if args.backend == "native":
        return train_native(args)
    import torch
    from torchrl.collectors import Collector
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    env, par, actor, critic, keys = build(
        args.map, args.robots, args.duration, args.hidden, args.backend, args.envs
    )
    env.set_seed(args.seed)
    frames_per_batch = args.frames
    if keys.native:  # whole rollouts of every episode slot
        frames_per_batch = max(args.envs, frames_per_batch // args.envs * args.envs)
    collector = Collector(
        env,
        actor,
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        auto_register_policy_transforms=False,
    )
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=critic,
        entropy_coeff=0.01,
        normalize_advantage=False,
        reduction="none",
    )
    loss.set_keys(
        reward=("robot", "reward"),
        action=("robot", "action"),
        sample_log_prob=("robot", "sample_log_prob"),
        value=("robot", "state_value"),
        done=("robot", "done"),
        terminated=("robot", "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = (out / "log.jsonl").open("w")
    bar = BatchProgress(args.minutes, args.max_frames, getattr(args, "quiet", False))
    t0 = time.perf_counter()
    frames = 0
    rows = []
    rho, sum_r, sum_dt = 0.0, 0.0, 0.0  # reward rate per simulated second (previous batches)
    t_batch = time.perf_counter()
    for batch in collector:
        t_collected = time.perf_counter()
        if not keys.native:  # the team's done flags, expanded to every robot
            for key in ("done", "terminated"):
                flag = batch.get(("next", key))
                batch.set(
                    ("next", "robot", key),
                    flag.unsqueeze(-2).expand(*flag.shape[:-1], args.robots, 1),
                )
        raw = batch.get(("next", "robot", "reward"))
        team_r = raw[..., 0, 0]  # the same team reward for every robot
        t_next, t_now = batch.get(("next", *keys.time)), batch.get(keys.time)
        dt = (t_next - t_now)[..., 0]  # native: (B, T, 1) at the root; PettingZoo: (T, robots)
        done = batch.get(("next", "done")).squeeze(-1)
        if args.average_reward:
            batch.set(("next", "robot", "reward"), raw - rho * dt[..., None, None])
            sum_r, sum_dt = sum_r + float(team_r.sum()), sum_dt + float(dt.sum())
            rho = sum_r / sum_dt if sum_dt > 0 else 0.0
        with torch.no_grad():
            loss.value_estimator(
                batch,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        if keys.native:
            deciding = batch.get(("robot", "deciding"))[..., 0]
            exists = batch.get(("robot", "robot_mask"))[..., 0]
        else:  # a deciding robot chooses among at least two goals
            deciding = batch.get(("robot", "action_mask")).sum(-1) > 1
            exists = torch.ones_like(deciding)
        adv_key = loss.tensor_keys.advantage
        adv = batch.get(adv_key)
        sel = adv[deciding]
        if args.normalize_advantage and sel.numel() > 1:
            batch.set(adv_key, (adv - sel.mean()) / (sel.std() + 1e-8))
        batch.set(("robot", "w_actor"), deciding.unsqueeze(-1).float())
        batch.set(("robot", "w_critic"), exists.unsqueeze(-1).float())
        flat = batch.reshape(-1)
        for _ in range(args.epochs):
            for idx in torch.randperm(flat.numel()).split(args.minibatch):
                obj, ent, crit = weighted_losses(loss, flat[idx])
                total = obj + ent + crit
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
        frames += batch.numel()
        tai = batch.get(("next", *keys.tai))
        tai = tai[..., 0][done]
        seconds = time.perf_counter() - t0
        row = {
            "frames": frames,
            "seconds": round(seconds, 2),
            "frames_per_s": round(frames / seconds, 1),
            "reward_per_step": float(team_r.mean()),
            "reward_rate": rho,
            "decisions": int(deciding.sum()),
            "collect_s": round(t_collected - t_batch, 2),
            "update_s": round(time.perf_counter() - t_collected, 2),
            "episodes": int(done.sum()),
            "time_avg_idleness": float(tai.mean()) if tai.numel() else None,
        }
        rows.append(row)
        bar(row)
        log.write(json.dumps(row) + "\n")
        if seconds > args.minutes * 60.0 or (args.max_frames and frames >= args.max_frames):
            break
        t_batch = time.perf_counter()
    collector.shutdown()
    bar.close()
    log.close()
    actor_net = actor.module[0].module
    summary = {
        "greedy": policy_summary(par, actor_net, eval_seeds(args)),
        "sampled": policy_summary(par, actor_net, eval_seeds(args), sample=True),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return {
        "frames": frames,
        "seconds": rows[-1]["seconds"] if rows else 0.0,
        "rows": rows,
        "summary": summary,
        "loss": loss,
        "batch": batch,
    }


def eval_seeds(args) -> tuple[int, ...]:
    """``--eval-seeds`` as seeds (:func:`patrol_env.cliargs.parse_seeds`)."""
    from patrol_env.cliargs import parse_seeds

    seeds = args.eval_seeds
    if isinstance(seeds, (list, tuple)):
        return tuple(int(s) for s in seeds)
    return parse_seeds(seeds, "--eval-seeds")


def summary_lines(result: dict) -> list[str]:
    """Readable lines of a training result: frames and time, then per mode (greedy, sampled)
    and seed the evaluation metrics."""
    lines = [f"trained {int(result['frames']):,} frames in {float(result['seconds']):.1f} s"]
    for mode, rows in result["summary"].items():
        for k, s in enumerate(rows):
            parts = [
                f"{key} {v:.4g}" if isinstance(v, float) else f"{key} {v}"
                for key, v in s.items()
                if key != "seed"
            ]
            lines.append(f"{mode:<8} seed {s.get('seed', k)}: " + ", ".join(parts))
    return lines


def main() -> None:
    args = parser().parse_args()
    result = train(args)
    for line in summary_lines(result):
        print(line)
    print(f"log: {Path(args.out) / 'log.jsonl'}; summaries: {Path(args.out) / 'summary.json'}")


if __name__ == "__main__":
    main()
