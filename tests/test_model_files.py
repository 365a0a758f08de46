"""A model folder's files are checked when a model is loaded: every defect of ``env_config.json``
or ``model.zip`` is one ``ModelError`` line naming the file and the field, the same through the
policy registry, ``evaluate``, ``patrol-env run`` / ``evaluate`` and a study; a model trained with
plain MaskablePPO becomes loadable with ``agents.save_env_config``; and fuzzed files either load
or raise that error (no other exception, no hang, no silently coerced value)."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("sb3_contrib")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import patrol_env  # noqa: E402
from agents import ModelError, PatrolDecisionEnv, load_policy, save_env_config  # noqa: E402
from agents.evaluate import compare, eval_config  # noqa: E402
from agents.policy import LearnedPolicy  # noqa: E402
from patrol_env.cli import main as cli_main  # noqa: E402
from patrol_env.encode import LAYOUT_VERSION  # noqa: E402
from patrol_env.policies import resolve_policy  # noqa: E402
from patrol_env.study import StudyError, StudySpec  # noqa: E402

GRAPH_ROS = Path(__file__).resolve().parent.parent / "examples" / "models" / "graph_ros"
META = "env_config.json"


def rezip(d: Path, drop: tuple[str, ...] = (), replace: dict[str, bytes] | None = None) -> None:
    """Rewrite ``d/model.zip`` without the members ``drop`` and with ``replace``'s contents."""
    with zipfile.ZipFile(d / "model.zip") as z:
        members = {n: z.read(n) for n in z.namelist() if n not in drop}
    members.update(replace or {})
    with zipfile.ZipFile(d / "model.zip", "w") as z:
        for n, b in members.items():
            z.writestr(n, b)


def set_meta(d: Path, text: str) -> None:
    (d / META).write_text(text)


def edit_meta(d: Path, fn) -> None:
    meta = json.loads((d / META).read_text())
    fn(meta)
    set_meta(d, json.dumps(meta))


def nan_weights(d: Path) -> bytes:
    """The folder's weights with one value NaN, as torch.save writes them."""
    import io

    import torch

    with zipfile.ZipFile(d / "model.zip") as z:
        state = torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True)
    k = next(iter(state))
    state[k].view(-1)[0] = float("nan")
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()


#: defect name -> (how to make it in a copy of graph_ros, the file, the field named)
DEFECTS = {
    "list": (lambda d: set_meta(d, "[1, 2]"), META, "top level"),
    "null": (lambda d: set_meta(d, "null"), META, "top level"),
    "view_list": (lambda d: edit_meta(d, lambda m: m.update(view=[1])), META, "view"),
    "truncated": (
        lambda d: set_meta(d, (d / META).read_text()[:200]),
        META,
        r"line \d+ column \d+",
    ),
    "empty": (lambda d: set_meta(d, ""), META, "line 1 column 1"),
    "no_meta": (lambda d: (d / META).unlink(), META, "file"),
    "robot_id_int": (
        lambda d: edit_meta(d, lambda m: m["view"].update(robot_id=1)),
        META,
        "view.robot_id",
    ),
    "layout_version": (
        lambda d: edit_meta(d, lambda m: m.update(observation_layout=99)),
        META,
        "observation_layout: the model was trained on observation layout version 99",
    ),
    "layout_not_int": (
        lambda d: edit_meta(d, lambda m: m.update(observation_layout="1")),
        META,
        "observation_layout: is '1', not an integer",
    ),
    "policy_kind": (lambda d: edit_meta(d, lambda m: m.update(policy="cnn")), META, "policy"),
    "bad_config": (
        lambda d: edit_meta(d, lambda m: m["patrol_config"].update(n_robots="eight")),
        META,
        "patrol_config",
    ),
    "unknown_map": (
        lambda d: edit_meta(d, lambda m: m["patrol_config"].update(map="no_such_map")),
        META,
        "patrol_config",
    ),
    "obs_mode": (
        lambda d: edit_meta(d, lambda m: m["patrol_config"].update(obs_mode="flat")),
        META,
        "patrol_config.obs_mode",
    ),
    "kwargs_shapes": (
        lambda d: edit_meta(
            d, lambda m: m["ppo"]["policy_kwargs"]["features_extractor_kwargs"].update(hidden=16)
        ),
        "model.zip",
        "policy.pth: the weights do not fit",
    ),
    "kwargs_huge": (
        lambda d: edit_meta(
            d, lambda m: m["ppo"]["policy_kwargs"]["features_extractor_kwargs"].update(hidden=10**6)
        ),
        "model.zip",
        "policy.pth: holds \\d+ weights, but the network env_config.json describes has at least",
    ),
    "nan_weights": (lambda d: rezip(d, replace={"policy.pth": nan_weights(d)}), "model.zip", "NaN"),
    "kwargs_unknown": (
        lambda d: edit_meta(d, lambda m: m["ppo"]["policy_kwargs"].update(colour="red")),
        META,
        "ppo.policy_kwargs",
    ),
    "no_data": (lambda d: rezip(d, drop=("data",)), "model.zip", "data: member missing"),
    "no_weights": (
        lambda d: rezip(d, drop=("policy.pth",)),
        "model.zip",
        "policy.pth: member missing",
    ),
    "data_not_json": (
        lambda d: rezip(d, replace={"data": b"{not json"}),
        "model.zip",
        "data: not JSON",
    ),
    "weights_garbage": (
        lambda d: rezip(d, replace={"policy.pth": b"\x00" * 64}),
        "model.zip",
        "policy.pth",
    ),
    "not_a_zip": (
        lambda d: (d / "model.zip").write_bytes(b"PK\x03\x04 truncated"),
        "model.zip",
        "archive: not a zip file",
    ),
    "no_zip": (lambda d: (d / "model.zip").unlink(), "graph_ros", "no trained model"),
}


