"""MAPPO on the parallel env with TorchRL: a shared masked actor per robot, a centralised critic
reading ``env.state()``.

    python examples/mappo_torchrl.py [--map office] [--robots 4] [--minutes 3] [--out DIR]

TorchRL's ``PettingZooWrapper(..., use_mask=True, return_state=True)`` turns the parallel env
into a TensorDict env: the robots form one group ``"robot"``; each robot's action is drawn from
a ``MaskedCategorical`` over its ``action_mask`` (a robot that is not deciding has the one-hot
mask of its current goal, so its action is forced and its log-probability is 0).  The actor
(shared parameters) reads the robot's flat observation; the critic reads the global ``state``
(every vertex's true idleness, every robot's position, goal and beliefs) and predicts one value
per robot.  Loss: ``ClipPPOLoss`` with GAE, the standard TorchRL multi-agent recipe
(``torchrl/tutorials/multiagent_ppo.py`` in pytorch/rl).  One step of the TorchRL env is one
step of the parallel env (the next instant some robot decides), so the discount is per event.

Three choices make it learn (docs/agents.md, Multi-agent training on the parallel env; their
effect on ring: docs/results/mappo-ring.md):

* **Only deciding robots train the actor.**  At most steps most robots are travelling; their
  one-hot mask forces the action (log-probability 0, no gradient), but a loss averaged over
  every (step, robot) entry divides the actor's gradient by the number of entries and lets the
  forced entries dominate the advantage normalisation.  The loss is computed per entry
  (``reduction="none"``); advantages are normalised over the deciding entries (a robot with at
  least two valid goals) and the clipped objective and the entropy bonus are averaged over
  them only.  The critic still fits every entry.
* **Differential rewards** (as the decision view's ``average_reward``): the reward of a step
  becomes r - rho * dt, rho the mean team reward per simulated second of the previous batches.
  The discount is per event, and without this a step that ends sooner (a short move) looks
  cheaper.
* **Lean infos.**  ``LeanInfos`` keeps two of the env's ~40 info scalars per robot (``time``
  and ``time_avg_idleness``), which the wrapper otherwise converts to tensors every step.

Needs ``pip install 'patrol_env[marl]'`` (torch, torchrl, tensordict).  Prints one line per
batch (frames, mean reward per step, time-averaged idleness of the finished episodes) and, at
the end, the policy's summaries on the evaluation seeds (greedy and sampled).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

#: the info scalars kept for TorchRL (the time for the differential reward, and the metric)
KEPT_INFOS = ("time", "time_avg_idleness")


def lean_infos(par):
    """The parallel env with only :data:`KEPT_INFOS` in its infos (state() passes through)."""
    from pettingzoo.utils import BaseParallelWrapper

    class LeanInfos(BaseParallelWrapper):
        def _lean(self, infos):
            return {a: {k: float(i[k]) for k in KEPT_INFOS} for a, i in infos.items()}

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


def build(map_name: str, robots: int, duration: float, hidden: int):
    import torch
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.modules import MaskedCategorical, ProbabilisticActor

    import patrol_env

    par = patrol_env.make(map_name, n_robots=robots, duration=duration)
    env = PettingZooWrapper(lean_infos(par), use_mask=True, categorical_actions=True,
                            return_state=True)
    obs_dim = par.observation_space("robot_0")["observation"].shape[0]
    n_act = par.action_space("robot_0").n
    state_dim = par.state_space.shape[0]

    actor_net = nn.Sequential(nn.Linear(obs_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden),
                              nn.Tanh(), nn.Linear(hidden, n_act))
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[("robot", "observation", "observation")],
                         out_keys=[("robot", "logits")]),
        in_keys={"logits": ("robot", "logits"), "mask": ("robot", "action_mask")},
        out_keys=[("robot", "action")], distribution_class=MaskedCategorical,
        return_log_prob=True, log_prob_key=("robot", "sample_log_prob"))

    class Critic(nn.Module):
        """V(state) for each robot: the state plus the robot's one-hot id."""

        def __init__(self) -> None:
            super().__init__()
            self.net = nn.Sequential(nn.Linear(state_dim + robots, hidden), nn.Tanh(),
                                     nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 1))
            self.register_buffer("eye", torch.eye(robots))

        def forward(self, state: torch.Tensor) -> torch.Tensor:
            s = state.unsqueeze(-2).expand(*state.shape[:-1], robots, state.shape[-1])
            ids = self.eye.expand(*state.shape[:-1], robots, robots)
            return self.net(torch.cat([s, ids], dim=-1))

    critic = TensorDictModule(Critic(), in_keys=["state"], out_keys=[("robot", "state_value")])
    return env, par, actor, critic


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
            acts = {}
            for a in par.agents:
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
        out.append({k: s[k] for k in ("time_avg_idleness", "avg_idleness", "worst_idleness",
                                      "longest_gap", "vertices_not_revisited", "f_score")})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--map", default="office")
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--duration", type=float, default=1200.0, help="episode length (s)")
    p.add_argument("--minutes", type=float, default=3.0, help="wall-time budget")
    p.add_argument("--frames", type=int, default=2000, help="env steps per batch")
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--epochs", type=int, default=4, help="passes over each batch")
    p.add_argument("--minibatch", type=int, default=500, help="env steps per gradient step")
    p.add_argument("--gamma", type=float, default=0.99, help="discount per env step (event)")
    p.add_argument("--no-average-reward", dest="average_reward", action="store_false",
                   help="plain rewards (default: differential, minus the running reward rate)")
    p.add_argument("--no-normalize-advantage", dest="normalize_advantage",
                   action="store_false", help="raw advantages (default: normalised over the "
                                              "deciding entries)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--out", default="runs/mappo", help="log (JSON lines) and final summary")
    args = p.parse_args()

    import torch
    from torchrl.collectors import Collector
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    env, par, actor, critic = build(args.map, args.robots, args.duration, args.hidden)
    env.set_seed(args.seed)
    collector = Collector(env, actor, frames_per_batch=args.frames, total_frames=-1,
                          auto_register_policy_transforms=False)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, entropy_coeff=0.01,
                       normalize_advantage=False, reduction="none")
    loss.set_keys(reward=("robot", "reward"), action=("robot", "action"),
                  sample_log_prob=("robot", "sample_log_prob"), value=("robot", "state_value"),
                  done=("robot", "done"), terminated=("robot", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = (out / "log.jsonl").open("w")
    t0 = time.perf_counter()
    frames = 0
    rho, sum_r, sum_dt = 0.0, 0.0, 0.0  # reward rate per simulated second (previous batches)
    t_batch = time.perf_counter()
    for batch in collector:
        t_collected = time.perf_counter()
        # the team's done/terminated flags, expanded to every robot (as the reward is)
        for key in ("done", "terminated"):
            flag = batch.get(("next", key))
            batch.set(("next", "robot", key),
                      flag.unsqueeze(-2).expand(*flag.shape[:-1], args.robots, 1))
        raw = batch.get(("next", "robot", "reward"))
        team_r = raw[..., 0, 0]  # the same team reward for every robot
        dt = (batch.get(("next", "robot", "info", "time"))
              - batch.get(("robot", "info", "time")))[..., 0]
        if args.average_reward:
            batch.set(("next", "robot", "reward"), raw - rho * dt[..., None, None])
            sum_r, sum_dt = sum_r + float(team_r.sum()), sum_dt + float(dt.sum())
            rho = sum_r / sum_dt if sum_dt > 0 else 0.0
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        # deciding entries: a robot choosing among at least two goals
        deciding = batch.get(("robot", "action_mask")).sum(-1) > 1  # (T, robots)
        adv_key = loss.tensor_keys.advantage
        adv = batch.get(adv_key)
        sel = adv[deciding]
        if args.normalize_advantage and sel.numel() > 1:
            batch.set(adv_key, (adv - sel.mean()) / (sel.std() + 1e-8))
        batch.set(("robot", "deciding"), deciding.unsqueeze(-1).float())
        flat = batch.reshape(-1)
        for _ in range(args.epochs):
            for idx in torch.randperm(flat.numel()).split(args.minibatch):
                mb = flat[idx]
                parts = loss(mb)
                w = mb.get(("robot", "deciding")).reshape(-1)
                n_dec = w.sum().clamp(min=1.0)
                obj = (parts["loss_objective"].reshape(-1) * w).sum() / n_dec
                ent = (parts["loss_entropy"].reshape(-1) * w).sum() / n_dec
                total = obj + ent + parts["loss_critic"].mean()
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
        frames += batch.numel()
        done = batch.get(("next", "done")).squeeze(-1)
        tai = batch.get(("next", "robot", "info", "time_avg_idleness"))[..., 0][done]
        row = {"frames": frames, "seconds": round(time.perf_counter() - t0, 1),
               "reward_per_step": float(team_r.mean()), "reward_rate": rho,
               "decisions": int(deciding.sum()),
               "collect_s": round(t_collected - t_batch, 1),
               "update_s": round(time.perf_counter() - t_collected, 1),
               "episodes": int(done.sum()),
               "time_avg_idleness": float(tai.mean()) if tai.numel() else None}
        print(json.dumps(row), flush=True)
        log.write(json.dumps(row) + "\n")
        if time.perf_counter() - t0 > args.minutes * 60.0:
            break
        t_batch = time.perf_counter()
    collector.shutdown()
    log.close()
    actor_net = actor.module[0].module
    summary = {"greedy": policy_summary(par, actor_net, args.eval_seeds),
               "sampled": policy_summary(par, actor_net, args.eval_seeds, sample=True)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    for mode, rows in summary.items():
        for s in rows:
            print(mode, json.dumps(s))


if __name__ == "__main__":
    main()
