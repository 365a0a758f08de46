"""Loading a shared model runs none of its code: the pickled entries of a ``model.zip`` are never
decoded (evaluation, study, ``run --alg ppo:DIR``, the policy registry), the shipped models act
exactly as stable-baselines3's own (unpickling) loader makes them act, and continuing training
from a zip, the one path that unpickles, needs ``trust_model``."""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("sb3_contrib")
import torch  # noqa: E402

import patrol_env  # noqa: E402
from agents import ModelError, load_policy  # noqa: E402
from agents.evaluate import compare  # noqa: E402
from agents.policy import LearnedPolicy, read_meta  # noqa: E402
from patrol_env.cli import main as cli_main  # noqa: E402
from patrol_env.policies import resolve_policy  # noqa: E402

MODELS_DIR = Path(__file__).resolve().parent.parent / "examples" / "models"
SHIPPED = sorted(p for p in MODELS_DIR.iterdir() if (p / "model.zip").is_file())
GRAPH_ROS = MODELS_DIR / "graph_ros"


def serialized_keys(zip_path: Path) -> list[str]:
    """The entries of a zip's ``data`` member that SB3 stores as cloudpickle."""
    data = json.loads(zipfile.ZipFile(zip_path).read("data"))
    return sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)


#: every pickled entry of the shipped models (the graph models hold the most), and
#: ``policy_kwargs``, which SB3 pickles when a value is not JSON (an activation class)
KEYS = sorted(set().union(*(serialized_keys(p / "model.zip") for p in SHIPPED), {"policy_kwargs"}))


class Touch:
    """Unpickles to ``os.mkdir(path)``: unpickling it creates the marker (a folder)."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (os.mkdir, (self.path,))


def poison(src: Path, dst: Path, keys: list[str], weights: bool = False) -> dict[str, Path]:
    """A copy of model folder ``src`` at ``dst`` whose ``data`` entries ``keys`` are pickles
    that create a marker file each (and, with ``weights``, whose ``policy.optimizer.pth`` and
    ``pytorch_variables.pth`` are such pickles too); returns entry -> marker path."""
    shutil.copytree(src, dst)
    markers = {k: dst.parent / f"{dst.name}.{k}.marker" for k in keys}
    zpath = dst / "model.zip"
    with zipfile.ZipFile(zpath) as z:
        members = {n: z.read(n) for n in z.namelist()}
    data = json.loads(members["data"])
    for k, marker in markers.items():
        blob = base64.b64encode(pickle.dumps(Touch(marker))).decode()
        data[k] = {":type:": data[k].get(":type:", "<class 'dict'>"), ":serialized:": blob}
    members["data"] = json.dumps(data).encode()
    if weights:
        for name in ("policy.optimizer.pth", "pytorch_variables.pth"):
            markers[name] = dst.parent / f"{dst.name}.{name}.marker"
            members[name] = pickle.dumps(Touch(markers[name]))
    with zipfile.ZipFile(zpath, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    return markers


@pytest.fixture(scope="module")
def poisoned(tmp_path_factory):
    """graph_ros with every pickled entry (and the unread weight files) replaced by a marker
    pickle."""
    d = tmp_path_factory.mktemp("evil") / "graph_ros"
    return d, poison(GRAPH_ROS, d, KEYS, weights=True)


def test_the_shipped_models_hold_the_pickled_entries_this_file_poisons():
    """The poisoned keys are the ones SB3 writes (read from the zips, not typed in)."""
    assert len(SHIPPED) == 10
    assert {
        "policy_class",
        "observation_space",
        "action_space",
        "lr_schedule",
        "clip_range",
    } <= set(KEYS)
    assert set(serialized_keys(GRAPH_ROS / "model.zip")) == set(KEYS) - {"policy_kwargs"}


def test_the_marker_pickles_do_run_under_the_unsafe_loader(tmp_path):
    """The poison works: SB3's own loader, which unpickles, creates every entry's marker (so the
    tests below that see no marker are not vacuous)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    markers = poison(GRAPH_ROS, tmp_path / "m", KEYS)
    load_from_zip_file(str(tmp_path / "m" / "model.zip"), device="cpu")
    assert all(m.exists() for m in markers.values())