@pytest.fixture(params=sorted(DEFECTS))
def broken(request, tmp_path):
    """A copy of graph_ros with one defect; (folder, file named, field pattern)."""
    make, file, field = DEFECTS[request.param]
    d = tmp_path / "graph_ros"
    shutil.copytree(GRAPH_ROS, d)
    make(d)
    return d, file, field


def _one_line(text: str, file: str, field: str) -> None:
    import re

    assert "\n" not in text.strip(), text
    assert file in text and re.search(field, text), text
    assert "Traceback" not in text


def test_each_defect_is_one_model_error_line_everywhere(broken, capsys):
    """Registry, evaluate, ``patrol-env run`` and ``evaluate``, and a study: the same one-line
    error naming the file and the field."""
    d, file, field = broken
    with pytest.raises(ModelError) as e:
        resolve_policy(f"ppo:{d}")
    _one_line(str(e.value), file, field)
    assert "a valid file holds" in str(e.value) or "no trained model" in str(e.value)
    with pytest.raises(ModelError) as e:
        compare(str(d), seeds=[0], baselines=["RAND"], duration=30.0)
    _one_line(str(e.value), file, field)
    for argv in (
        ["run", "--alg", f"ppo:{d}", "--duration", "30"],
        ["evaluate", str(d), "--seeds", "1", "--duration", "30", "--baselines", "RAND", "--quiet"],
    ):
        capsys.readouterr()
        assert cli_main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"patrol-env {argv[0]}: error: ")
        _one_line(err, file, field)
    with pytest.raises(StudyError) as e:
        StudySpec(algorithms=(f"mappo:{d}",), config={"duration": 30.0}).jobs()
    _one_line(str(e.value), file, field)


# ---- a model trained with plain MaskablePPO -------------------------------------------------
@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """MaskablePPO("MlpPolicy") trained briefly on the decision view of ring with 2 robots and
    ReLU activations, saved as SB3 saves it (no env config)."""
    import torch
    from sb3_contrib import MaskablePPO

    env = PatrolDecisionEnv("ring", n_robots=2, duration=200.0)
    kwargs = {"net_arch": [16], "activation_fn": torch.nn.ReLU}
    model = MaskablePPO(
        "MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu", policy_kwargs=kwargs
    )
    model.learn(64)
    d = tmp_path_factory.mktemp("plain")
    model.save(str(d / "model.zip"))
    return d, env


def test_save_env_config_makes_a_plain_maskableppo_model_evaluable(plain):
    """Without an env config the model is refused (naming the file); ``save_env_config``
    refuses too while the pickled ``activation_fn`` is not given (nothing written), then
    writes it with the kwargs as JSON; the model then evaluates and acts exactly as SB3's own
    loader makes it act."""
    from sb3_contrib import MaskablePPO

    d, env = plain
    with pytest.raises(ModelError, match=r"env_config\.json: file: missing.*save_env_config"):
        load_policy("ppo", d)
    with pytest.raises(ModelError, match=r"ppo\.policy_kwargs: missing.*pickled.*activation_fn"):
        save_env_config(d, env)
    assert not (d / META).exists()
    path = save_env_config(d, env, policy_kwargs={"net_arch": [16], "activation_fn": "ReLU"})
    written = json.loads(path.read_text())
    assert path == d / META and written["policy"] == "mlp"
    assert written["observation_layout"] == LAYOUT_VERSION  # checked when loaded
    out = compare(str(d), seeds=[0], baselines=["RAND"], duration=100.0, name="M")
    assert out["M"][0]["decisions"] > 0
    safe = load_policy("ppo", d)
    old = LearnedPolicy(MaskablePPO.load(str(d / "model.zip"), device="cpu"))
    cfg = eval_config(str(d))[1]
    runs = [patrol_env.rollout(patrol_env.make("ring", config=cfg), p, seed=3) for p in (safe, old)]
    keep = ("distance", "decisions", "avg_idleness", "time_avg_idleness")
    assert {k: runs[0][k] for k in keep} == {k: runs[1][k] for k in keep}


