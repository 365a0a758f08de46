"""Train a shared-parameter patrol policy with sb3-contrib MaskablePPO on the decision view.

::

    from agents.train import TrainConfig, train
    config = TrainConfig(map="office", n_robots=4, timesteps=100_000, n_envs=2)
    result = train(config, "runs/office4")
    result.model_path            # runs/office4/model.zip
    TrainConfig.load("runs/office4") == config

The training directory holds ``model.zip`` (the final model), ``train_config.json`` (the
:class:`TrainConfig`), ``env_config.json`` (the resolved :class:`patrol_env.PatrolConfig` and
decision-view options, so evaluation rebuilds the same env), ``checkpoints/model_<steps>_steps.zip`` (periodic checkpoints), ``logs/progress.csv``
(SB3's CSV logger: losses, ``rollout/ep_rew_mean`` and the episode metrics
``patrol/avg_idleness``, ``patrol/worst_idleness``, ``patrol/f_score``) and TensorBoard event
files when ``tensorboard`` is installed.  One torch thread per process (a 2-core machine).
"""

from __future__ import annotations

import difflib
import json
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

from agents.decision_env import ATTRIBUTIONS, ExperimentalReward, PatrolDecisionEnv
from agents.policy import META_FILE, MODEL_FILE, portable_meta, require_rl

#: the :class:`TrainConfig` file of a training directory
TRAIN_CONFIG_FILE = "train_config.json"

#: MaskablePPO settings used unless overridden with ``ppo_kwargs`` (``gamma`` is per decision
#: of the chain, not per simulated second: see docs/agents.md, Choosing the reward and the discount)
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
LOGGED_METRICS = (
    "time_avg_idleness",
    "avg_idleness",
    "worst_idleness",
    "longest_gap",
    "vertices_not_revisited",
    "f_score",
)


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
#: policies of :func:`train`: "mlp" (the flat observation, one map) or "graph"
#: (:class:`agents.graph_policy.GraphPolicy` on the graph observation, any maps)
POLICIES = ("mlp", "graph")


def make_venv(
    map: Any,
    env_options: dict[str, Any],
    view_options: dict[str, Any],
    n_envs: int,
    seed: int,
    vec_env: str = "patrol",
):
    """The training vec env: ``n_envs`` decision views, env k seeded ``seed + k``, with episode
    statistics (SB3's Monitor / VecMonitor give ``rollout/ep_rew_mean``).  "patrol" is
    :class:`agents.vec_env.PatrolVecEnv` (flat observations only); "dummy" / "subproc" are
    SB3's ``make_vec_env`` with ``DummyVecEnv`` / ``SubprocVecEnv``."""
    from stable_baselines3.common.vec_env import VecMonitor

    if vec_env == "patrol":
        import torch

        from agents.vec_env import PatrolVecEnv

        torch.set_num_threads(1)
        return VecMonitor(PatrolVecEnv(n_envs, seed=seed, map=map, **view_options, **env_options))
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    return make_vec_env(
        make_env_factory(map, env_options, view_options),
        n_envs=n_envs,
        seed=seed,
        vec_env_cls=SubprocVecEnv if vec_env == "subproc" else DummyVecEnv,
    )


#: MaskablePPO settings of the graph policy (replacing the MLP's ``policy_kwargs``)
GRAPH_POLICY_KWARGS: dict[str, Any] = {"features_extractor_kwargs": {"hidden": 32, "rounds": 3}}


class TrainConfigError(ValueError):
    """A :class:`TrainConfig` value of the wrong type or out of range: names the field, the
    value and what would be valid."""


def _bad(name: str, value: Any, what: str) -> TrainConfigError:
    return TrainConfigError(f"TrainConfig.{name} = {value!r}: must be {what}")


def _int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise _bad(name, value, f"an integer >= {minimum}")
    return int(value)


def _float(
    name: str, value: Any, low: float, high: float = math.inf, low_open: bool = False
) -> float:
    ok = (
        not isinstance(value, bool)
        and isinstance(value, (int, float))
        and math.isfinite(value)
        and (value > low if low_open else value >= low)
        and value <= high
    )
    if not ok:
        bounds = f"{'>' if low_open else '>='} {low:g}" + (
            f" and <= {high:g}" if high < math.inf else ""
        )
        raise _bad(name, value, f"a finite number {bounds}")
    return float(value)