@pytest.mark.parametrize("key", KEYS)
def test_the_registry_reads_no_pickled_entry(tmp_path, key):
    """Each pickled entry on its own: ``resolve_policy("ppo:DIR")`` loads the model, runs it, and
    the entry's code never runs."""
    markers = poison(GRAPH_ROS, tmp_path / "m", [key])
    pol = resolve_policy(f"ppo:{tmp_path / 'm'}")
    env = patrol_env.make("office", n_robots=3, duration=30.0, **pol.env_options)
    assert patrol_env.rollout(env, pol, seed=0)["decisions"] > 0
    assert not markers[key].exists()


def _metrics(summaries):
    skip = {"wall_time", "algorithm"}
    return [{k: v for k, v in s.items() if k not in skip} for s in summaries]


@pytest.mark.slow
def test_evaluate_run_and_study_of_a_poisoned_model_run_no_code(poisoned, tmp_path, capsys):
    """``evaluate`` (compare), ``patrol-env evaluate``, ``patrol-env run --alg ppo:DIR`` and a
    study of the model with every entry poisoned give the clean model's results, and no marker
    appears."""
    from patrol_env.study import StudySpec, load_results, run_study

    d, markers = poisoned
    short = {"duration": 60.0, "seeds": [1], "baselines": ["RAND"], "name": "M"}
    evil, clean = compare(str(d), **short), compare(str(GRAPH_ROS), **short)
    assert _metrics(evil["M"]) == _metrics(clean["M"]) and evil["M"][0]["decisions"] > 0
    assert _metrics(evil["RAND"]) == _metrics(clean["RAND"])
    args = ["evaluate", str(d), "--seeds", "1", "--duration", "60", "--baselines", "RAND"]
    assert cli_main(args) == 0
    assert cli_main(["run", "--alg", f"ppo:{d}", "--duration", "60", "--seed", "1"]) == 0
    assert "PPO graph_ros" in capsys.readouterr().out
    rows = []
    for alg, name in ((f"ppo:{d}", "evil"), (f"ppo:{GRAPH_ROS}", "clean")):
        spec = StudySpec(
            name=name, algorithms=(alg,), seeds=(0,), config={"duration": 60.0, "n_robots": 4}
        )
        run_study(spec, tmp_path / f"{name}.db", workers=1, quiet=True)
        rows.append(load_results(tmp_path / f"{name}.db").iloc[0])
    assert [r["status"] for r in rows] == ["done", "done"]
    assert [r["algorithm"] for r in rows] == ["PPO graph_ros"] * 2
    assert rows[0]["time_avg_idleness"] == rows[1]["time_avg_idleness"]
    assert not [k for k, m in markers.items() if m.exists()]