def test_save_env_config_refuses_a_config_that_does_not_fit_the_weights(plain, tmp_path):
    """The env config of another map gives observations of another size: refused, naming
    the weights and the shapes, and nothing is written."""
    d = tmp_path / "m"
    d.mkdir()
    shutil.copy(plain[0] / "model.zip", d / "model.zip")
    other = PatrolDecisionEnv("office", n_robots=2, duration=200.0)
    with pytest.raises(ModelError, match=r"policy\.pth: the weights do not fit.*shape"):
        save_env_config(d, other, policy_kwargs={"net_arch": [16], "activation_fn": "ReLU"})
    assert not (d / META).exists()
    with pytest.raises(ModelError, match="activation_fn.*not one of"):
        save_env_config(d, plain[1], policy_kwargs={"activation_fn": "os.system"})
    with pytest.raises(TypeError, match="PatrolDecisionEnv or a PatrolConfig"):
        save_env_config(d, "ring")


# ---- fuzzing --------------------------------------------------------------------------------
#: hostile JSON values for a field
VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.integers(-3, 50), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)
FIELDS = st.sampled_from(
    [
        (),
        ("policy",),
        ("algorithm",),
        ("view",),
        ("view", "robot_id"),
        ("view", "maps"),
        ("ppo",),
        ("ppo", "policy_kwargs"),
        ("ppo", "policy_kwargs", "features_extractor_kwargs"),
        ("ppo", "policy_kwargs", "features_extractor_kwargs", "hidden"),
        ("ppo", "policy_kwargs", "net_arch"),
        ("patrol_config",),
        ("patrol_config", "map"),
        ("patrol_config", "n_robots"),
        ("patrol_config", "max_vertices"),
        ("patrol_config", "obs_mode"),
        ("patrol_config", "obs_visit_stats"),
        ("patrol_config", "action_mode"),
        ("patrol_config", "idleness_scale"),
        ("patrol_config", "start_vertices"),
    ]
)


def load_or_model_error(d: Path) -> LearnedPolicy | None:
    """The policy, or None for a ModelError of one line naming a file of the folder; any other
    exception propagates (the test fails)."""
    try:
        pol = load_policy("ppo", d)
    except ModelError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(d) in msg, msg
        return None
    return pol


def _accepted_oracle(pol: LearnedPolicy, meta: dict) -> None:
    """An accepted config was well-formed: its values are the ones the policy uses, unchanged."""
    view = meta.get("view", {})
    assert type(view.get("robot_id", False)) is bool and pol.robot_id == view.get("robot_id", False)
    cfg = meta["patrol_config"]
    assert pol.action_mode == cfg.get("action_mode", "neighbors")
    assert isinstance(meta.get("policy", "mlp"), str)


@pytest.mark.slow
@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    edits=st.lists(st.tuples(FIELDS, VALUES), min_size=1, max_size=3),
    cut=st.one_of(st.none(), st.integers(0, 4000)),
)
def test_fuzzed_env_configs_load_or_raise_model_error(tmp_path_factory, edits, cut):
    """1-3 fields of graph_ros's env config set to hostile values (and maybe the text cut):
    the model loads and is well-formed, or one ModelError line."""
    d = tmp_path_factory.mktemp("fz") / "m"
    shutil.copytree(GRAPH_ROS, d)
    meta = json.loads((d / META).read_text())
    for path, value in edits:
        if not path:
            meta = value
            continue
        node = meta
        for k in path[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node[path[-1]] = value
    text = json.dumps(meta)
    if cut is not None:
        text = text[:cut]
    set_meta(d, text)
    pol = load_or_model_error(d)
    if pol is not None:
        _accepted_oracle(pol, json.loads(text))


@pytest.mark.slow
@settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    member=st.sampled_from(["data", "policy.pth", "whole"]),
    how=st.sampled_from(["drop", "truncate", "flip", "json"]),
    at=st.integers(0, 10**6),
    value=VALUES,
)
def test_fuzzed_model_zips_load_or_raise_model_error(tmp_path_factory, member, how, at, value):
    """A member of the zip dropped, truncated, a byte flipped or replaced by hostile JSON (or
    the whole archive truncated / flipped): loads, or one ModelError line."""
    d = tmp_path_factory.mktemp("fz") / "m"
    shutil.copytree(GRAPH_ROS, d)
    zpath = d / "model.zip"
    if member == "whole":
        raw = bytearray(zpath.read_bytes())
        if how in ("truncate", "drop"):
            raw = raw[: at % len(raw)]
        elif how == "flip":
            raw[at % len(raw)] ^= 0xFF
        else:
            raw = bytearray(json.dumps(value).encode())
        zpath.write_bytes(bytes(raw))
    else:
        with zipfile.ZipFile(zpath) as z:
            blob = bytearray(z.read(member))
        if how == "drop":
            rezip(d, drop=(member,))
        elif how == "truncate":
            rezip(d, replace={member: bytes(blob[: at % len(blob)])})
        elif how == "flip":
            blob[at % len(blob)] ^= 0xFF
            rezip(d, replace={member: bytes(blob)})
        else:
            rezip(d, replace={member: json.dumps(value).encode()})
    load_or_model_error(d)
