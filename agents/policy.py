"""A trained model wrapped in the :mod:`baselines.base` policy protocol.

``LearnedPolicy`` drives the whole team of a :func:`patrol_env.make` env exactly as the
:class:`~agents.decision_env.PatrolDecisionEnv` it was trained in presents decisions: the robots
deciding at an instant are served in id order, each one sees its own observation with the
intention counts updated by the goals chosen earlier at that instant, and picks a goal among its
masked actions.  So ``patrol_env.rollout(env, policy, seed)`` and the study runner treat it like
any scripted baseline.  It reads only the observations the env gives its robots (no simulator
state), and its only randomness (``deterministic=False``) is ``self.rng``, seeded per episode.

If the env's ``idleness_scale`` differs from the training one, the idleness slice of the
observation is rescaled to the training convention.  A flat (MLP) model fits the map size it
was trained on; a graph model fits any map and team size: its weights do not depend on the
number of vertices, and :meth:`LearnedPolicy.reset` re-pads it to the env's graph observation
(:func:`fit_graph_policy`), whatever ``max_vertices`` the env uses (``env_options`` asks for
none: each map its own size).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from agents.decision_env import patch_intentions
from agents.model_files import (
    LAYOUT_KEY,
    META_FILE,
    MODEL_FILE,
    ModelError,
    load_model,
    read_meta_file,
)
from baselines.base import keep_going, policy_rng
from patrol_env.encode import LAYOUT_VERSION, flat_layout
from patrol_env.graph_obs import (
    NODE_FEATURES,
    VISIT_STAT_FEATURES,
    graph_observation_space,
    patch_graph_intentions,
)
from patrol_env.maps import portable_map_spec, saved_map_spec
from patrol_env.sim.knowledge import intentions_at_once

AgentID = str
RL_HINT = (
    "install the RL extras: pip install 'patrol_env[rl]' (torch, stable-baselines3, sb3-contrib)"
)


def require_rl() -> None:
    """Raise ImportError with an install hint when torch / sb3-contrib are missing."""
    try:
        import sb3_contrib  # noqa: F401
        import torch  # noqa: F401
    except ImportError as e:
        raise ImportError(f"{e}; {RL_HINT}") from e


def model_paths(path: str | Path) -> tuple[Path, Path]:
    """(model zip, env-config JSON) for a training directory or a model ``.zip`` path."""
    p = Path(path)
    if p.is_dir():
        p = p / MODEL_FILE
    elif p.suffix != ".zip" and not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise ModelError(
            f"{path}: no trained model here; a model is a folder with {MODEL_FILE} and "
            f"{META_FILE}, or a .zip file with {META_FILE} beside it or in the folder above"
        )
    meta = p.with_name(META_FILE)
    above = p.parent.parent / META_FILE
    if not meta.is_file() and p.name != MODEL_FILE and above.is_file():
        meta = above  # a checkpoint: the JSON sits in the training directory above
    return p, meta


def graph_padding(model: Any) -> tuple[int, bool] | None:
    """(padded vertex count V, ``obs_visit_stats``) of a graph model's observation space, or
    None for a flat model (ValueError for a dict space that is not a graph observation)."""
    space = getattr(model, "observation_space", None)
    if not isinstance(space, spaces.Dict):
        return None
    V, F = space["nodes"].shape
    stats = F == len(NODE_FEATURES) + len(VISIT_STAT_FEATURES)
    if space != graph_observation_space(V, stats):
        raise ValueError(
            f"the model's observation space {space} is not a graph observation "
            f"(patrol_env.graph_obs)"
        )
    return int(V), stats


def fit_graph_policy(model: Any, n_vertices: int) -> Any:
    """The policy network of a saved graph ``model`` (MaskablePPO with
    :class:`agents.graph_policy.GraphPolicy`) for graph observations padded to ``n_vertices``:
    the model's own ``model.policy`` when that is its padding, else a new policy of the same
    class and keyword arguments for the re-padded observation and ``Discrete(n_vertices)``
    action spaces, holding the same weights (none of them depends on V, so the state dict
    loads strictly).  Nothing is retrained; the result is in evaluation mode."""
    padding = graph_padding(model)
    if padding is None:
        raise ValueError("fit_graph_policy: not a graph model (flat observation)")
    V, stats = padding
    if int(n_vertices) == V:
        return model.policy
    if n_vertices < 1:
        raise ValueError(f"fit_graph_policy: n_vertices={n_vertices!r} must be >= 1")
    old = model.policy
    policy = type(old)(
        graph_observation_space(int(n_vertices), stats),
        spaces.Discrete(int(n_vertices)),
        lambda _: 0.0,
        **(model.policy_kwargs or {}),
    )
    policy.load_state_dict(old.state_dict())
    policy.set_training_mode(False)
    return policy.to(old.device)


def read_meta(path: str | Path) -> dict[str, Any]:
    """The training metadata saved beside a model (``{}`` when there is none), checked
    (:func:`agents.model_files.check_meta`: :class:`~agents.model_files.ModelError` naming the
    file and the field); map paths saved relative to the model's folder come back as paths from
    the working folder."""
    _, meta = model_paths(path)
    if not meta.is_file():
        return {}
    return _read_meta(meta)


def _read_meta(meta: Path) -> dict[str, Any]:
    data = read_meta_file(meta)
    try:
        return _with_maps(data, lambda spec: saved_map_spec(spec, meta.parent))
    except (ValueError, OSError) as exc:  # e.g. a NUL byte in a map path
        raise ModelError(
            f"{meta}: patrol_config.map / view.maps: not a usable map name or path ({exc}); "
            f"a valid file names maps as built-in names or .graph paths"
        ) from None


def save_env_config(
    model_dir: str | Path,
    env_or_config: Any,
    *,
    robot_id: bool | None = None,
    policy_kwargs: dict[str, Any] | None = None,
) -> Path:
    """Write the ``env_config.json`` that :func:`load_policy`, ``patrol-env evaluate``, ``run
    --alg ppo:DIR`` and the study need beside a ``model.zip`` trained with plain MaskablePPO on
    the decision view.

    ``env_or_config``: the :class:`~agents.decision_env.PatrolDecisionEnv` the model was trained
    on (``gymnasium.make("patrol_env/PatrolDecision-v0", ...)`` works too), or its
    :class:`~patrol_env.config.PatrolConfig`.  ``robot_id``: the view's ``robot_id`` (default:
    the env's, False for a config).  ``policy_kwargs``: the ``policy_kwargs`` given to
    MaskablePPO, as JSON (``activation_fn`` as a torch.nn class name); None reads them from the
    model's zip when they are plain JSON.  The policy is ``"graph"`` for a graph observation
    (:class:`~agents.graph_policy.GraphPolicy`), else ``"mlp"`` (``"MlpPolicy"``).  When
    ``model.zip`` is already in ``model_dir`` it is loaded to check that the two files fit
    (:class:`~agents.model_files.ModelError` if not, and nothing is written).  Returns the
    path written."""
    from patrol_env.config import PatrolConfig

    out = Path(model_dir)
    if isinstance(env_or_config, PatrolConfig):
        cfg, rid = env_or_config, False
    else:
        u = getattr(env_or_config, "unwrapped", env_or_config)
        cfg, rid = getattr(u, "config", None), getattr(u, "robot_id", None)
        if not isinstance(cfg, PatrolConfig) or not isinstance(rid, bool):
            raise TypeError(
                f"save_env_config: env_or_config must be a PatrolDecisionEnv or a "
                f"PatrolConfig, got {type(env_or_config).__name__}"
            )
    if robot_id is not None:
        rid = robot_id
    meta: dict[str, Any] = {
        "algorithm": "MaskablePPO",
        "policy": "graph" if cfg.env.observation.mode == "graph" else "mlp",
        "patrol_config": cfg.to_dict(),
        "view": {"robot_id": bool(rid)},
    }
    if policy_kwargs is not None:
        meta["ppo"] = {"policy_kwargs": dict(policy_kwargs)}
    meta = json.loads(json.dumps(portable_meta(meta, out), default=str))
    path = out / META_FILE
    from agents.model_files import check_meta

    check_meta(meta, path)
    if (out / MODEL_FILE).is_file():
        require_rl()
        load_model(out / MODEL_FILE, path, _with_maps(meta, lambda s: saved_map_spec(s, out)))
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(meta, indent=2))
    return path


def portable_meta(meta: dict[str, Any], base: str | Path) -> dict[str, Any]:
    """``meta`` in the form to save beside a model in folder ``base``: its map specs
    (``patrol_config.map``, ``view.maps``) as map names or paths relative to ``base``
    (:func:`patrol_env.maps.portable_map_spec`), so the model works from any folder, and the
    observation layout version it is trained on (``observation_layout``, checked on load)."""
    out = _with_maps(meta, lambda spec: portable_map_spec(spec, base))
    out.setdefault(LAYOUT_KEY, LAYOUT_VERSION)
    return out


def _with_maps(meta: dict[str, Any], fn) -> dict[str, Any]:
    """A shallow copy of ``meta`` with ``fn`` applied to every map spec string in it."""
    out = dict(meta)
    cfg = out.get("patrol_config")
    if isinstance(cfg, dict) and isinstance(cfg.get("map"), str):
        out["patrol_config"] = {**cfg, "map": fn(cfg["map"])}
    view = out.get("view")
    if isinstance(view, dict) and isinstance(view.get("maps"), list):
        out["view"] = {
            **view,
            "maps": [
                [fn(e[0]), *e[1:]]
                if isinstance(e, (list, tuple)) and e and isinstance(e[0], str)
                else e
                for e in view["maps"]
            ],
        }
    return out


class LearnedPolicy:
    """A MaskablePPO model as a team policy (``name``, ``action_mode``, ``reset``, ``act``).

    Args:
        model: a model rebuilt from its folder (:class:`agents.model_files.SavedModel`), or a
            loaded sb3-contrib ``MaskablePPO`` (any object with ``policy``,
            ``observation_space`` and ``policy_kwargs``).
        name: the algorithm name shown in summaries and tables.
        deterministic: pick the most probable action (ties: lowest id) instead of sampling.
        robot_id: the model was trained with ``robot_id=True`` observations.
        action_mode: the env ``action_mode`` the model was trained with.
        idleness_scale: the training ``idleness_scale`` (None: whatever the env uses).
        obs_idleness: the training ``obs_idleness`` of a graph model (an env field it needs).
        obs_knowledge: the training ``obs_knowledge`` (the observation of the team the model
            read: "channels", the honest one, or "team", the oracle one; models saved before
            that field existed read "team").
    """

    def __init__(
        self,
        model: Any,
        name: str = "PPO",
        deterministic: bool = True,
        robot_id: bool = False,
        action_mode: str = "neighbors",
        idleness_scale: float | None = None,
        obs_idleness: str = "shared",
        obs_knowledge: str = "team",
    ) -> None:
        self.model = model
        self.name = name
        self.deterministic = bool(deterministic)
        self.robot_id = bool(robot_id)
        self.action_mode = action_mode
        self.idleness_scale = idleness_scale
        self.rng = policy_rng(None)
        self.params = {"deterministic": self.deterministic}
        padding = graph_padding(model)
        self.graph = padding is not None
        #: the network that acts: ``model.policy``, or for a graph model that network
        #: re-padded to the bound env's graph observation (:meth:`reset`)
        self.policy = model.policy
        self._fitted: dict[int, Any] = {}
        #: PatrolConfig fields an env needs to run this policy (besides ``action_mode``;
        #: ``patrol-env run``, ``evaluate`` and the study apply them): a graph model needs the
        #: graph observation (with its visit-statistics columns or without), at no padding:
        #: each map its own size, since the policy is re-padded to whatever the env uses
        self.env_options: dict[str, Any] = {}
        if padding is not None:
            self.env_options = {
                "obs_mode": "graph",
                "max_vertices": None,
                "obs_visit_stats": padding[1],
                "obs_idleness": obs_idleness,
            }
        #: PatrolConfig fields of the observation the model was trained on, which the study
        #: applies unless it sets them itself (``obs_knowledge``): a model is compared on the
        #: observation it learned from, or on the one the study asks for
        self.trained_options: dict[str, Any] = {"obs_knowledge": obs_knowledge}

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Bind to ``env`` for a new episode (checks that the model fits the map)."""
        import torch

        torch.set_num_threads(1)
        u = env.unwrapped
        env_cfg = u.config.env
        obs = env_cfg.observation
        if env_cfg.action.mode != self.action_mode:
            raise ValueError(
                f"{self.name} was trained with action_mode={self.action_mode!r}; "
                f"the env has action_mode={env_cfg.action.mode!r}"
            )
        self.m = u.n_vertices
        self.n = u.config.world.n_robots
        scale = self.idleness_scale
        self._rescale = 1.0 if scale is None else env_cfg.idleness_scale / scale
        self.rng = policy_rng(seed)
        self._at_once = intentions_at_once(u.sim)
        if self.graph:  # any map, team size and padding: re-pad the network to the env's
            env_space = u.observation_space(u.possible_agents[0])["observation"]
            stats = self.env_options["obs_visit_stats"]
            V = env_space["nodes"].shape[0] if obs.mode == "graph" else 0
            if obs.mode != "graph" or env_space != graph_observation_space(V, stats):
                raise ValueError(
                    f"{self.name}: a graph policy needs the env's obs_mode='graph' with "
                    f"obs_visit_stats={stats} (the env has obs_mode={obs.mode!r}, "
                    f"obs_visit_stats={obs.visit_stats}); any max_vertices >= the map's "
                    f"vertex count fits it"
                )
            if V not in self._fitted:
                self._fitted[V] = fit_graph_policy(self.model, V)
            self.policy = self._fitted[V]
            return
        self._layout = flat_layout(self.m)
        dim = self._layout.size + (self.n if self.robot_id else 0)
        shape = self.model.observation_space.shape
        if shape != (dim,):
            raise ValueError(
                f"{self.name}: the model expects observations of shape {shape}, "
                f"this env gives ({dim},) (m={self.m} vertices, n={self.n} robots);"
                f" evaluate on the map (and team size with robot_id) it was "
                f"trained on"
            )
        self._eye = np.eye(self.n, dtype=np.float32)

    def act(
        self, observations: dict[AgentID, Any], infos: dict[AgentID, dict]
    ) -> dict[AgentID, int]:
        """One action per agent: the current goal for the others, a model choice for deciders."""
        actions, deciding = keep_going(infos)
        moves: list[tuple[int, int, int]] = []
        for i in deciding:
            agent = f"robot_{i}"
            if self.graph:
                vec = {k: np.array(v) for k, v in observations[agent]["observation"].items()}
                patch_graph_intentions(vec, moves, i)
                if self._rescale != 1.0:  # idleness and edge lengths are in idleness units
                    vec["nodes"][:, 0] *= self._rescale
                    vec["edges"] *= self._rescale
            else:
                vec = np.array(observations[agent]["observation"], dtype=np.float32)
                patch_intentions(vec, self.m, moves, i)
                if self._rescale != 1.0:
                    vec[self._layout.idleness] *= self._rescale
                if self.robot_id:
                    vec = np.concatenate([vec, self._eye[i]])
            mask = np.asarray(observations[agent]["action_mask"], dtype=bool)
            g = self.choose(vec, mask)
            if self._at_once:  # else the goal reaches the others later (sim/knowledge.py)
                moves.append((i, int(infos[agent]["vertex"]), g))
            actions[agent] = g
        return actions

    def action_probabilities(self, obs: Any, mask: np.ndarray) -> np.ndarray:
        """The model's masked action distribution for one observation."""
        import torch

        policy = self.policy
        with torch.no_grad():
            t, _ = policy.obs_to_tensor(obs)
            dist = policy.get_distribution(t, action_masks=np.array(mask, dtype=bool)[None, :])
            return dist.distribution.probs[0].cpu().numpy().astype(np.float64)

    def choose(self, obs: Any, mask: np.ndarray) -> int:
        """A valid goal for one observation (argmax or a draw from ``self.rng``)."""
        p = self.action_probabilities(obs, mask) * mask
        if self.deterministic or p.sum() <= 0:
            valid = np.flatnonzero(mask)
            return int(valid[np.argmax(p[valid])])
        p = p / p.sum()
        return int(self.rng.choice(len(p), p=p))


