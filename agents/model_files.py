"""Reading a saved model folder without running any of its code.

A model folder holds ``model.zip`` (stable-baselines3's save format) and ``env_config.json``
(the env it was trained on).  SB3's own loader unpickles ten entries of the zip's ``data``
member (the policy class, the spaces, the schedules, ...), and unpickling runs whatever code
the file's author put there.  :func:`load_model` reads none of them: it rebuilds the spaces
from ``env_config.json`` through :func:`patrol_env.make`, the network from the project's policy
classes (``"graph"``: :class:`agents.graph_policy.GraphPolicy`; ``"mlp"``: sb3-contrib's
``MaskableActorCriticPolicy``) with the ``policy_kwargs`` saved as plain JSON, and reads the
weights (``policy.pth``) with ``torch.load(..., weights_only=True)``, which refuses anything
but tensors and plain containers.  The zip's ``data`` member is parsed as JSON; its pickled
(``":serialized:"``) entries are never decoded.

Every defect of the files is a :class:`ModelError` naming the file, the field and what a
valid file holds.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

MODEL_FILE = "model.zip"
META_FILE = "env_config.json"
#: the members of ``model.zip`` the safe loader reads
DATA_MEMBER = "data"
WEIGHTS_MEMBER = "policy.pth"
#: the largest ``data`` / ``policy.pth`` member read (bytes, uncompressed)
MAX_MEMBER_BYTES = 1 << 30
#: ``env_config.json`` "policy" -> the observation it was trained on ("flat": the name MAPPO's
#: flat actor was saved under)
POLICY_KINDS = {"mlp": "flat", "graph": "graph", "flat": "flat"}
#: the ``env_config.json`` key of the observation layout version the model was trained on
#: (``patrol_env.encode.LAYOUT_VERSION``); a file without it was written before versions were
#: recorded, with the layout of version 1
LAYOUT_KEY = "observation_layout"
#: activation functions ``policy_kwargs.activation_fn`` may name (torch.nn class names)
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Identity")
_VALID_META = (
    'a JSON object {"policy": "mlp" or "graph", "patrol_config": {PatrolConfig fields}, '
    '"view": {"robot_id": bool, ...}, "ppo": {"policy_kwargs": {...}}, '
    '"observation_layout": int}, as '
    "agents.save_env_config writes it"
)
_VALID_ZIP = (
    f"a zip archive as stable-baselines3's model.save writes it, with the members "
    f"{DATA_MEMBER!r} (JSON) and {WEIGHTS_MEMBER!r} (torch tensors)"
)


class ModelError(ValueError):
    """A saved model's file that is missing, malformed or does not match the rest of the
    folder: the message names the file, the field and what a valid file holds."""


def _bad(path: Path | str, field: str, problem: str, valid: str) -> ModelError:
    return ModelError(f"{path}: {field}: {problem}; a valid file holds {valid}")


def _short(value: Any, n: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


# ---- env_config.json ------------------------------------------------------------------------
def check_meta(data: Any, path: Path | str) -> dict[str, Any]:
    """``data`` (the parsed ``env_config.json`` at ``path``) if its fields have the right
    types and ``patrol_config`` is a valid PatrolConfig; else :class:`ModelError`."""
    from patrol_env.config import PatrolConfig

    if not isinstance(data, dict):
        raise _bad(path, "top level", f"is {type(data).__name__} {_short(data)}", _VALID_META)
    for key, kind in (("patrol_config", dict), ("view", dict), ("ppo", dict), ("mappo", dict)):
        if key in data and not isinstance(data[key], kind):
            raise _bad(path, key, f"is {type(data[key]).__name__} {_short(data[key])}", _VALID_META)
    if "patrol_config" not in data:
        raise _bad(path, "patrol_config", "missing", _VALID_META)
    check_layout(data.get(LAYOUT_KEY, 1), path)
    for key in ("policy", "algorithm"):
        if key in data and not isinstance(data[key], str):
            raise _bad(path, key, f"is {_short(data[key])}, not a string", _VALID_META)
    policy = data.get("policy", "mlp")
    if policy not in POLICY_KINDS:
        raise _bad(path, "policy", f"{policy!r} is not one of {sorted(POLICY_KINDS)}", _VALID_META)
    try:
        cfg = PatrolConfig.from_dict(data["patrol_config"])
    except (ValueError, TypeError) as exc:  # ConfigError, UnknownOptionError, MapError
        raise _bad(path, "patrol_config", str(exc), _VALID_META) from None
    if cfg.env.observation.mode != POLICY_KINDS[policy]:
        raise _bad(
            path,
            "patrol_config.obs_mode",
            f"{cfg.env.observation.mode!r} does not match policy={policy!r} "
            f"(which is trained on obs_mode={POLICY_KINDS[policy]!r})",
            _VALID_META,
        )
    if policy == "graph" and cfg.env.observation.max_vertices is None:
        raise _bad(
            path,
            "patrol_config.max_vertices",
            "null, but a graph model's network is sized by its training padding",
            _VALID_META,
        )
    view = data.get("view", {})
    for key in ("robot_id", "average_reward"):
        if key in view and not isinstance(view[key], bool):
            raise _bad(path, f"view.{key}", f"is {_short(view[key])}, not true/false", _VALID_META)
    if "maps" in view and not isinstance(view["maps"], list):
        raise _bad(path, "view.maps", f"is {_short(view['maps'])}, not a list", _VALID_META)
    kwargs = data.get("ppo", {}).get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        raise _bad(path, "ppo.policy_kwargs", f"is {_short(kwargs)}, not an object", _VALID_META)
    return data


def check_layout(version: Any, path: Path | str) -> None:
    """A :class:`ModelError` unless ``version`` (``env_config.json``'s
    ``observation_layout``) is the observation layout this patrol_env writes: a model trained
    on another layout would read its inputs in the wrong places."""
    from patrol_env.encode import LAYOUT_VERSION

    if type(version) is not int:
        raise _bad(path, LAYOUT_KEY, f"is {_short(version)}, not an integer version", _VALID_META)
    if version != LAYOUT_VERSION:
        raise _bad(
            path,
            LAYOUT_KEY,
            f"the model was trained on observation layout version {version}, but this "
            f"patrol_env writes version {LAYOUT_VERSION} (patrol_env.encode): its inputs would "
            f"be read in the wrong places; use the patrol_env release it was trained with, or "
            f"retrain it",
            f"{LAYOUT_KEY}: {LAYOUT_VERSION}",
        )


def read_meta_file(path: Path) -> dict[str, Any]:
    """The checked contents of the ``env_config.json`` at ``path`` (:func:`check_meta`)."""
    if not path.is_file():
        raise _bad(
            path,
            "file",
            "missing (every model folder needs the env config beside model.zip; "
            "agents.save_env_config writes it for a model trained with plain MaskablePPO)",
            _VALID_META,
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise _bad(path, "text", f"not UTF-8 ({exc.reason})", _VALID_META) from None
    except json.JSONDecodeError as exc:
        raise _bad(
            path, f"line {exc.lineno} column {exc.colno}", f"not JSON ({exc.msg})", _VALID_META
        ) from None
    except RecursionError:
        raise _bad(path, "top level", "nested too deeply", _VALID_META) from None
    return check_meta(data, path)


# ---- model.zip ------------------------------------------------------------------------------
def _member(z: zipfile.ZipFile, zip_path: Path, name: str) -> bytes:
    try:
        info = z.getinfo(name)
    except KeyError:
        raise _bad(zip_path, name, "member missing", _VALID_ZIP) from None
    if info.file_size > MAX_MEMBER_BYTES:
        raise _bad(
            zip_path, name, f"{info.file_size} bytes (at most {MAX_MEMBER_BYTES})", _VALID_ZIP
        )
    try:
        return z.read(name)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
        raise _bad(
            zip_path, name, f"unreadable ({type(exc).__name__}: {exc})", _VALID_ZIP
        ) from None
    except Exception as exc:  # zlib.error and friends from a damaged member
        raise _bad(
            zip_path, name, f"unreadable ({type(exc).__name__}: {exc})", _VALID_ZIP
        ) from None


def read_archive(zip_path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the ``data`` member as JSON, the ``policy.pth`` state dict) of a ``model.zip``, read
    without unpickling anything (:class:`ModelError` for any defect)."""
    import torch

    if not zip_path.is_file():
        raise _bad(zip_path, "file", "missing", _VALID_ZIP)
    try:
        z = zipfile.ZipFile(zip_path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
        raise _bad(zip_path, "archive", f"not a zip file ({exc})", _VALID_ZIP) from None
    with z:
        raw = _member(z, zip_path, DATA_MEMBER)
        weights = _member(z, zip_path, WEIGHTS_MEMBER)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise _bad(zip_path, DATA_MEMBER, f"not JSON ({exc})"[:300], _VALID_ZIP) from None
    if not isinstance(data, dict):
        raise _bad(zip_path, DATA_MEMBER, f"is {type(data).__name__}, not an object", _VALID_ZIP)
    try:
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError (refused code), RuntimeError (damaged file), ...
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise _bad(
            zip_path,
            WEIGHTS_MEMBER,
            f"not a weights file torch reads without running code ({type(exc).__name__}: "
            f"{first[:200]})",
            _VALID_ZIP,
        ) from None
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise _bad(zip_path, WEIGHTS_MEMBER, "not a mapping of names to tensors", _VALID_ZIP)
    for k, v in state.items():
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            raise _bad(
                zip_path, f"{WEIGHTS_MEMBER}: {k}", "holds NaN or infinite values", _VALID_ZIP
            )
    return data, state


def _has_serialized(value: Any) -> bool:
    if isinstance(value, dict):
        return ":serialized:" in value or any(_has_serialized(v) for v in value.values())
    if isinstance(value, list):
        return any(_has_serialized(v) for v in value)
    return False


def policy_kwargs(meta: dict[str, Any], data: dict[str, Any], meta_path, zip_path) -> dict:
    """The network's keyword arguments: ``env_config.json``'s ``ppo.policy_kwargs``, else the
    zip's ``data.policy_kwargs`` when it is plain JSON; ``activation_fn`` names a torch.nn
    class (:data:`ACTIVATIONS`).  A pickled entry in the zip's kwargs that the env config
    does not give is refused (it may change the network)."""
    import torch

    given = meta.get("ppo", {}).get("policy_kwargs")
    saved = data.get("policy_kwargs", {})
    mappo = meta.get("mappo", {})
    if given is None and meta.get("policy") in ("mlp", "flat") and "hidden" in mappo:
        h = mappo["hidden"]  # MAPPO's flat actor: two Tanh layers of 4 * hidden
        if not isinstance(h, int) or isinstance(h, bool) or not 1 <= h <= 4096:
            raise _bad(meta_path, "mappo.hidden", f"{_short(h)}", "an integer in [1, 4096]")
        given = {"net_arch": {"pi": [4 * h, 4 * h], "vf": [4 * h, 4 * h]}, "activation_fn": "Tanh"}
    if given is None:
        given, where, path = saved, f"{DATA_MEMBER}.policy_kwargs", zip_path
        if not isinstance(saved, dict) or _has_serialized(saved):
            # SB3 pickles the whole dict when a value is not JSON (e.g. an activation class)
            raise _bad(
                meta_path,
                "ppo.policy_kwargs",
                "missing, and the model's own policy_kwargs are pickled (not read: "
                "unpickling runs code); give them in env_config.json "
                "(agents.save_env_config(..., policy_kwargs=...); activation_fn as a name, "
                f"one of {', '.join(ACTIVATIONS)})",
                _VALID_META,
            )
    else:
        where, path = "ppo.policy_kwargs", meta_path
    kw = dict(given)
    act = kw.get("activation_fn")
    if act is not None:
        if not isinstance(act, str) or act not in ACTIVATIONS:
            raise _bad(
                path,
                f"{where}.activation_fn",
                f"{_short(act)} is not one of {', '.join(ACTIVATIONS)}",
                _VALID_META,
            )
        kw["activation_fn"] = getattr(torch.nn, act)
    return kw


# ---- the model ------------------------------------------------------------------------------
@dataclass
class SavedModel:
    """A model rebuilt from its folder: the acting network (evaluation mode) and the spaces and
    keyword arguments it was built with; ``meta`` is the checked ``env_config.json``."""

    policy: Any
    observation_space: Any
    action_space: Any
    policy_kwargs: dict[str, Any]
    meta: dict[str, Any]
    path: Path


def training_spaces(meta: dict[str, Any], meta_path: Path):
    """(observation space, action space) of the decision view the model was trained on,
    rebuilt from ``patrol_config`` (and ``view.robot_id`` for the flat observation)."""
    import numpy as np
    from gymnasium import spaces

    import patrol_env
    from patrol_env.config import PatrolConfig

    cfg = PatrolConfig.from_dict(meta["patrol_config"])
    try:
        env = patrol_env.make(cfg.world.map, config=cfg)
    except (ValueError, TypeError) as exc:  # MapError, ConfigError: the map or a vertex id
        raise _bad(meta_path, "patrol_config", str(exc), _VALID_META) from None
    agent = env.possible_agents[0]
    obs = env.observation_space(agent)["observation"]
    act = env.action_space(agent)
    env.close()
    if cfg.env.observation.mode != "graph" and meta.get("view", {}).get("robot_id", False):
        n = cfg.world.n_robots
        obs = spaces.Box(
            np.concatenate([obs.low, np.zeros(n, np.float32)]),
            np.concatenate([obs.high, np.ones(n, np.float32)]),
            dtype=np.float32,
        )
    return obs, act


def policy_class(meta: dict[str, Any]):
    """The network class of ``meta["policy"]`` (the project's registry of policies)."""
    if meta.get("policy", "mlp") == "graph":
        from agents.graph_policy import GraphPolicy

        return GraphPolicy
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy

    return MaskableActorCriticPolicy


def _mismatch(expected: dict, state: dict) -> str | None:
    missing = [k for k in expected if k not in state]
    extra = [k for k in state if k not in expected]
    shapes = [
        f"{k} {tuple(state[k].shape)} (expected {tuple(v.shape)})"
        for k, v in expected.items()
        if k in state and tuple(state[k].shape) != tuple(v.shape)
    ]
    parts = []
    if missing:
        parts.append(f"{len(missing)} tensor(s) missing, e.g. {missing[0]}")
    if extra:
        parts.append(f"{len(extra)} unexpected tensor(s), e.g. {extra[0]}")
    if shapes:
        parts.append(f"{len(shapes)} of another shape, e.g. {shapes[0]}")
    return "; ".join(parts) or None


def load_model(zip_path: Path, meta_path: Path, meta: dict[str, Any] | None = None) -> SavedModel:
    """The model of ``zip_path`` with its env config ``meta_path`` (already read: ``meta``),
    rebuilt without unpickling (module doc)."""
    if meta is None:
        meta = read_meta_file(meta_path)
    data, state = read_archive(zip_path)
    obs_space, act_space = training_spaces(meta, meta_path)
    kwargs = policy_kwargs(meta, data, meta_path, zip_path)
    cls = policy_class(meta)
    held = sum(int(v.numel()) for v in state.values())
    least = _least_parameters(meta, kwargs, obs_space)
    if least > held:  # refused before a network larger than the weights is allocated
        raise _bad(
            zip_path,
            WEIGHTS_MEMBER,
            f"holds {held} weights, but the network {meta_path.name} describes has at least "
            f"{least} ({_short(kwargs)})",
            "the weights of the network its env_config.json describes",
        )
    try:
        policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
    except Exception as exc:  # an unknown keyword or a bad value for the network
        first = (str(exc).strip().splitlines() or [""])[0]
        raise _bad(
            meta_path,
            "ppo.policy_kwargs",
            f"{_short(meta.get('ppo', {}).get('policy_kwargs', data.get('policy_kwargs')))} "
            f"does not build a {cls.__name__} ({type(exc).__name__}: {first})"[:400],
            _VALID_META,
        ) from None
    wrong = _mismatch(policy.state_dict(), state)
    if wrong:
        raise _bad(
            zip_path,
            WEIGHTS_MEMBER,
            f"the weights do not fit the network {meta_path.name} describes "
            f"({cls.__name__} for {meta.get('policy', 'mlp')} observations of "
            f"{_space_text(obs_space)}): {wrong}",
            "the weights of the network its env_config.json describes",
        )
    policy.load_state_dict(state, strict=True)
    policy.set_training_mode(False)
    return SavedModel(policy, obs_space, act_space, kwargs, meta, zip_path)


def _int(value: Any) -> int:
    """``value`` if it is a plain positive int, else 0 (the constructor judges it)."""
    return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 else 0


def _least_parameters(meta: dict[str, Any], kwargs: dict[str, Any], obs_space) -> int:
    """A lower bound on the parameter count of the network ``kwargs`` describe (its square
    and chained layers), to refuse a config that describes a network larger than its weights
    before building it."""
    if meta.get("policy", "mlp") == "graph":
        ext = kwargs.get("features_extractor_kwargs", {})
        ext = ext if isinstance(ext, dict) else {}
        h, rounds = _int(ext.get("hidden", 32)), _int(ext.get("rounds", 3))
        return 3 * rounds * h * h + 3 * h * h
    arch = kwargs.get("net_arch", [64, 64])
    nets = list(arch.values()) if isinstance(arch, dict) else [arch]
    prev0 = int(np.prod(getattr(obs_space, "shape", None) or (0,)))
    total = 0
    for net in nets:
        prev = prev0
        for w in net if isinstance(net, list) else []:
            total += prev * _int(w)
            prev = _int(w)
    return total


def _space_text(space) -> str:
    shape = getattr(space, "shape", None)
    if shape:
        return f"shape {tuple(shape)}"
    try:
        return f"{space['nodes'].shape[0]} vertices"
    except (KeyError, TypeError, AttributeError):
        return str(space)


__all__ = [
    "META_FILE",
    "MODEL_FILE",
    "ModelError",
    "SavedModel",
    "check_meta",
    "load_model",
    "read_archive",
    "read_meta_file",
]