def test_malicious_weights_are_refused_with_a_model_error(tmp_path):
    """A ``policy.pth`` that is a code-running pickle is refused by ``weights_only=True``: one
    ModelError naming the member, and the code never runs."""
    d = tmp_path / "m"
    shutil.copytree(GRAPH_ROS, d)
    marker = tmp_path / "weights.marker"
    with zipfile.ZipFile(d / "model.zip") as z:
        members = {n: z.read(n) for n in z.namelist()}
    buf = io.BytesIO()
    torch.save({"w": Touch(marker)}, buf)  # a torch checkpoint holding a code-running object
    members["policy.pth"] = buf.getvalue()
    with zipfile.ZipFile(d / "model.zip", "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    with pytest.raises(ModelError, match=r"model\.zip: policy\.pth: .*without running code"):
        load_policy("ppo", d)
    assert not marker.exists()


class Recorder:
    """A team policy that records every action dict of the policy it wraps."""

    def __init__(self, policy) -> None:
        self.policy, self.actions = policy, []
        self.name, self.action_mode = policy.name, policy.action_mode

    def reset(self, env, seed=None):
        self.policy.reset(env, seed)

    def act(self, observations, infos):
        a = self.policy.act(observations, infos)
        self.actions.append(dict(a))
        return a


def unsafe_policy(model_dir: Path) -> LearnedPolicy:
    """The model as the loader before this one made it: SB3's ``MaskablePPO.load`` (trusted
    here: the shipped files)."""
    from sb3_contrib import MaskablePPO

    cfg = read_meta(model_dir)["patrol_config"]
    return LearnedPolicy(
        MaskablePPO.load(str(model_dir / "model.zip"), device="cpu"),
        robot_id=bool(read_meta(model_dir).get("view", {}).get("robot_id", False)),
        action_mode=cfg["action_mode"],
        idleness_scale=cfg["idleness_scale"],
        obs_idleness=cfg.get("obs_idleness", "shared"),
    )


@pytest.mark.slow
@pytest.mark.parametrize("model_dir", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_model_acts_as_the_unpickling_loader_makes_it_act(model_dir):
    """Same weights, and the same action at every decision of episodes on the model's own map
    and team (300 s; seeds 0 and 1 deterministic, seed 0 sampled) as SB3's loader."""
    safe, old = load_policy("ppo", model_dir), unsafe_policy(model_dir)
    a, b = safe.model.policy.state_dict(), old.model.policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert safe.model.observation_space == old.model.observation_space
    assert safe.env_options == old.env_options
    cfg = patrol_env.PatrolConfig.from_dict(read_meta(model_dir)["patrol_config"])
    cfg = cfg.replace(**{**safe.env_options, "duration": 300.0})
    for seed, det in ((0, True), (1, True), (0, False)):
        safe.deterministic = old.deterministic = det
        runs = []
        for pol in (safe, old):
            rec = Recorder(pol)
            s = patrol_env.rollout(patrol_env.make(cfg.map, config=cfg), rec, seed=seed)
            runs.append((rec.actions, _metrics([s])))
        assert runs[0] == runs[1] and len(runs[0][0]) > 10


def test_mappo_models_are_labelled_mappo_and_take_either_kind():
    """``mappo:DIR`` and ``ppo:DIR`` both load a MAPPO model; it is shown as MAPPO, by its
    folder name, and a graph PPO model as PPO."""
    mappo = MODELS_DIR / "mappo_cumberland"
    assert resolve_policy(f"mappo:{mappo}").name == "MAPPO mappo_cumberland"
    assert resolve_policy(f"ppo:{mappo}").name == "MAPPO mappo_cumberland"
    assert resolve_policy(f"mappo:{GRAPH_ROS}").name == "PPO graph_ros"
    with pytest.raises(ValueError, match="known: ppo, maskable_ppo, mappo"):
        resolve_policy(f"dqn:{GRAPH_ROS}")


def test_model_labels_grow_until_folders_are_told_apart(tmp_path):
    """Two models in folders of the same name get labels with their parent folder."""
    from patrol_env.policies import model_labels

    for parent in ("a", "b"):
        shutil.copytree(GRAPH_ROS, tmp_path / parent / "graph_ros")
    specs = [f"ppo:{tmp_path / 'a' / 'graph_ros'}", f"ppo:{tmp_path / 'b' / 'graph_ros'}"]
    assert model_labels(specs) == ["PPO a/graph_ros", "PPO b/graph_ros"]
    assert model_labels([specs[0], f"ppo:{GRAPH_ROS}"]) == [
        "PPO a/graph_ros",
        "PPO models/graph_ros",
    ]
    assert model_labels([specs[0], f"mappo:{MODELS_DIR / 'mappo_cumberland'}"]) == [
        "PPO graph_ros",
        "MAPPO mappo_cumberland",
    ]


def test_continuing_training_from_a_zip_needs_trust_model(poisoned, tmp_path):
    """``init_model`` with the env's observation space continues the saved optimizer state,
    which SB3 unpickles: refused without ``trust_model`` (the error says why), before anything
    is written and without running the poisoned model's code."""
    from agents.train import TrainConfig, train

    d, markers = poisoned
    meta = read_meta(GRAPH_ROS)["patrol_config"]
    cfg = TrainConfig(
        map="office",
        n_robots=8,
        policy="graph",
        max_vertices=40,
        env_options={"fidelity": meta["fidelity"]},
        timesteps=64,
        init_model=str(d),
    )
    out = tmp_path / "out"
    with pytest.raises(ModelError, match="pickle.*--trust-model"):
        train(cfg, out, progress=False)
    assert not out.exists() or not any(out.iterdir())
    assert not [k for k, m in markers.items() if m.exists()]