def _json_copy(name: str, value: Any) -> Any:
    """A JSON-normal deep copy (tuples become lists), or a clear error if not serialisable."""
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError) as e:
        raise _bad(name, value, f"JSON-serialisable ({e})") from None


def _map_name(name: str, value: Any) -> str:
    if isinstance(value, Path):
        value = str(value)
    if not isinstance(value, str) or not value:
        raise _bad(
            name,
            value,
            "a built-in map name or a .graph path (a graph object: save it "
            "with patrol_env.maps.save_graph and pass the path)",
        )
    return value


#: PatrolConfig fields that are TrainConfig fields of their own or follow from ``policy``
_OWN_FIELDS = {
    "map": "map",
    "n_robots": "n_robots",
    "noise": "noise",
    "obs_mode": "policy",
    "max_vertices": "max_vertices",
}


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run of :func:`train` depends on: frozen, validated (a
    :class:`TrainConfigError` naming the field), serialisable (:meth:`to_dict` /
    :meth:`from_dict`, :meth:`to_json` / :meth:`from_json`); :func:`train` saves it as
    ``train_config.json`` beside the model and :meth:`load` reads it back (or rebuilds it from
    the ``env_config.json`` of a run saved before this file existed).

    The env:
        map: built-in map name or ``.graph`` path (with ``maps``: the env saved as the
            evaluation default).
        n_robots, noise: the team size and sensor flip probability.
        env_options: further :class:`patrol_env.PatrolConfig` fields (``duration``,
            ``reward``, ``fidelity``, ``start_vertices``, ``obs_visit_stats``, ...); not the
            fields above, ``obs_mode`` (set by ``policy``) or ``max_vertices``.
    The decision view (:class:`agents.PatrolDecisionEnv`):
        attribution, time_gamma, robot_id, reward_interval_weight: as there.
        average_reward: on by default here: with SB3's per-decision discount the plain
            idleness reward makes short, frequent moves look cheap and training degrades
            (docs/agents.md).
        experimental: an :class:`agents.ExperimentalReward` (or a mapping of its fields):
            research reward terms no shipped model uses, and the dual ascent of
            ``interval_target``: hold the training episodes' average idleness at or below
            that many seconds by adjusting ``reward_interval_weight`` (its starting value, > 0)
            after every finished episode by :func:`dual_update` with ``interval_step``; the
            weights are saved in ``env_config.json`` (``dual``).
    The policy:
        policy: "mlp" (flat observation, one map) or "graph" (the message-passing
            :class:`agents.graph_policy.GraphPolicy` on the graph observation, any maps).
        maps: train across maps and team sizes (graph policy): map names or paths, or
            ``(map, n_robots)`` pairs (a bare map gets ``n_robots``), one drawn per episode.
        variants: PatrolConfig overrides (dicts, e.g. ``{"message_loss": 0.5}``), one drawn
            per episode on top of ``env_options`` (:class:`agents.PatrolDecisionEnv`
            ``variants``); saved among the view options of ``env_config.json``, whose
            ``patrol_config`` holds the first variant.
        max_vertices: the graph observation's training padding (default: the largest map's
            vertex count); a saved graph model runs on any map size.
        ppo: overrides of :data:`PPO_DEFAULTS` (MaskablePPO arguments, JSON values).
        init_model: continue training from this saved model instead of a fresh one.
    The budget and bookkeeping:
        timesteps: total decisions (summed over the ``n_envs`` parallel envs).
        max_seconds: stop early after this much wall time (the model so far is saved).
        seed: seeds the model and the envs (env k gets ``seed + k``).
        n_envs, vec_env: episodes stepped side by side, in "patrol"
            (:class:`agents.vec_env.PatrolVecEnv`, one process; the graph observation falls
            back to "dummy"), "dummy" (SB3's ``DummyVecEnv``) or "subproc" (one process each;
            on a 2-core machine at most 2).
        checkpoint_every: save a checkpoint every this many timesteps (0: never).
        metric: the episode metric shown while training and saved as the run's headline
            (:data:`agents.evaluate.RANK_METRICS`).
    """

    map: str = "office"
    n_robots: int = 8
    noise: float = 0.0
    env_options: Mapping[str, Any] = field(default_factory=dict)
    attribution: str = "robot"
    time_gamma: float = 1.0
    robot_id: bool = False
    average_reward: bool = True
    reward_interval_weight: float = 0.0
    experimental: ExperimentalReward = field(default_factory=ExperimentalReward)
    policy: str = "mlp"
    maps: tuple[tuple[str, int], ...] | None = None
    variants: tuple[Mapping[str, Any], ...] | None = None
    max_vertices: int | None = None
    ppo: Mapping[str, Any] = field(default_factory=dict)
    init_model: str | None = None
    timesteps: int = 100_000
    max_seconds: float | None = None
    seed: int = 0
    n_envs: int = 1
    vec_env: str = "patrol"
    checkpoint_every: int = 50_000
    metric: str = "time_avg_idleness"

    def __post_init__(self) -> None:
        from agents.evaluate import RANK_METRICS
        from patrol_env.config import PatrolConfig

        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("map", _map_name("map", self.map))
        put("n_robots", _int("n_robots", self.n_robots, 1))
        put("noise", _float("noise", self.noise, 0.0, 1.0))
        if not isinstance(self.env_options, Mapping):
            raise _bad("env_options", self.env_options, "a mapping of PatrolConfig fields")
        opts = _json_copy("env_options", dict(self.env_options))
        from patrol_env.config import RENAMED_OPTIONS

        known = {f.name for f in fields(PatrolConfig)}
        for k in opts:
            if k in _OWN_FIELDS:
                raise TrainConfigError(
                    f"TrainConfig.env_options: {k!r} is set by "
                    f"TrainConfig.{_OWN_FIELDS[k]}, not in env_options"
                )
            if k not in known and k not in RENAMED_OPTIONS:  # former names load as today's
                near = difflib.get_close_matches(str(k), sorted(known), n=1)
                raise TrainConfigError(
                    f"TrainConfig.env_options: {k!r} is not a PatrolConfig "
                    f"field" + (f"; did you mean {near[0]!r}?" if near else "")
                )
        obs_mode = "graph" if self.policy == "graph" else "flat"
        try:  # the checks that need no map
            PatrolConfig(n_robots=self.n_robots, noise=self.noise, obs_mode=obs_mode, **opts)
        except ValueError as e:
            raise TrainConfigError(f"TrainConfig.env_options: {e}") from None
        put("env_options", MappingProxyType(opts))
        if self.variants is not None:
            if isinstance(self.variants, (str, Mapping)) or not hasattr(self.variants, "__iter__"):
                raise _bad("variants", self.variants, "a list of dicts of PatrolConfig fields")
            vs = []
            for v in self.variants:
                if not isinstance(v, Mapping):
                    raise _bad("variants", v, "a dict of PatrolConfig fields")
                v = _json_copy("variants", dict(v))
                for k in v:
                    if k in _OWN_FIELDS or k not in known:
                        raise TrainConfigError(
                            f"TrainConfig.variants: {k!r} is not a PatrolConfig field a "
                            f"variant may set (not {', '.join(_OWN_FIELDS)})"
                        )
                try:
                    PatrolConfig(
                        n_robots=self.n_robots,
                        noise=self.noise,
                        obs_mode=obs_mode,
                        **{**opts, **v},
                    )
                except ValueError as e:
                    raise TrainConfigError(f"TrainConfig.variants: {e}") from None
                vs.append(MappingProxyType(v))
            if not vs:
                raise _bad("variants", self.variants, "a non-empty list (or None)")
            put("variants", tuple(vs))
        if self.attribution not in ATTRIBUTIONS:
            raise _bad("attribution", self.attribution, f"one of {ATTRIBUTIONS}")
        put("time_gamma", _float("time_gamma", self.time_gamma, 0.0, 1.0, low_open=True))
        for name in ("robot_id", "average_reward"):
            if not isinstance(getattr(self, name), bool):
                raise _bad(name, getattr(self, name), "True or False")
        put(
            "reward_interval_weight",
            _float("reward_interval_weight", self.reward_interval_weight, 0.0),
        )
        try:
            exp = ExperimentalReward.from_dict(self.experimental)
        except ValueError as e:
            raise TrainConfigError(f"TrainConfig.experimental: {e}") from None
        put("experimental", exp)
        if exp.interval_target is not None and self.reward_interval_weight <= 0:
            raise TrainConfigError(
                f"TrainConfig.experimental.interval_target = {exp.interval_target!r}: the dual "
                f"ascent needs a starting reward_interval_weight > 0 (got "
                f"{self.reward_interval_weight})"
            )
        if self.policy not in POLICIES:
            raise _bad("policy", self.policy, f"one of {POLICIES}")
        if self.maps is not None:
            if self.policy != "graph":
                raise _bad(
                    "maps",
                    self.maps,
                    "None unless policy='graph' (the flat observation fits one map)",
                )
            if isinstance(self.maps, (str, Path)) or not hasattr(self.maps, "__iter__"):
                raise _bad("maps", self.maps, "a list of maps or of (map, n_robots)")
            entries = []
            for e in self.maps:
                if isinstance(e, (tuple, list)):
                    if len(e) != 2:
                        raise _bad("maps", e, "a map or (map, n_robots)")
                    entries.append((_map_name("maps", e[0]), _int("maps", e[1], 1)))
                else:
                    entries.append((_map_name("maps", e), self.n_robots))
            if not entries:
                raise _bad("maps", self.maps, "a non-empty list (or None)")
            put("maps", tuple(entries))
        if self.max_vertices is not None:
            if self.policy != "graph":
                raise _bad("max_vertices", self.max_vertices, "None unless policy='graph'")
            put("max_vertices", _int("max_vertices", self.max_vertices, 1))
        if not isinstance(self.ppo, Mapping) or not all(isinstance(k, str) for k in self.ppo):
            raise _bad("ppo", self.ppo, "a mapping of MaskablePPO argument names to values")
        put("ppo", MappingProxyType(_json_copy("ppo", dict(self.ppo))))
        if self.init_model is not None:
            put("init_model", _map_name("init_model", self.init_model))
        put("timesteps", _int("timesteps", self.timesteps, 1))
        if self.max_seconds is not None:
            put("max_seconds", _float("max_seconds", self.max_seconds, 0.0, low_open=True))
        put("seed", _int("seed", self.seed, 0))
        put("n_envs", _int("n_envs", self.n_envs, 1))
        if self.vec_env not in VEC_ENVS:
            raise _bad("vec_env", self.vec_env, f"one of {VEC_ENVS}")
        put("checkpoint_every", _int("checkpoint_every", self.checkpoint_every, 0))
        if self.metric not in RANK_METRICS:
            raise _bad("metric", self.metric, f"one of {RANK_METRICS}")

    # ---- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON values (``experimental``: its non-default fields)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["env_options"] = dict(self.env_options)
        out["ppo"] = dict(self.ppo)
        out["experimental"] = self.experimental.to_dict()
        out["maps"] = None if self.maps is None else [list(e) for e in self.maps]
        out["variants"] = None if self.variants is None else [dict(v) for v in self.variants]
        return _json_copy("config", out)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """From :meth:`to_dict`; unknown keys raise a :class:`TrainConfigError` with a hint."""
        if not isinstance(data, Mapping):
            raise TrainConfigError(
                f"TrainConfig.from_dict needs a mapping, got {type(data).__name__}"
            )
        known = [f.name for f in fields(cls)]
        for k in data:
            if k not in known:
                near = difflib.get_close_matches(str(k), known, n=1)
                raise TrainConfigError(
                    f"TrainConfig: unknown field {k!r}"
                    + (f"; did you mean {near[0]!r}?" if near else "")
                    + f" (known: {', '.join(known)})"
                )
        return cls(**data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        return cls.from_dict(json.loads(text))

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (validated)."""
        return TrainConfig.from_dict({**self.to_dict(), **changes})

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        """The config of a training directory (or of a model ``.zip`` in it, or a JSON file):
        its ``train_config.json``, or, for a run saved before that file existed, one rebuilt
        from its ``env_config.json`` (:meth:`from_saved_meta`)."""
        p = Path(path)
        if p.is_file() and p.suffix == ".json":
            data = json.loads(p.read_text())
            return cls.from_dict(data) if "patrol_config" not in data else cls.from_saved_meta(data)
        from agents.policy import model_paths

        zip_path, meta_path = model_paths(p)
        own = meta_path.with_name(TRAIN_CONFIG_FILE)
        if own.is_file():
            return cls.from_json(own.read_text())
        if not meta_path.is_file():
            raise FileNotFoundError(f"no {TRAIN_CONFIG_FILE} or {META_FILE} beside {zip_path}")
        return cls.from_saved_meta(json.loads(meta_path.read_text()))

    @classmethod
    def from_saved_meta(cls, meta: Mapping[str, Any]) -> TrainConfig:
        """The config of a run from its ``env_config.json`` alone (runs saved before
        ``train_config.json``): the resolved PatrolConfig's fields that differ from the
        defaults become ``env_options``, the view options (including the experimental terms
        saved under their old names) and the PPO settings are read back, the dual ascent
        from ``dual``; fields that file did not record (``vec_env``, ``checkpoint_every``,
        ``max_seconds``, ``init_model``) take their defaults."""
        from patrol_env.config import PatrolConfig

        saved = PatrolConfig.from_dict(dict(meta["patrol_config"])).to_dict()
        default = PatrolConfig().to_dict()
        policy = meta.get("policy", "mlp")
        opts = {k: v for k, v in saved.items() if k not in _OWN_FIELDS and v != default.get(k)}
        view, exp = ExperimentalReward.split_legacy(meta.get("view", {}))
        if "reward_interval_weight" in opts and opts["reward_interval_weight"] == view.get(
            "reward_interval_weight"
        ):  # the view's keyword, which passed it to the env
            del opts["reward_interval_weight"]
        dual = meta.get("dual")
        if dual:
            exp = ExperimentalReward(
                **{**asdict(exp), "interval_target": dual["target"], "interval_step": dual["step"]}
            )
        maps = view.pop("maps", None)
        variants = view.pop("variants", None)
        return cls(
            map=saved["map"],
            n_robots=saved["n_robots"],
            noise=saved["noise"],
            env_options=opts,
            experimental=exp,
            policy=policy,
            maps=None if maps is None else tuple(tuple(e) for e in maps),
            variants=None if variants is None else tuple(variants),
            max_vertices=saved["max_vertices"] if policy == "graph" else None,
            ppo=dict(meta.get("ppo", {})),
            timesteps=int(meta.get("timesteps", 1)),
            seed=int(meta.get("seed", 0)),
            n_envs=int(meta.get("n_envs", 1)),
            metric=meta.get("metric", "time_avg_idleness"),
            **{
                k: view[k]
                for k in (
                    "attribution",
                    "time_gamma",
                    "robot_id",
                    "average_reward",
                    "reward_interval_weight",
                )
                if k in view
            },
        )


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


