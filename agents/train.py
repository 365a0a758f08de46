"""Train a shared-parameter patrol policy with sb3-contrib MaskablePPO on the decision view.

::

    from agents.train import train
    result = train("office", n_robots=4, timesteps=100_000, out_dir="runs/office4", n_envs=2)
    result.model_path            # runs/office4/model.zip

The training directory holds ``model.zip`` (the final model), ``env_config.json`` (the
:class:`patrol_env.PatrolConfig` and decision-view options, so evaluation rebuilds the same
env), ``checkpoints/model_<steps>_steps.zip`` (periodic checkpoints), ``logs/progress.csv``
(SB3's CSV logger: losses, ``rollout/ep_rew_mean`` and the episode metrics
``patrol/avg_idleness``, ``patrol/worst_idleness``, ``patrol/f_score``) and TensorBoard event
files when ``tensorboard`` is installed.  One torch thread per process (a 2-core machine).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from agents.decision_env import PatrolDecisionEnv
from agents.policy import META_FILE, MODEL_FILE, portable_meta, require_rl

#: MaskablePPO settings used unless overridden with ``ppo_kwargs`` (``gamma`` is per decision
#: of the chain, not per simulated second: see docs/agents.md on the choice of reward)
PPO_DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "n_steps": 1024,
    "batch_size": 256,
    "n_epochs": 5,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "ent_coef": 0.01,
    "policy_kwargs": {"net_arch": [128, 128]},
}
#: episode metrics logged under ``patrol/`` when an episode ends (the headline metrics of
#: learned policies first: see agents.evaluate.TABLE_METRICS)
LOGGED_METRICS = ("time_avg_idleness", "avg_idleness", "worst_idleness", "longest_gap",
                  "vertices_not_revisited", "f_score")


@dataclass
class TrainResult:
    """Where a training run saved its files, and how long it took."""

    out_dir: str
    model_path: str
    config_path: str
    timesteps: int
    wall_time: float
    #: the latest finished training episode's values of LOGGED_METRICS (empty if none ended)
    last_metrics: dict[str, float] = field(default_factory=dict)
    metric: str = "time_avg_idleness"


def make_env_factory(map: Any, env_options: dict[str, Any], view_options: dict[str, Any]):
    """A picklable zero-argument constructor of the decision view (for make_vec_env)."""
    return _Factory(map, dict(env_options), dict(view_options))


class _Factory:
    def __init__(self, map: Any, env_options: dict, view_options: dict) -> None:
        self.map, self.env_options, self.view_options = map, env_options, view_options

    def __call__(self) -> PatrolDecisionEnv:
        import torch

        torch.set_num_threads(1)
        return PatrolDecisionEnv(self.map, **self.view_options, **self.env_options)


#: vectorised env kinds of :func:`train`
VEC_ENVS = ("patrol", "dummy", "subproc")


def make_venv(map: Any, env_options: dict[str, Any], view_options: dict[str, Any], n_envs: int,
              seed: int, vec_env: str = "patrol"):
    """The training vec env: ``n_envs`` decision views, env k seeded ``seed + k``, with episode
    statistics (SB3's Monitor / VecMonitor give ``rollout/ep_rew_mean``).  "patrol" is
    :class:`agents.vec_env.PatrolVecEnv` (flat observations only); "dummy" / "subproc" are
    SB3's ``make_vec_env`` with ``DummyVecEnv`` / ``SubprocVecEnv``."""
    from stable_baselines3.common.vec_env import VecMonitor

    if vec_env == "patrol":
        import torch

        from agents.vec_env import PatrolVecEnv

        torch.set_num_threads(1)
        return VecMonitor(PatrolVecEnv(n_envs, seed=seed, map=map, **view_options,
                                       **env_options))
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    return make_vec_env(make_env_factory(map, env_options, view_options), n_envs=n_envs,
                        seed=seed,
                        vec_env_cls=SubprocVecEnv if vec_env == "subproc" else DummyVecEnv)


#: policies of :func:`train`: "mlp" (the flat observation, one map) or "graph"
#: (:class:`agents.graph_policy.GraphPolicy` on the graph observation, any maps)
POLICIES = ("mlp", "graph")
#: MaskablePPO settings of the graph policy (replacing the MLP's ``policy_kwargs``)
GRAPH_POLICY_KWARGS: dict[str, Any] = {"features_extractor_kwargs": {"hidden": 32, "rounds": 3}}


def map_entries(maps: Any, n_robots: int) -> list[tuple[Any, int]]:
    """``maps`` (a list of maps or of (map, n_robots)) as a list of (map, n_robots)."""
    out = []
    for e in maps:
        if isinstance(e, (tuple, list)):
            if len(e) != 2:
                raise ValueError(f"maps: entry {e!r} must be a map or (map, n_robots)")
            out.append((e[0], int(e[1])))
        else:
            out.append((e, int(n_robots)))
    return out


def budget_fraction(steps: int, total: int, elapsed: float, max_seconds: float | None) -> float:
    """How much of the budget in force is used: the larger of the step and wall-time
    fractions (training stops at whichever runs out first), in [0, 1]."""
    frac = steps / total if total > 0 else 0.0
    if max_seconds is not None and max_seconds > 0:
        frac = max(frac, elapsed / max_seconds)
    return min(1.0, frac)


def dual_update(weight: float, value: float, target: float, step: float) -> float:
    """One dual-ascent step of the interval weight (``train(..., interval_target=...)``):
    ``max(0, weight + step * (value - target) / target)``; the weight grows while a finished
    episode's average idleness ``value`` is above ``target`` and shrinks while it is below."""
    return max(0.0, weight + step * (value - target) / target)


def _callbacks(total: int, progress: bool, checkpoint_every: int, n_envs: int, ckpt_dir: Path,
               max_seconds: float | None, metric: str, dual: dict[str, Any] | None = None):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class WallClockCallback(BaseCallback):
        """Stop training once ``max_seconds`` of wall time have passed."""

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < max_seconds

    class EpisodeMetricsCallback(BaseCallback):
        """Log the patrol metrics of every finished episode (means per rollout) and keep the
        latest value of the ranking ``metric`` and of the unrevisited-vertex count."""

        def __init__(self) -> None:
            super().__init__()
            self.last: dict[str, float] = {}

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                em = info.get("episode_metrics")
                if em:
                    for k in LOGGED_METRICS:
                        if em.get(k) is not None:
                            self.logger.record_mean(f"patrol/{k}", float(em[k]))
                            self.last[k] = float(em[k])
                    ai = em.get("avg_idleness")
                    if dual is not None and ai is not None and math.isfinite(ai):
                        self._dual_step(float(ai))
            return True

        def _dual_step(self, value: float) -> None:
            w = dual_update(dual["weight"], value, dual["target"], dual["step"])
            dual["weight"] = w
            dual["history"].append([round(value, 6), round(w, 6)])
            self.training_env.env_method("set_interval_weight", w)
            self.logger.record("patrol/interval_weight", w)

    episodes = EpisodeMetricsCallback()

    class TqdmCallback(BaseCallback):
        """A plain tqdm bar (SB3's needs ``rich``) over the budget in force: the percentage is
        the larger of the step and wall-time fractions, so the ETA follows ``max_seconds``
        when time runs out first; the postfix shows decisions and the latest episode's
        ranking metric."""

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.t0 = time.perf_counter()
            self.bar = tqdm(total=100.0, unit="%", dynamic_ncols=True, mininterval=2.0,
                            bar_format="{l_bar}{bar}| {n:.1f}/100% [{elapsed}<{remaining}]"
                                       "{postfix}", desc="training")
            self._shown = 0.0

        def _on_step(self) -> bool:
            frac = budget_fraction(self.num_timesteps, total, time.perf_counter() - self.t0,
                                   max_seconds)
            pct = 100.0 * frac
            if pct - self._shown >= 0.1:
                self.bar.update(pct - self._shown)
                self._shown = pct
                post = {"steps": self.num_timesteps}
                if metric in episodes.last:
                    post[metric] = f"{episodes.last[metric]:.4g}"
                if "vertices_not_revisited" in episodes.last:
                    post["not_revisited"] = int(episodes.last["vertices_not_revisited"])
                self.bar.set_postfix(post, refresh=False)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    cbs: list[Any] = [episodes]
    if checkpoint_every > 0:
        cbs.append(CheckpointCallback(save_freq=max(checkpoint_every // n_envs, 1),
                                      save_path=str(ckpt_dir), name_prefix="model"))
    if progress:
        cbs.append(TqdmCallback())
    if max_seconds is not None:
        cbs.append(WallClockCallback())
    return cbs


def train(map: Any, n_robots: int, timesteps: int, out_dir: str | Path, noise: float = 0.0,
          seed: int = 0, n_envs: int = 1, vec_env: str = "patrol",
          env_options: dict[str, Any] | None = None, attribution: str = "robot",
          time_gamma: float = 1.0, robot_id: bool = False, average_reward: bool = True,
          ppo_kwargs: dict[str, Any] | None = None, checkpoint_every: int = 50_000,
          progress: bool = True, tensorboard: bool | None = None, init_model: str | None = None,
          max_seconds: float | None = None, verbose: int = 0, policy: str = "mlp",
          maps: Any = None, max_vertices: int | None = None,
          metric: str = "time_avg_idleness",
          view_options: dict[str, Any] | None = None,
          interval_target: float | None = None, interval_step: float = 1.0) -> TrainResult:
    """Train MaskablePPO on ``map`` with ``n_robots`` for ``timesteps`` decisions.

    Args:
        map: built-in name, ``.graph`` path or graph object.
        n_robots, noise: the team size and sensor noise of the env.
        timesteps: total decisions (summed over the ``n_envs`` parallel envs).
        out_dir: the training directory (created).
        seed: seeds the model and the envs (env k gets ``seed + k``).
        n_envs: episodes stepped side by side; ``vec_env`` "patrol" (default:
            :class:`agents.vec_env.PatrolVecEnv`, all of them in this process with one
            observation buffer; the graph observation, a dict, falls back to "dummy"),
            "dummy" (SB3's ``DummyVecEnv``, same process) or "subproc" (one process each; on
            this 2-core machine use at most 2; a process round trip per decision costs more
            than the decision).
        env_options: further :class:`patrol_env.PatrolConfig` fields (``duration``, ``reward``,
            ``reward_f_weight``, ``reward_consensus_bonus``, ``idleness_scale``, ...).
        attribution, time_gamma, robot_id, average_reward: decision-view options
            (:class:`agents.PatrolDecisionEnv`).  ``average_reward`` is on by default here: with
            SB3's per-decision discount the plain idleness reward makes short, frequent moves
            look cheap and training degrades (docs/agents.md).
        ppo_kwargs: overrides of :data:`PPO_DEFAULTS` (MaskablePPO arguments).
        checkpoint_every: save a checkpoint every this many timesteps (0: never).
        progress: show a tqdm progress bar.
        tensorboard: also write TensorBoard logs (None: when the package is installed).
        init_model: continue training from this saved model instead of a fresh one.
        max_seconds: stop early after this much wall time (the model so far is saved).
        policy: "mlp" (flat observation) or "graph" (graph observation and the
            message-passing :class:`agents.graph_policy.GraphPolicy`).
        maps: train across maps and team sizes (graph policy): a list of maps or of
            ``(map, n_robots)``, one drawn per episode (``map`` is then ignored for training;
            it names the env saved as the evaluation default).  Needs ``max_vertices``.
        max_vertices: the graph observation's padding size (default: the largest map's m).
        metric: the episode metric shown on the progress bar and saved as the headline of
            the run (see :data:`agents.evaluate.RANK_METRICS`).
        view_options: further decision-view options (e.g. ``reward_sq_weight``), saved in
            ``env_config.json`` with the others.
        interval_target: hold the training episodes' average idleness at or below this many
            seconds by dual ascent on ``reward_interval_weight`` (a Lagrangian relaxation of
            "minimise the reward's cost subject to average idleness <= target"): after every
            finished episode the weight becomes :func:`dual_update` of its value, the episode's
            average idleness, the target and ``interval_step``, in every env.  The view options
            must give a ``reward_interval_weight`` > 0 (the starting weight).  The weights
            are saved in ``env_config.json`` (``dual``: one ``[avg_idleness, new weight]`` per
            episode).
    """
    require_rl()
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.logger import configure

    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env={vec_env!r}: must be one of {VEC_ENVS}")
    if timesteps < 1 or n_envs < 1:
        raise ValueError("timesteps and n_envs must be >= 1")
    torch.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if policy not in POLICIES:
        raise ValueError(f"policy={policy!r}: must be one of {POLICIES}")
    from agents.evaluate import check_metric

    check_metric(metric)
    entries = map_entries(maps, n_robots) if maps is not None else None
    if entries is not None and policy != "graph":
        raise ValueError("maps=[...] needs policy='graph' (the flat observation fits one map)")
    env_opts = {"n_robots": n_robots, "noise": noise, **(env_options or {})}
    if policy == "graph":
        if max_vertices is None:
            from patrol_env.maps import resolve_map

            max_vertices = max(resolve_map(m).n_vertices
                               for m, _ in (entries or [(map, n_robots)]))
        env_opts.update(obs_mode="graph", max_vertices=int(max_vertices))
    view_opts = {"attribution": attribution, "time_gamma": time_gamma, "robot_id": robot_id,
                 "average_reward": average_reward, **(view_options or {})}
    if entries is not None:
        view_opts["maps"] = [(str(m) if not isinstance(m, str) else m, k) for m, k in entries]
    dual = None
    if interval_target is not None:
        w0 = float(view_opts.get("reward_interval_weight", 0.0))
        if not (isinstance(interval_target, (int, float)) and interval_target > 0
                and interval_step > 0 and w0 > 0):
            raise ValueError(f"interval_target={interval_target!r}, interval_step="
                             f"{interval_step!r}: need a target > 0 s, a step > 0 and a starting "
                             f"reward_interval_weight > 0 in view_options (got {w0})")
        dual = {"target": float(interval_target), "step": float(interval_step), "weight": w0,
                "history": []}
    probe = PatrolDecisionEnv(map, **view_opts, **env_opts)  # validates everything up front
    if entries is not None:  # every map must build (and give the same spaces)
        for e in view_opts["maps"]:
            probe._env_for(tuple(e))
    ppo = {**PPO_DEFAULTS, **(ppo_kwargs or {})}
    if policy == "graph" and "policy_kwargs" not in (ppo_kwargs or {}):
        ppo["policy_kwargs"] = GRAPH_POLICY_KWARGS
    cfg = probe.config if entries is None else probe._env_for(tuple(view_opts["maps"][0])).config
    meta = portable_meta({"algorithm": "MaskablePPO", "policy": policy,
                          "patrol_config": cfg.to_dict(), "view": view_opts,
                          "timesteps": int(timesteps), "seed": int(seed), "n_envs": int(n_envs),
                          "ppo": ppo, "metric": metric, "finished": False}, out)
    if dual is not None:
        meta["dual"] = dual  # the same dict the callback updates
    config_path = out / META_FILE
    config_path.write_text(json.dumps(meta, indent=2, default=str))
    probe.close()

    venv = make_venv(map, env_opts, view_opts, n_envs, seed,
                     "dummy" if vec_env == "patrol" and policy == "graph" else vec_env)
    model = _load_init(init_model, venv, policy, seed, verbose, ppo) if init_model else None
    if model is None:
        if policy == "graph":
            from agents.graph_policy import GraphPolicy

            policy_cls: Any = GraphPolicy
        else:
            policy_cls = "MlpPolicy"
        model = MaskablePPO(policy_cls, venv, seed=seed, device="cpu", verbose=verbose, **ppo)
    formats = ["csv"]
    if tensorboard or (tensorboard is None and _has_tensorboard()):
        formats.append("tensorboard")
    model.set_logger(configure(str(out / "logs"), formats))
    t0 = time.perf_counter()
    cbs = _callbacks(int(timesteps), progress, int(checkpoint_every), n_envs,
                     out / "checkpoints", max_seconds, metric, dual)
    try:
        model.learn(total_timesteps=int(timesteps), callback=cbs)
    finally:
        venv.close()
    wall = time.perf_counter() - t0
    model_path = out / MODEL_FILE
    model.save(str(model_path))
    last = dict(cbs[0].last)
    meta.update(finished=True, wall_time=wall, trained_timesteps=int(model.num_timesteps),
                last_episode_metrics=last)
    config_path.write_text(json.dumps(meta, indent=2, default=str))
    return TrainResult(str(out), str(model_path), str(config_path), int(model.num_timesteps), wall,
                       last, metric)


def _load_init(path: str, venv, policy: str, seed: int, verbose: int, ppo: dict[str, Any]):
    """The model of ``init_model``: loaded as saved when its observation space is the env's;
    a graph model whose ``nodes`` have fewer columns (e.g. trained without
    ``obs_visit_stats``) is widened into a fresh model with ``ppo`` (new columns start at 0:
    :func:`agents.graph_policy.widen_input`)."""
    from sb3_contrib import MaskablePPO

    saved = MaskablePPO.load(path, device="cpu")
    space = venv.observation_space
    if saved.observation_space == space:
        return MaskablePPO.load(path, env=venv, device="cpu")
    old_nodes = getattr(saved.observation_space, "spaces", {}).get("nodes")
    new_nodes = getattr(space, "spaces", {}).get("nodes")
    if policy != "graph" or old_nodes is None or new_nodes is None \
            or old_nodes.shape[0] != new_nodes.shape[0] \
            or old_nodes.shape[1] >= new_nodes.shape[1]:
        raise ValueError(f"init_model={path!r}: its observation space {saved.observation_space} "
                         f"is not the env's {space} (only a graph model with fewer node "
                         f"feature columns can be widened)")
    from agents.graph_policy import GraphPolicy, widen_input

    model = MaskablePPO(GraphPolicy, venv, seed=seed, device="cpu", verbose=verbose, **ppo)
    widen_input(saved.policy.state_dict(), model.policy, old_nodes.shape[1])
    return model


def _has_tensorboard() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def result_dict(result: TrainResult) -> dict[str, Any]:
    """The result as a JSON-ready dict."""
    return asdict(result)