_MODELS: dict[tuple[str, int, int], Any] = {}
#: learned-model kinds of ``KIND:PATH`` specs (either reads either format: the folder says
#: which algorithm trained it)
MODEL_KINDS = ("ppo", "maskable_ppo", "mappo")


def model_kind(meta: dict[str, Any]) -> str:
    """The algorithm that trained a model, as shown in tables: "MAPPO" or "PPO"."""
    return "MAPPO" if str(meta.get("algorithm", "")).upper() == "MAPPO" else "PPO"


def model_label(path: str | Path, meta: dict[str, Any] | None = None, depth: int = 1) -> str:
    """A short name for the model at ``path``: its kind and the last ``depth`` parts of its
    folder (``"MAPPO mappo_cumberland"``, ``"PPO graph_ros"``); a checkpoint ``.zip`` other
    than ``model.zip`` is named by its file stem."""
    p = Path(path)
    if p.suffix == ".zip" and p.name != MODEL_FILE:
        p = p.with_suffix("")
    elif p.name == MODEL_FILE:
        p = p.parent
    parts = p.resolve().parts[-depth:] if depth > 1 else (p.resolve().name or str(p),)
    if meta is None:
        try:
            meta = read_meta(path)
        except ModelError:
            meta = {}
    return f"{model_kind(meta)} {'/'.join(parts)}"