def _callbacks(
    total: int,
    progress: bool,
    checkpoint_every: int,
    n_envs: int,
    ckpt_dir: Path,
    max_seconds: float | None,
    metric: str,
    dual: dict[str, Any] | None = None,
):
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
            self.bar = tqdm(
                total=100.0,
                unit="%",
                dynamic_ncols=True,
                mininterval=2.0,
                bar_format="{l_bar}{bar}| [{elapsed}<{remaining}]{postfix}",
                desc="training",
            )
            self._shown = 0.0

        def _on_step(self) -> bool:
            frac = budget_fraction(
                self.num_timesteps, total, time.perf_counter() - self.t0, max_seconds
            )
            pct = 100.0 * frac
            if pct - self._shown >= 0.1:
                self.bar.update(pct - self._shown)
                self._shown = pct
                post = {"steps": f"{self.num_timesteps:,}"}  # not tqdm's 1e+05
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
        cbs.append(
            CheckpointCallback(
                save_freq=max(checkpoint_every // n_envs, 1),
                save_path=str(ckpt_dir),
                name_prefix="model",
            )
        )
    if progress:
        cbs.append(TqdmCallback())
    if max_seconds is not None:
        cbs.append(WallClockCallback())
    return cbs


def train(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    progress: bool = True,
    tensorboard: bool | None = None,
    verbose: int = 0,
    trust_model: bool = False,
) -> TrainResult:
    """Train MaskablePPO as ``config`` says (:class:`TrainConfig`) into ``out_dir``.

    ``out_dir`` (created) gets ``model.zip``, ``train_config.json`` (``config``),
    ``env_config.json`` (the resolved env and view options), checkpoints and logs (module
    doc).  ``progress``: show a tqdm bar; ``tensorboard``: also write TensorBoard logs (None:
    when the package is installed); ``verbose``: SB3's verbosity.  None of them changes what
    is trained.  ``trust_model``: allow continuing ``init_model`` with its saved optimizer
    state and schedules, which SB3 stores as pickle (code that runs when it is loaded: only for
    a model you made or trust); without it an ``init_model`` whose observation space is the
    env's is refused with :class:`~agents.model_files.ModelError` (widening a graph model
    reads its weights alone, safely).
    """
    if not isinstance(config, TrainConfig):
        raise TypeError(
            f"train() takes a TrainConfig, got {type(config).__name__}: "
            f"train(TrainConfig(map=..., n_robots=..., timesteps=...), out_dir)"
        )
    require_rl()
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.logger import configure

    c = config
    torch.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env_opts = {"n_robots": c.n_robots, "noise": c.noise, **c.env_options}
    if c.policy == "graph":
        max_vertices = c.max_vertices
        if max_vertices is None:
            from patrol_env.maps import resolve_map

            max_vertices = max(
                resolve_map(m).n_vertices for m, _ in (c.maps or [(c.map, c.n_robots)])
            )
        env_opts.update(obs_mode="graph", max_vertices=int(max_vertices))
    view_opts: dict[str, Any] = {
        "attribution": c.attribution,
        "time_gamma": c.time_gamma,
        "robot_id": c.robot_id,
        "average_reward": c.average_reward,
    }
    if c.reward_interval_weight > 0:
        view_opts["reward_interval_weight"] = c.reward_interval_weight
    saved_view = dict(view_opts)
    if c.experimental.to_dict():
        view_opts["experimental"] = c.experimental
        saved_view["experimental"] = c.experimental.to_dict()
    if c.maps is not None:
        view_opts["maps"] = saved_view["maps"] = [list(e) for e in c.maps]
    if c.variants is not None:
        view_opts["variants"] = saved_view["variants"] = [dict(v) for v in c.variants]
    dual = None
    if c.experimental.interval_target is not None:
        dual = {
            "target": c.experimental.interval_target,
            "step": c.experimental.interval_step,
            "weight": c.reward_interval_weight,
            "history": [],
        }
    probe = PatrolDecisionEnv(c.map, **view_opts, **env_opts)  # validates everything up front
    if c.maps is not None:  # every map must build (and give the same spaces)
        for e in c.maps:
            probe._env_for(tuple(e))
    init = None
    if c.init_model:  # refused here, before anything is written
        try:
            init = _check_init(c.init_model, probe.observation_space, c.policy, trust_model)
        finally:
            if init is None:
                probe.close()
    ppo = {**PPO_DEFAULTS, **c.ppo}
    if c.policy == "graph" and "policy_kwargs" not in c.ppo:
        ppo["policy_kwargs"] = GRAPH_POLICY_KWARGS
    cfg = probe.config if c.maps is None else probe._env_for(tuple(c.maps[0])).config
    meta = portable_meta(
        {
            "algorithm": "MaskablePPO",
            "policy": c.policy,
            "patrol_config": cfg.to_dict(),
            "view": saved_view,
            "timesteps": c.timesteps,
            "seed": c.seed,
            "n_envs": c.n_envs,
            "ppo": ppo,
            "metric": c.metric,
            "finished": False,
        },
        out,
    )
    if dual is not None:
        meta["dual"] = dual  # the same dict the callback updates
    (out / TRAIN_CONFIG_FILE).write_text(c.to_json())
    config_path = out / META_FILE
    config_path.write_text(json.dumps(meta, indent=2, default=str))
    probe.close()

    venv = make_venv(
        c.map,
        env_opts,
        view_opts,
        c.n_envs,
        c.seed,
        "dummy" if c.vec_env == "patrol" and c.policy == "graph" else c.vec_env,
    )
    model = _load_init(init, venv, c.seed, verbose, ppo) if init else None
    if model is None:
        if c.policy == "graph":
            from agents.graph_policy import GraphPolicy

            policy_cls: Any = GraphPolicy
        else:
            policy_cls = "MlpPolicy"
        model = MaskablePPO(policy_cls, venv, seed=c.seed, device="cpu", verbose=verbose, **ppo)
    formats = ["csv"]
    if tensorboard or (tensorboard is None and _has_tensorboard()):
        formats.append("tensorboard")
    model.set_logger(configure(str(out / "logs"), formats))
    t0 = time.perf_counter()
    cbs = _callbacks(
        c.timesteps,
        progress,
        c.checkpoint_every,
        c.n_envs,
        out / "checkpoints",
        c.max_seconds,
        c.metric,
        dual,
    )
    try:
        model.learn(total_timesteps=c.timesteps, callback=cbs)
    finally:
        venv.close()
    wall = time.perf_counter() - t0
    model_path = out / MODEL_FILE
    model.save(str(model_path))
    last = dict(cbs[0].last)
    meta.update(
        finished=True,
        wall_time=wall,
        trained_timesteps=int(model.num_timesteps),
        last_episode_metrics=last,
    )
    config_path.write_text(json.dumps(meta, indent=2, default=str))
    return TrainResult(
        str(out), str(model_path), str(config_path), int(model.num_timesteps), wall, last, c.metric
    )


def _check_init(path: str, space, policy: str, trust_model: bool):
    """(zip path, the model rebuilt without unpickling, whether it continues as saved) of
    ``init_model`` for an env with observation ``space``; :class:`ModelError` / ValueError
    before anything is written when it cannot be used."""
    from agents.model_files import ModelError, load_model
    from agents.policy import model_paths, read_meta

    zip_path, meta_path = model_paths(path)
    saved = load_model(zip_path, meta_path, read_meta(zip_path) or None)
    if saved.observation_space == space:
        if not trust_model:
            raise ModelError(
                f"{zip_path}: continuing training loads the model's optimizer state and "
                f"schedules, which stable-baselines3 stores as pickle, and unpickling runs "
                f"whatever code the file holds; pass --trust-model (train(..., "
                f"trust_model=True)) only for a model you made or trust"
            )
        return zip_path, saved, True
    old_nodes = getattr(saved.observation_space, "spaces", {}).get("nodes")
    new_nodes = getattr(space, "spaces", {}).get("nodes")
    if (
        policy != "graph"
        or old_nodes is None
        or new_nodes is None
        or old_nodes.shape[0] != new_nodes.shape[0]
        or old_nodes.shape[1] >= new_nodes.shape[1]
    ):
        raise ValueError(
            f"init_model={path!r}: its observation space {saved.observation_space} "
            f"is not the env's {space} (only a graph model with fewer node "
            f"feature columns can be widened)"
        )
    return zip_path, saved, False


def _load_init(init, venv, seed: int, verbose: int, ppo: dict[str, Any]):
    """The model of ``init_model`` (:func:`_check_init`): loaded as saved (SB3's loader, which
    unpickles: only reached with ``trust_model``), or a graph model whose ``nodes`` have fewer
    columns (e.g. trained without ``obs_visit_stats``) widened into a fresh model with ``ppo``
    from its weights alone (new columns start at 0: :func:`agents.graph_policy.widen_input`)."""
    from sb3_contrib import MaskablePPO

    zip_path, saved, as_saved = init
    if as_saved:
        return MaskablePPO.load(str(zip_path), env=venv, device="cpu")
    from agents.graph_policy import GraphPolicy, widen_input

    model = MaskablePPO(GraphPolicy, venv, seed=seed, device="cpu", verbose=verbose, **ppo)
    old_columns = saved.observation_space["nodes"].shape[1]
    widen_input(saved.policy.state_dict(), model.policy, old_columns)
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
