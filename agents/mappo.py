"""MAPPO on the batched TorchRL env: a shared actor for every robot, a centralised critic on the
state, only the deciding robots' choices in the policy loss.

    from agents.mappo import MappoConfig, train_mappo
    cfg = MappoConfig(map="office", n_robots=4, obs="graph", minutes=5)
    result = train_mappo(cfg, "runs/mappo_office")
    policy = agents.load_policy("ppo", "runs/mappo_office")      # baselines protocol

Needs the ``marl`` extra (torch, torchrl, tensordict) and, to save the model in the format
``agents.load_policy`` / ``patrol-env evaluate`` read, sb3-contrib (the ``rl`` extra).

Collection steps :class:`patrol_env.integrations.torchrl.PatrolTorchRLEnv` (``num_envs``
episodes at once, ``step_and_maybe_reset`` as TorchRL's collectors do).  At each step the actor
runs on the deciding robots' observations only (a robot that is not deciding keeps its goal:
its mask is the one-hot of that goal); their observation, mask, action and log-probability are
stored, and for every episode the state, the team reward and the step's simulated seconds.
The update (docs/agents.md, "MAPPO on the batched TorchRL env"):

* **critic**: one value ``V(state)`` per episode and step (the team reward is the same for
  every robot), an MLP on ``state``; GAE per env step (one step = the next instant some robot
  decides), finished episodes not bootstrapped;
* **differential rewards**: the team reward of a step becomes ``(r - rho * dt) * reward_scale``,
  ``rho`` the reward per simulated second (the first batch's, then an average with weight 1/2
  per batch), so a step's expected reward does not scale with its duration;
* **actor**: the clipped PPO objective and an entropy bonus averaged over the deciding
  entries only, each with the advantage of its step (normalised over those entries); masked
  goals get probability 0 (logits filled with a large negative number);
* ``critic_warmup`` first batches update the critic only (useful with ``init_model``);
* ``reward_interval_weight`` w > 0 adds :class:`agents.mappo_reward.IntervalBonus` to the team
  reward before the differential step: the first-order change of ``-w * T / s^2`` times the
  average idleness, paid per visit that closes a revisit interval (the env's idleness reward
  sums to ``-T / s^2`` times the time-averaged idleness).
  It replaces the env's own ``reward_interval_weight`` term: a config that sets both is
  refused (the average-idleness term would be paid twice);
* the env's other reward terms come from ``env_options``, e.g. ``reward_f_weight`` (the pooled
  F-score change, ``--reward-f-weight``), paid by the env at every step.

``maps`` / ``variants`` train one actor across maps and fault conditions: one batched env per
(map entry, variant), one batch from each in a fixed rotation, one critic per map entry
(:mod:`agents.mappo_envs`).

Actors: ``obs="graph"``: :class:`agents.graph_policy.GraphExtractor`'s goal scores (the
decision view's graph policy; ``init_model`` loads a saved graph model's weights);
``obs="flat"``: an MLP (two tanh layers) on the flat observation.  :func:`save_model` writes
the actor into a MaskablePPO ``model.zip`` (its value head untrained: it is not used to act)
with ``env_config.json``, so ``agents.load_policy``, ``patrol-env evaluate`` and the study
runner treat a MAPPO model like a decision-view one.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

OBS_MODES = ("graph", "flat")
#: team metrics reported by the env when an episode ends (logged per batch)
EPISODE_METRICS = ("time_avg_idleness", "avg_idleness", "worst_idleness")
_NEG = -1e9  # logit of a masked goal


@dataclasses.dataclass(frozen=True)
class MappoConfig:
    """Everything a MAPPO run depends on (saved as ``mappo`` in ``env_config.json``).

    ``env_options`` are :class:`patrol_env.config.PatrolConfig` fields (``fidelity``,
    ``start_vertices``, ``anomalies``, ``duration``, ...); ``obs`` sets ``obs_mode`` (graph:
    padded to ``max_vertices``, default the map's size).  Budget: ``minutes`` of wall time and/or
    ``max_frames`` env frames (episode steps, ``num_envs`` per batched step).
    """

    map: str = "office"
    n_robots: int = 4
    env_options: dict = dataclasses.field(default_factory=dict)
    obs: str = "graph"
    max_vertices: int | None = None
    num_envs: int = 16
    steps: int = 128  # batched steps per batch (frames per batch = steps * num_envs)
    epochs: int = 4
    minibatch: int = 512  # deciding entries per gradient step
    lr: float = 3e-4
    critic_lr: float = 1e-3
    gamma: float = 0.99  # per env step (event)
    lam: float = 0.95
    clip: float = 0.2
    ent_coef: float = 0.01
    max_grad_norm: float = 1.0
    reward_scale: float = 100.0
    hidden: int = 32  # graph actor width (flat actor: 4x)
    rounds: int = 3
    critic_hidden: int = 256
    critic_warmup: int = 0
    reward_interval_weight: float = 0.0  # agents.mappo_reward.IntervalBonus (0: off)
    init_model: str | None = None
    seed: int = 0
    minutes: float | None = 5.0
    max_frames: int | None = None
    checkpoint_minutes: float | None = None
    #: train across maps and fault conditions (agents.mappo_envs): map entries and
    #: PatrolConfig overrides; None: ``map`` alone, fault-free
    maps: tuple | None = None
    variants: tuple | None = None

    def __post_init__(self) -> None:
        if self.obs not in OBS_MODES:
            raise ValueError(f"obs={self.obs!r}; known: {', '.join(OBS_MODES)}")
        for name in (
            "num_envs",
            "steps",
            "epochs",
            "minibatch",
            "n_robots",
            "hidden",
            "rounds",
            "critic_hidden",
        ):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1 (got {getattr(self, name)!r})")
        for name in ("lr", "critic_lr", "clip", "reward_scale"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)!r})")
        w = self.reward_interval_weight
        if not (isinstance(w, (int, float)) and np.isfinite(w) and w >= 0):
            raise ValueError(f"reward_interval_weight must be a finite number >= 0 (got {w!r})")
        if not (0 <= self.gamma <= 1 and 0 <= self.lam <= 1):
            raise ValueError(f"gamma and lam must be in [0, 1] (got {self.gamma}, {self.lam})")
        if self.minutes is None and self.max_frames is None:
            raise ValueError("give a budget: minutes and/or max_frames")
        if self.init_model is not None and self.obs != "graph":
            raise ValueError("init_model loads a graph model: needs obs='graph'")
        from agents import mappo_envs

        if self.maps is not None:
            object.__setattr__(self, "maps", mappo_envs.normalise_maps(self.maps))
            if self.obs != "graph":
                raise ValueError(
                    "MappoConfig.maps: several maps need the graph actor (obs='graph')"
                )
            mappo_envs.primary_entry(self)
            if self.max_vertices is not None:
                from patrol_env.maps import resolve_map

                for k, e in enumerate(self.maps):
                    if resolve_map(e["map"]).n_vertices > self.max_vertices:
                        raise ValueError(
                            f"MappoConfig.maps[{k}].map: {e['map']!r} has more vertices than "
                            f"max_vertices={self.max_vertices}"
                        )
        if self.variants is not None:
            object.__setattr__(self, "variants", mappo_envs.normalise_variants(self.variants))
        if self.maps is not None or self.variants is not None:
            mappo_envs.check_envs(self)
        if w > 0:
            mappo_envs.check_one_interval_term(self)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# ---- networks -------------------------------------------------------------------------------
def _nets(cfg: MappoConfig, obs_space, state_dim: int, n_act: int):
    import torch
    from torch import nn

    class GraphActor(nn.Module):
        """The graph policy's goal scores (``GraphExtractor``'s first V outputs)."""

        def __init__(self) -> None:
            super().__init__()
            from agents.graph_policy import GraphExtractor

            self.ext = GraphExtractor(obs_space, hidden=cfg.hidden, rounds=cfg.rounds)

        def forward(self, obs: dict) -> torch.Tensor:
            return self.ext.logits(obs)

        def masked_logits(self, obs: dict, mask: torch.Tensor) -> torch.Tensor:
            """The logits of the allowed goals, :data:`_NEG` elsewhere (only those scored)."""
            return self.ext.logits(obs, mask, fill=_NEG)

    if cfg.obs == "graph":
        actor = GraphActor()
    else:
        d, h = obs_space.shape[0], 4 * cfg.hidden
        actor = nn.Sequential(
            nn.Linear(d, h), nn.Tanh(), nn.Linear(h, h), nn.Tanh(), nn.Linear(h, n_act)
        )
    return actor, _critic(cfg, state_dim)


def _critic(cfg: MappoConfig, state_dim: int):
    """The centralised critic: an MLP (two tanh layers) on the state."""
    import torch
    from torch import nn

    class Critic(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            h = cfg.critic_hidden
            self.net = nn.Sequential(
                nn.Linear(state_dim, h), nn.Tanh(), nn.Linear(h, h), nn.Tanh(), nn.Linear(h, 1)
            )

        def forward(self, state: torch.Tensor) -> torch.Tensor:
            return self.net(state).squeeze(-1)

    return Critic()


def _env_options(cfg: MappoConfig, train_env=None) -> dict[str, Any]:
    """The env options of ``train_env`` (an :class:`agents.mappo_envs.TrainEnv`; default the
    env the model is saved with: ``cfg.map``, fault-free)."""
    from agents.mappo_envs import primary_entry

    if train_env is None:
        the_map, n, env_opts = cfg.map, cfg.n_robots, cfg.env_options
        if cfg.maps is not None:
            env_opts = {**env_opts, **primary_entry(cfg)["env_options"]}
    else:
        the_map, n, env_opts = train_env.map, train_env.n_robots, train_env.options
    opts = {"n_robots": n, **env_opts, "obs_mode": cfg.obs}
    if cfg.obs == "graph":
        if cfg.max_vertices is None:
            from patrol_env.maps import resolve_map

            opts["max_vertices"] = int(resolve_map(the_map).n_vertices)
        else:
            opts["max_vertices"] = int(cfg.max_vertices)
    return opts


def load_graph_weights(actor, path: str | Path) -> None:
    """Load the features-extractor weights of a saved graph model (``model.zip`` or its
    directory) into a graph actor."""
    import torch

    from agents.policy import model_paths

    zip_path, _ = model_paths(path)
    import zipfile

    with zipfile.ZipFile(zip_path) as z, z.open("policy.pth") as f:
        state = torch.load(f, map_location="cpu", weights_only=True)
    pre = "features_extractor."
    actor.ext.load_state_dict({k[len(pre) :]: v for k, v in state.items() if k.startswith(pre)})


# ---- the rollout buffer ---------------------------------------------------------------------
def _select(obs, b, i, graph: bool):
    """The observations of robots (b, i) (copies)."""
    if graph:
        return {k: obs.get(k)[b, i] for k in ("nodes", "edges", "node_mask", "time")}
    return obs[b, i]


def _cat_obs(parts: list, graph: bool):
    """The observations of a batch's deciding entries, concatenated; graph edges that are one
    graph for every entry (one map) are that graph expanded (a view, no copy per entry)."""
    import torch

    if not graph:
        return torch.cat(parts)
    out = {k: torch.cat([p[k] for p in parts]) for k in parts[0] if k != "edges"}
    first = parts[0]["edges"][:1]
    if all(torch.equal(p["edges"], first.expand_as(p["edges"])) for p in parts):
        out["edges"] = first.expand(sum(len(p["edges"]) for p in parts), *first.shape[1:])
    else:
        out["edges"] = torch.cat([p["edges"] for p in parts])
    return out


def _index_obs(obs, idx, graph: bool):
    """Entries ``idx`` (an index tensor) of :func:`_cat_obs`'s observations (an expanded
    graph stays expanded)."""
    if graph:
        return {
            k: v[idx] if v.stride(0) else v[:1].expand(len(idx), *v.shape[1:])
            for k, v in obs.items()
        }
    return obs[idx]


def _masked_logits(actor, obs, mask):
    import torch

    if isinstance(obs, dict):
        obs = {**obs, "node_mask": obs["node_mask"].float()}
        if hasattr(actor, "masked_logits"):
            return actor.masked_logits(obs, mask)
    return torch.where(mask, actor(obs), torch.full_like(mask, _NEG, dtype=torch.float32))


def _sample(logits):
    """(a goal per row drawn from ``softmax(logits)``, its log-probability): the draws and
    values of ``torch.distributions.Categorical(logits=logits)``'s ``sample`` and
    ``log_prob`` (the same generator calls), without its per-call argument checks."""
    import torch

    logp_all = logits - logits.logsumexp(dim=-1, keepdim=True)
    a = torch.multinomial(torch.softmax(logp_all, dim=-1), 1, True)
    return a[:, 0], logp_all.gather(-1, a)[:, 0]


def gae(rewards, values, last_value, dones, gamma: float, lam: float):
    """Advantages and returns, (T, B) tensors; ``dones[t]`` ends the episode after step t
    (no bootstrap through it)."""
    import torch

    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(last_value)
    for t in reversed(range(T)):
        nxt = last_value if t == T - 1 else values[t + 1]
        keep = 1.0 - dones[t].float()
        delta = rewards[t] + gamma * nxt * keep - values[t]
        last = delta + gamma * lam * keep * last
        adv[t] = last
    return adv, adv + values


# ---- training -------------------------------------------------------------------------------
def make_env(cfg: MappoConfig, train_env=None):
    """The TorchRL env ``cfg`` trains on (``train_env``: one of
    :func:`agents.mappo_envs.train_envs`; default ``cfg.map``)."""
    from patrol_env.integrations.torchrl import PatrolTorchRLEnv

    the_map = cfg.map if train_env is None else train_env.map
    return PatrolTorchRLEnv(
        the_map, cfg.num_envs, episode_metrics=EPISODE_METRICS, **_env_options(cfg, train_env)
    )


def build_nets(cfg: MappoConfig, env):
    """(actor, critic) for ``env`` (a :func:`make_env` env); ``cfg.init_model`` loaded."""
    from gymnasium import spaces

    space = env.batch.single_observation_space["observation"]  # (N, ...) per episode
    if cfg.obs == "graph":
        space = spaces.Dict(
            {
                k: spaces.Box(-np.inf, np.inf, s.shape[1:], np.float32)
                for k, s in space.spaces.items()
            }
        )
    else:
        space = spaces.Box(-np.inf, np.inf, space.shape[1:], np.float32)
    actor, critic = _nets(cfg, space, env.batch.state_size, env.batch.V)
    if cfg.init_model is not None:
        load_graph_weights(actor, cfg.init_model)
    return actor, critic


def train_mappo(
    cfg: MappoConfig,
    out_dir: str | Path,
    log: Callable[[dict], None] | None = None,
    actor=None,
    critic=None,
) -> dict[str, Any]:
    """Train as ``cfg`` says (``actor`` / ``critic``: networks to continue, default new ones
    from :func:`build_nets`; across maps or variants (``cfg.maps`` / ``cfg.variants``,
    :mod:`agents.mappo_envs`) ``critic`` is an ``nn.ModuleList``, one critic per map entry,
    each reading the state and the variant's one-hot when there are several); write ``mappo_config.json``, ``log.jsonl`` and ``mappo.pt`` (both
    networks' weights) in ``out_dir`` and return ``{"frames", "seconds", "rows", "actor",
    "critic", "last_batch"}``; ``last_batch`` holds the final batch's actor entries
    (``mask``, ``action``, ``logp``, ``step``, ``env``, ``robot``) and ``deciding`` (T, B, N),
    the robots that were deciding at each step."""
    import torch

    from patrol_env.integrations.torchrl import GROUP

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)
    graph = cfg.obs == "graph"
    from agents.mappo_envs import rotation, train_envs

    tes, cycle = train_envs(cfg), rotation(cfg)
    envs = [make_env(cfg, te) for te in tes]
    env = envs[0]
    B = cfg.num_envs
    n_var = 1 if cfg.variants is None else len(cfg.variants)
    several = len(tes) > 1
    if actor is None or critic is None:
        a0, c0 = build_nets(cfg, env)
        actor = a0 if actor is None else actor
        if critic is None and several:  # one per map entry, state (+ variant one-hot)
            first = {te.m: k for k, te in reversed(list(enumerate(tes)))}
            dims = [envs[first[m]].batch.state_size for m in sorted(first)]
            critic = torch.nn.ModuleList(
                [_critic(cfg, d + (n_var if n_var > 1 else 0)) for d in dims]
            )
        critic = c0 if critic is None else critic
    optim = torch.optim.Adam(
        [
            {"params": actor.parameters(), "lr": cfg.lr},
            {"params": critic.parameters(), "lr": cfg.critic_lr},
        ]
    )
    critics = critic
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mappo_config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    logf = (out / "log.jsonl").open("w")
    tds, bonuses = [], []
    for k, e in enumerate(envs):  # each env its episodes, reward rate and reference
        e.set_seed(cfg.seed + k)
        tds.append(e.reset())
        bonus = None
        if cfg.reward_interval_weight > 0:
            from agents.mappo_reward import IntervalBonus

            bonus = IntervalBonus(e.batch, cfg.reward_interval_weight)
        bonuses.append(bonus)
    rhos: list = [None] * len(envs)
    frames, batch_no, rows = 0, 0, []
    t0 = time.perf_counter()
    next_ckpt = cfg.checkpoint_minutes
    while True:
        tb = time.perf_counter()
        slot = cycle[batch_no % len(cycle)]
        env, td, bonus, rho = envs[slot], tds[slot], bonuses[slot], rhos[slot]
        critic = critics[tes[slot].m] if several else critics
        hot = None
        if several and n_var > 1:
            hot = torch.nn.functional.one_hot(torch.tensor(tes[slot].v), n_var).float()

        def critic_input(state, hot=hot):
            return state if hot is None else torch.cat([state, hot.expand(len(state), -1)], -1)

        # ---- collect ----
        obs_parts, mask_parts, act_parts, logp_parts, where_parts = [], [], [], [], []
        robot_parts, dec_steps = [], []
        states, rewards, dts, dones = [], [], [], []
        finished = {k: [] for k in EPISODE_METRICS}
        with torch.no_grad():
            for t in range(cfg.steps):
                r = td.get(GROUP)
                mask = r.get("action_mask")
                dec = (r.get("deciding") & r.get("robot_mask"))[..., 0]
                action = mask.to(torch.uint8).argmax(-1)  # the forced goal (one-hot mask)
                b, i = dec.nonzero(as_tuple=True)
                dec_steps.append(dec)
                if b.numel():
                    o = _select(r.get("observation"), b, i, graph)
                    m = mask[b, i]
                    a, logp = _sample(_masked_logits(actor, o, m))
                    action[b, i] = a
                    obs_parts.append(o)
                    mask_parts.append(m)
                    act_parts.append(a)
                    logp_parts.append(logp)
                    where_parts.append(t * B + b)
                    robot_parts.append(i)
                states.append(critic_input(td.get("state")))
                r.set("action", action)
                step, td = env.step_and_maybe_reset(td)
                nxt = step.get("next")
                done = nxt.get("done")[:, 0]
                rew_t = nxt.get((GROUP, "reward"))[:, 0, 0].double()
                if bonus is not None:
                    rew_t = rew_t + torch.from_numpy(bonus.step(done.numpy()))
                rewards.append(rew_t)
                dts.append(nxt.get("elapsed")[:, 0])
                dones.append(done)
                if done.any():
                    for k in EPISODE_METRICS:
                        finished[k].extend(nxt.get(("episode", k))[done, 0].tolist())
        if bonus is not None:
            bonus.end_batch()
        t_collected = time.perf_counter()
        frames += cfg.steps * B
        # ---- advantages ----
        states_t = torch.stack(states)  # (T, B, S)
        rew = torch.stack(rewards).double()  # (T, B)
        dt = torch.stack(dts).double()
        done_t = torch.stack(dones)
        rate = float(rew.sum() / dt.sum().clamp(min=1e-9))
        rho = rate if rho is None else 0.5 * rho + 0.5 * rate
        tds[slot], rhos[slot] = td, rho
        r_diff = ((rew - rho * dt) * cfg.reward_scale).float()
        with torch.no_grad():
            values = critic(states_t)
            last_value = critic(critic_input(td.get("state")))
        adv, ret = gae(r_diff, values, last_value, done_t, cfg.gamma, cfg.lam)
        obs_a = _cat_obs(obs_parts, graph) if obs_parts else None
        n_dec = int(sum(len(a) for a in act_parts))
        actor_on = batch_no >= cfg.critic_warmup and n_dec > 0
        stats = {"loss_actor": 0.0, "loss_critic": 0.0, "entropy": 0.0, "clip_frac": 0.0}
        n_updates = 0
        if n_dec:
            mask_a, act_a = torch.cat(mask_parts), torch.cat(act_parts)
            logp_old, where = torch.cat(logp_parts), torch.cat(where_parts)
            adv_a = adv.reshape(-1)[where]
            adv_a = (adv_a - adv_a.mean()) / (adv_a.std() + 1e-8) if n_dec > 1 else adv_a
        flat_states, flat_ret = states_t.reshape(-1, states_t.shape[-1]), ret.reshape(-1)
        n_c = flat_ret.numel()
        n_mb = max(1, (n_dec or n_c) // cfg.minibatch)
        for _ in range(cfg.epochs):
            perm_c = torch.randperm(n_c).chunk(n_mb)
            perm_a = torch.randperm(n_dec).chunk(n_mb) if n_dec else [None] * n_mb
            for ia, ic in zip(perm_a, perm_c):
                v = critic(flat_states[ic])
                loss_c = ((v - flat_ret[ic]) ** 2).mean()
                loss = loss_c
                if actor_on and ia is not None:
                    logits = _masked_logits(actor, _index_obs(obs_a, ia, graph), mask_a[ia])
                    logp_all = torch.log_softmax(logits, -1)
                    logp = logp_all.gather(-1, act_a[ia, None])[:, 0]
                    ratio = torch.exp(logp - logp_old[ia])
                    adv_b = adv_a[ia]
                    obj = torch.min(
                        ratio * adv_b, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv_b
                    ).mean()
                    ent = -(logp_all.exp() * logp_all).sum(-1).mean()
                    loss = loss - obj - cfg.ent_coef * ent
                    stats["loss_actor"] -= obj.item()
                    stats["entropy"] += ent.item()
                    stats["clip_frac"] += float(((ratio - 1).abs() > cfg.clip).float().mean())
                stats["loss_critic"] += loss_c.item()
                n_updates += 1
                optim.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(actor.parameters(), cfg.max_grad_norm)
                torch.nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
                optim.step()
        batch_no += 1
        seconds = time.perf_counter() - t0
        row = {
            "batch": batch_no,
            **({"env": tes[slot].label} if several else {}),
            "frames": frames,
            "seconds": round(seconds, 2),
            "frames_per_s": round(frames / seconds, 1),
            "collect_s": round(t_collected - tb, 3),
            "update_s": round(time.perf_counter() - t_collected, 3),
            "decisions": n_dec,
            "reward_rate": rho,
            "actor_trained": bool(actor_on),
            **{k: round(v / max(n_updates, 1), 5) for k, v in stats.items()},
            "episodes": len(finished[EPISODE_METRICS[0]]),
            **{k: (round(float(np.mean(v)), 3) if v else None) for k, v in finished.items()},
        }
        rows.append(row)
        logf.write(json.dumps(row) + "\n")
        logf.flush()
        if log is not None:
            log(row)
        if next_ckpt is not None and seconds >= next_ckpt * 60.0:
            torch.save(actor.state_dict(), out / f"actor_{int(seconds)}s.pt")
            next_ckpt += cfg.checkpoint_minutes
        if (cfg.minutes is not None and seconds >= cfg.minutes * 60.0) or (
            cfg.max_frames is not None and frames >= cfg.max_frames
        ):
            break
    logf.close()
    for e in envs:
        e.close()
    last = {"deciding": torch.stack(dec_steps)}
    if n_dec:
        last.update(
            mask=mask_a,
            action=act_a,
            logp=logp_old,
            step=where // B,
            env=where % B,
            robot=torch.cat(robot_parts),
        )
    torch.save({"actor": actor.state_dict(), "critic": critics.state_dict()}, out / "mappo.pt")
    return {
        "frames": frames,
        "seconds": rows[-1]["seconds"],
        "rows": rows,
        "actor": actor,
        "critic": critics,
        "last_batch": last,
    }


# ---- saving as a policy ---------------------------------------------------------------------
def save_model(cfg: MappoConfig, actor, out_dir: str | Path, extra: dict | None = None) -> Path:
    """Write ``actor`` as a MaskablePPO ``model.zip`` (graph: ``GraphPolicy`` with the actor's
    extractor weights; flat: ``MlpPolicy`` whose policy net and action head are the actor's
    layers) and ``env_config.json`` (the env config, view defaults, ``mappo`` = ``cfg``), so
    ``agents.load_policy("ppo", out_dir)`` acts with it.  Returns the zip path."""
    import torch
    from sb3_contrib import MaskablePPO

    from agents.decision_env import PatrolDecisionEnv
    from agents.graph_policy import GraphPolicy
    from agents.policy import META_FILE, MODEL_FILE, portable_meta
    from patrol_env.maps import portable_map_spec

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = PatrolDecisionEnv(cfg.map, **_env_options(cfg))
    if cfg.obs == "graph":
        kw = {"features_extractor_kwargs": {"hidden": cfg.hidden, "rounds": cfg.rounds}}
        model = MaskablePPO(GraphPolicy, env, policy_kwargs=kw, device="cpu", seed=cfg.seed)
        model.policy.features_extractor.load_state_dict(actor.ext.state_dict())
    else:
        h = 4 * cfg.hidden
        kw = {"net_arch": {"pi": [h, h], "vf": [h, h]}, "activation_fn": torch.nn.Tanh}
        model = MaskablePPO("MlpPolicy", env, policy_kwargs=kw, device="cpu", seed=cfg.seed)
        pol = model.policy
        with torch.no_grad():
            for dst, src in (
                (pol.mlp_extractor.policy_net[0], actor[0]),
                (pol.mlp_extractor.policy_net[2], actor[2]),
                (pol.action_net, actor[4]),
            ):
                dst.weight.copy_(src.weight)
                dst.bias.copy_(src.bias)
    model.save(str(out / MODEL_FILE))
    json_kw = {**kw, "activation_fn": "Tanh"} if cfg.obs != "graph" else kw
    meta = {
        "algorithm": "MAPPO",
        "policy": "graph" if cfg.obs == "graph" else "mlp",
        "patrol_config": env.config.to_dict(),
        "view": {"robot_id": False},
        "ppo": {"policy_kwargs": json_kw},  # the network, as JSON (agents.model_files)
        "mappo": {
            **cfg.to_dict(),
            "map": portable_map_spec(cfg.map, out),
            "maps": None
            if cfg.maps is None
            else [{**e, "map": portable_map_spec(e["map"], out)} for e in cfg.maps],
        },
        **(extra or {}),
    }
    meta = portable_meta(meta, out)  # map names or paths relative to the model, never ../...
    (out / META_FILE).write_text(json.dumps(meta, indent=2, default=str))
    env.close()
    return out / MODEL_FILE


# ---- evaluation -----------------------------------------------------------------------------
def evaluate_actor(actor, map: Any, seeds, obs: str = "graph", **options: Any) -> list[dict]:
    """``env.summary()`` of one greedy episode per seed, the episodes stepped in lockstep so
    that the actor runs once per round on all of them (``options``: PatrolConfig fields, with
    the actor's ``obs_mode`` / ``max_vertices``).  Acts exactly as ``agents.load_policy`` of the
    model :func:`save_model` writes (``LearnedPolicy``, deterministic): the robots deciding at
    an instant are served in id order, each seeing the goals chosen before it at that instant
    in its intention counts, and take the most probable valid goal."""
    import torch

    import patrol_env
    from agents.decision_env import patch_intentions
    from baselines.base import keep_going
    from patrol_env.graph_obs import patch_graph_intentions
    from patrol_env.sim.knowledge import intentions_at_once

    graph = obs == "graph"
    envs = [patrol_env.make(map, **options) for _ in seeds]
    m = envs[0].unwrapped.n_vertices
    cur = [env.reset(seed=int(s)) for env, s in zip(envs, seeds)]
    at_once = [intentions_at_once(env.unwrapped.sim) for env in envs]
    out: list[dict | None] = [None] * len(envs)
    live = list(range(len(envs)))
    torch.set_num_threads(1)
    while live:
        todo = {}
        for e in live:
            acts, dec = keep_going(cur[e][1])
            todo[e] = (acts, list(dec), [])
        while any(d for _, d, _ in todo.values()):
            rows = []
            for e, (_acts, dec, moves) in todo.items():
                if not dec:
                    continue
                i = dec.pop(0)
                o = cur[e][0][f"robot_{i}"]
                if graph:
                    vec = {k: np.array(v, dtype=np.float32) for k, v in o["observation"].items()}
                    patch_graph_intentions(vec, moves, i)
                else:
                    vec = np.array(o["observation"], dtype=np.float32)
                    patch_intentions(vec, m, moves, i)
                rows.append((e, i, vec, np.asarray(o["action_mask"], dtype=bool)))
            if graph:
                x = {k: torch.from_numpy(np.stack([r[2][k] for r in rows])) for k in rows[0][2]}
            else:
                x = torch.from_numpy(np.stack([r[2] for r in rows]))
            mask = torch.from_numpy(np.stack([r[3] for r in rows]))
            with torch.no_grad():
                goals = _masked_logits(actor, x, mask).argmax(-1).tolist()
            for (e, i, _, _), g in zip(rows, goals):
                acts, _, moves = todo[e]
                agent = f"robot_{i}"
                if at_once[e]:  # else the goal reaches the others later (sim/knowledge.py)
                    moves.append((i, int(cur[e][1][agent]["vertex"]), g))
                acts[agent] = g
        for e in list(live):
            o, _, _, _, infos = envs[e].step(todo[e][0])
            cur[e] = (o, infos)
            if not envs[e].agents:
                out[e] = envs[e].summary()
                live.remove(e)
    return out


def evaluate_model(path: str | Path, map: Any, seeds, name: str | None = None, **options: Any):
    """:func:`evaluate_actor` of a saved model (a MAPPO run's directory or a saved graph
    MaskablePPO model), with the env options the model was saved with (its ``obs_mode``,
    ``max_vertices``, ...) beside ``options`` (other PatrolConfig fields, e.g. ``obs_knowledge``;
    naming a saved one again is a TypeError)."""
    import agents

    saved = agents.load_policy("ppo", path, name=name).env_options
    obs = saved.get("obs_mode", "flat")
    actor = actor_from_model(path, obs=obs)
    return evaluate_actor(actor, map, seeds, obs=obs, **options, **saved)


def saved_mappo_config(saved: dict, base: str | Path) -> dict[str, Any]:
    """The ``mappo`` section of a saved model's ``env_config.json`` (in folder ``base``) as
    :class:`MappoConfig` fields: its map paths found beside the model, no warm start."""
    from patrol_env.maps import saved_map_spec

    out = {**saved, "init_model": None, "map": saved_map_spec(saved["map"], base)}
    if saved.get("maps") is not None:
        out["maps"] = [{**e, "map": saved_map_spec(e["map"], base)} for e in saved["maps"]]
    return out


def actor_from_model(path: str | Path, obs: str = "graph"):
    """The actor of a saved model: a MAPPO run's directory (``mappo.pt``, or for a graph actor
    the ``model.zip`` alone) or any saved graph MaskablePPO model (its extractor's goal
    scores)."""
    import torch

    p = Path(path)
    meta = json.loads((p / "env_config.json").read_text())
    if "mappo" in meta:  # a MAPPO run: its actor (mappo.pt, else the graph model.zip)
        cfg = MappoConfig(**{**saved_mappo_config(meta["mappo"], p), "num_envs": 1})
        env = make_env(cfg)
        actor, _ = build_nets(cfg, env)
        env.close()
        if (p / "mappo.pt").is_file():
            actor.load_state_dict(torch.load(p / "mappo.pt", weights_only=True)["actor"])
        elif cfg.obs == "graph":
            load_graph_weights(actor, p)
        else:
            raise FileNotFoundError(f"{p}: a flat MAPPO actor is read from mappo.pt")
        return actor
    if obs != "graph":
        raise ValueError("actor_from_model reads graph MaskablePPO models or MAPPO runs")
    ext = meta["ppo"].get("policy_kwargs", {}).get("features_extractor_kwargs", {})
    pc = meta["patrol_config"]
    if pc.get("obs_visit_stats"):
        raise ValueError(
            f"{p}: the model reads the visit-statistics columns (obs_visit_stats=True), which "
            f"the MAPPO actor does not build; evaluate it with `patrol-env evaluate {p}`"
        )
    cfg = MappoConfig(
        map=pc["map"],
        n_robots=pc["n_robots"],
        obs="graph",
        max_vertices=pc["max_vertices"],
        hidden=ext.get("hidden", 32),
        rounds=ext.get("rounds", 3),
        minutes=1.0,
        init_model=str(p),
    )
    env = make_env(dataclasses.replace(cfg, num_envs=1))
    actor, _ = build_nets(cfg, env)
    env.close()
    return actor


# ---- command line ---------------------------------------------------------------------------
REFERENCE_OPTIONS = ("fidelity", "start_vertices", "anomalies", "duration", "noise")


def parser():
    import argparse

    d = MappoConfig()
    p = argparse.ArgumentParser(
        prog="python -m agents.mappo",
        description="MAPPO on the batched TorchRL env "
        "(docs/agents.md, 'MAPPO on the batched TorchRL env')",
    )
    p.add_argument("--map", default=d.map)
    p.add_argument("--robots", type=int, default=d.n_robots)
    p.add_argument("--obs", choices=OBS_MODES, default=d.obs)
    p.add_argument("--max-vertices", type=int, default=None)
    p.add_argument(
        "--obs-knowledge",
        choices=("channels", "team"),
        default="channels",
        help="the actor's observation of the team (PatrolConfig.obs_knowledge): 'channels' "
        "(default, the honest observation) or 'team' (the oracle); the critic reads the full "
        "state() either way",
    )
    p.add_argument("--fidelity", default=None)
    p.add_argument("--start-vertices", type=int, nargs="+", default=None)
    p.add_argument("--anomalies", type=int, nargs="+", default=None)
    p.add_argument("--duration", type=float, default=None, help="episode length (s)")
    p.add_argument("--noise", type=float, default=None)
    p.add_argument("--envs", type=int, default=d.num_envs, help="episodes stepped together")
    p.add_argument("--steps", type=int, default=d.steps, help="batched steps per batch")
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--minibatch", type=int, default=d.minibatch)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--critic-lr", type=float, default=d.critic_lr)
    p.add_argument("--gamma", type=float, default=d.gamma)
    p.add_argument("--lam", type=float, default=d.lam)
    p.add_argument("--ent-coef", type=float, default=d.ent_coef)
    p.add_argument("--hidden", type=int, default=d.hidden)
    p.add_argument(
        "--critic-warmup",
        type=int,
        default=d.critic_warmup,
        help="first batches that train the critic only",
    )
    p.add_argument(
        "--reward-interval-weight",
        type=float,
        default=d.reward_interval_weight,
        help="weight w of the average-idleness term (agents.mappo_reward.IntervalBonus; "
        "w = 1: a second of average idleness weighs as much as one of time-averaged idleness)",
    )
    p.add_argument(
        "--reward-f-weight",
        type=float,
        default=None,
        help="weight w of the env's F-score term, w * (F(t) - F(t_prev)) per step "
        "(PatrolConfig.reward_f_weight; default 0)",
    )
    p.add_argument("--init-model", default=None, help="a saved graph model to start the actor")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--minutes", type=float, default=d.minutes, help="wall-time budget")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--checkpoint-minutes", type=float, default=None)
    p.add_argument(
        "--maps",
        type=_json_arg,
        default=None,
        help="train across maps (agents.mappo_envs): a JSON list of map entries "
        '[{"map": ..., "n_robots": ..., "weight": 1, "env_options": {...}}, ...], or @FILE; '
        "--map/--robots must be one of them (the env the model is saved with)",
    )
    p.add_argument(
        "--variants",
        type=_json_arg,
        default=None,
        help="fault conditions to train under: a JSON list of PatrolConfig overrides, e.g. "
        '[{}, {"message_loss": 0.5, "exchange_loss": 0.5}], or @FILE',
    )
    p.add_argument("--out", default="runs/mappo")
    return p


def _json_arg(text: str):
    """A JSON value given inline or as ``@FILE``."""
    import argparse

    try:
        if text.startswith("@"):
            text = Path(text[1:]).read_text()
        return json.loads(text)
    except (OSError, ValueError) as e:
        raise argparse.ArgumentTypeError(f"not JSON or a readable @FILE: {e}") from None


def config_from_args(a) -> MappoConfig:
    opts = {}
    for name in REFERENCE_OPTIONS:
        v = getattr(a, name)
        if v is not None:
            opts[name] = tuple(v) if isinstance(v, list) else v
    if a.reward_f_weight is not None:
        opts["reward_f_weight"] = a.reward_f_weight
    opts["obs_knowledge"] = a.obs_knowledge
    return MappoConfig(
        map=a.map,
        n_robots=a.robots,
        env_options=opts,
        obs=a.obs,
        max_vertices=a.max_vertices,
        num_envs=a.envs,
        steps=a.steps,
        epochs=a.epochs,
        minibatch=a.minibatch,
        lr=a.lr,
        critic_lr=a.critic_lr,
        gamma=a.gamma,
        lam=a.lam,
        ent_coef=a.ent_coef,
        hidden=a.hidden,
        critic_warmup=a.critic_warmup,
        reward_interval_weight=a.reward_interval_weight,
        init_model=a.init_model,
        seed=a.seed,
        minutes=a.minutes,
        max_frames=a.max_frames,
        checkpoint_minutes=a.checkpoint_minutes,
        maps=a.maps,
        variants=a.variants,
    )


def main(argv=None) -> dict[str, Any]:
    a = parser().parse_args(argv)
    cfg = config_from_args(a)
    res = train_mappo(cfg, a.out, log=lambda row: print(json.dumps(row), flush=True))
    save_model(
        cfg, res["actor"], a.out, extra={"frames": res["frames"], "wall_time": res["seconds"]}
    )
    return res


if __name__ == "__main__":
    main()