def model_labels(paths: list[str | Path]) -> list[str]:
    """:func:`model_label` of each path, with more of the folder path where two would collide
    (the same path given twice keeps one label)."""
    resolved = [str(Path(p).resolve()) for p in paths]
    depth = [1] * len(paths)
    labels = [model_label(p) for p in paths]
    for _ in range(32):
        seen: dict[str, set[str]] = {}
        for lab, r in zip(labels, resolved):
            seen.setdefault(lab, set()).add(r)
        clash = [i for i, lab in enumerate(labels) if len(seen[lab]) > 1]
        if not clash:
            break
        for i in clash:
            depth[i] += 1
            labels[i] = model_label(paths[i], depth=depth[i])
    return labels


def load_policy(kind: str, path: str | Path, **params: Any) -> LearnedPolicy:
    """A saved model as a team policy: ``kind`` "ppo" / "maskable_ppo" / "mappo" (a MaskablePPO
    ``model.zip``, as :func:`agents.train.train` and :mod:`agents.mappo` save it).

    ``path`` is a training directory (``model.zip`` + ``env_config.json``) or a model ``.zip``
    (checkpoints find the JSON in the training directory).  Nothing in the files is unpickled
    (:func:`agents.model_files.load_model`): the network is rebuilt from ``env_config.json``
    and only its weights are read.  ``params``: ``name`` (default :func:`model_label`),
    ``deterministic``.
    """
    key = str(kind).lower().replace("-", "_")
    if key not in MODEL_KINDS + ("maskableppo",):
        raise ValueError(f"unknown learned-model kind {kind!r}; known: {', '.join(MODEL_KINDS)}")
    unknown = sorted(set(params) - {"name", "deterministic"})
    if unknown:
        raise TypeError(f"load_policy: unknown parameter(s) {unknown}; known: name, deterministic")
    require_rl()
    zip_path, meta_path = model_paths(path)
    meta = _read_meta(meta_path) if meta_path.is_file() else read_meta_file(meta_path)
    view = meta.get("view", {})
    cfg = meta["patrol_config"]
    st = zip_path.stat()
    key = (str(zip_path.resolve()), st.st_mtime_ns, st.st_size)
    model = _MODELS.get(key)
    if model is None:  # a study loads the same model for every episode: once per process
        model = load_model(zip_path, meta_path, meta)
        if len(_MODELS) >= 4:
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = model
    name = params.get("name")
    return LearnedPolicy(
        model,
        name=model_label(path, meta) if name is None else name,
        deterministic=params.get("deterministic", True),
        robot_id=bool(view.get("robot_id", False)),
        action_mode=cfg.get("action_mode", "neighbors"),
        idleness_scale=cfg.get("idleness_scale"),
        obs_idleness=cfg.get("obs_idleness", "shared"),
        obs_knowledge=cfg.get("obs_knowledge", "team"),
    )
