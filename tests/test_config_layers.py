"""The config layers (docs/architecture.md, "Config layers"): the flat PatrolConfig derives a
WorldConfig, all the simulator reads, and an EnvConfig it never sees; renamed options load
under their former names, and errors name the option as written."""

from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import patrol_env
from patrol_env.cliargs import parse_set
from patrol_env.config import ConfigError, PatrolConfig
from patrol_env.config_layers import ENV_GROUPS, FLAT_TO_LAYER, EnvConfig
from patrol_env.config_legacy import RENAMED
from patrol_env.sim.core import PatrolSim
from patrol_env.sim.world_config import GROUPS, LossModel, WorldConfig
from patrol_env.study.spec import StudySpec

MODELS = sorted(Path(__file__).parents[1].glob("examples/models/*/env_config.json"))
#: a value of each renamed option that differs from its default, valid with fidelity "ros"
RENAMED_VALUES = {"recovery": False, "recovery_time": 60.0, "robot_radius": 0.2}


def _at(cfg: PatrolConfig, place: str):
    obj = cfg
    for part in place.split("."):
        obj = getattr(obj, part)
    return obj


def _flat_names(cls) -> set[str]:
    """Every flat option a layer class holds, through its sub-configs."""
    out = set()
    for f in dataclasses.fields(cls):
        sub = {**GROUPS, **ENV_GROUPS}.get(f.name)
        if sub is not None and f.type in (sub.__name__, sub):
            out |= _flat_names(sub)
        elif f.type == "LossModel":
            kind = f.metadata["flat"].split("_")[0]
            out |= {f"{kind}_loss", f"{kind}_loss_model", f"{kind}_gilbert_elliott"}
        else:
            out.add(f.metadata["flat"])
    return out


def test_every_flat_option_has_one_place_in_one_layer():
    flat = {f.name for f in dataclasses.fields(PatrolConfig)}
    assert set(FLAT_TO_LAYER) == flat
    world, env = _flat_names(WorldConfig), _flat_names(EnvConfig)
    assert world | env == flat and not world & env
    assert {"obs_mode", "action_mode", "reward", "record_series", "idleness_scale"} <= env


@pytest.mark.parametrize("fidelity", ["graph", "ros", "fork", "ros_2014"])
def test_each_place_holds_the_flat_value(fidelity):
    cfg = PatrolConfig(
        fidelity=fidelity,
        noise=0.1,
        failures=[(5.0, 1)],
        failure_recovery_time=30.0,
        exchange_loss=0.25,
        message_channel="agent_loop",
        message_loss_model="gilbert_elliott",
        message_gilbert_elliott=(0.1, 0.9, 0.5, 2.0),
        obs_mode="graph",
        reward="visit",
    )
    for flat, place in FLAT_TO_LAYER.items():
        assert _at(cfg, place) == getattr(cfg, flat), (flat, place)
    comm = cfg.world.comm
    assert comm.exchange_loss == LossModel("bernoulli", 0.25, None)
    assert comm.message_loss == LossModel("gilbert_elliott", 0.0, (0.1, 0.9, 0.5, 2.0))
    assert type(comm.message_loss) is type(comm.exchange_loss)  # one value type, used twice
    assert cfg.world.quorum == cfg.quorum == 7


def test_the_simulator_is_built_from_the_world_config_only():
    """PatrolSim refuses the flat config; the env hands it ``cfg.world``, which is the same for
    two configs that differ only in env options, and the episodes are the same."""
    g = patrol_env.resolve_map("office")
    cfg = PatrolConfig(n_robots=3, duration=300.0)
    with pytest.raises(TypeError, match="WorldConfig"):
        PatrolSim(g, cfg, (0, 1, 2), None)
    other = cfg.replace(
        obs_mode="graph", reward="visit", reward_f_weight=2.0, invalid_action="raise"
    )
    assert other.world == cfg.world and other.env != cfg.env
    envs = [patrol_env.make("office", config=c) for c in (cfg, other)]
    assert all(isinstance(e.sim.cfg, WorldConfig) for e in envs)
    assert envs[0].sim.cfg == envs[1].sim.cfg
    logs = []
    for env in envs:
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        while env.agents:
            acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
            obs, *_ = env.step(acts)
        logs.append(list(env.sim.visit_log))
    assert logs[0] == logs[1] and len(logs[0]) > 10


@pytest.mark.parametrize("old", sorted(RENAMED))
def test_a_renamed_option_loads_under_its_former_name(old):
    new, v = RENAMED[old], RENAMED_VALUES[old]
    want = PatrolConfig(fidelity="ros", **{new: v})
    assert getattr(want, new) == v != getattr(PatrolConfig(fidelity="ros"), new)
    assert PatrolConfig(fidelity="ros", **{old: v}) == want
    assert PatrolConfig(fidelity="ros").replace(**{old: v}) == want
    saved = {**want.to_dict()}
    saved[old] = saved.pop(new)
    assert PatrolConfig.from_dict(saved) == want
    assert PatrolConfig.from_json(json.dumps(saved)) == want
    opts = parse_set(["fidelity=ros", f"{old}={json.dumps(v)}"])
    assert patrol_env.make("office", **opts).config == want
    assert new in want.to_dict() and old not in want.to_dict()  # written under today's name


@pytest.mark.parametrize(
    ("old", "bad"), [("recovery", 1), ("recovery_time", 0.0), ("robot_radius", -1.0)]
)
def test_an_error_names_the_option_as_written(old, bad):
    new = RENAMED[old]
    with pytest.raises(ConfigError, match=rf"^PatrolConfig\.{old} \(now {new}\) = "):
        patrol_env.make("office", **{old: bad})
    with pytest.raises(ConfigError, match=rf"^PatrolConfig\.{old} \(now {new}\) = "):
        PatrolConfig.from_dict({old: bad})
    with pytest.raises(ConfigError, match=rf"^PatrolConfig\.{new} = "):
        PatrolConfig(**{new: bad})
    with pytest.raises(ConfigError, match=f"{old} is the former name of {new}"):
        PatrolConfig(**{old: RENAMED_VALUES[old], new: RENAMED_VALUES[old]})


def test_errors_of_grouped_options_name_the_flat_option():
    for kw, name in (
        ({"comm_range": -1.0}, "comm_range"),
        ({"exchange_loss": 2.0}, "exchange_loss"),
        ({"anomaly_appear_rate": -1.0}, "anomaly_appear_rate"),
        ({"interference_distance": 0.0}, "interference_distance"),
    ):
        with pytest.raises(ConfigError, match=rf"^PatrolConfig\.{name} = "):
            PatrolConfig(**kw)


@pytest.mark.parametrize("path", MODELS, ids=[p.parent.name for p in MODELS])
def test_every_saved_model_config_loads_and_round_trips(path):
    saved = json.loads(path.read_text())["patrol_config"]
    cfg = PatrolConfig.from_dict(saved)
    for old, new in RENAMED.items():
        if old in saved:
            assert getattr(cfg, new) == saved[old]
    assert PatrolConfig.from_json(cfg.to_json()) == cfg
    assert PatrolConfig.from_dict(json.loads(cfg.to_json())).world == cfg.world


def test_job_ids_of_stored_studies_do_not_move_with_the_renames():
    """The id was computed by the code before the renames (main at 5a62635), with the
    options under their former names; today's names give the same job."""
    old = {
        "fidelity": "ros",
        "recovery": False,
        "recovery_time": 60.0,
        "failure_rate": 1.0,
        "robot_radius": 0.2,
        "duration": 600.0,
    }
    new = {RENAMED.get(k, k): v for k, v in old.items()}
    for config in (old, new):
        spec = StudySpec(algorithms=("CR",), seeds=(0,), config=config)
        assert spec.jobs()[0].job_id == "0dbfd7aa6a29e81bc15d"
    grid = StudySpec(algorithms=("CR",), seeds=(0,), grid={"recovery_time": (60.0,)})
    assert grid.grid == {"failure_recovery_time": (60.0,), "map": ("office",)}


def test_the_docs_table_places_every_option_where_the_code_does():
    """docs/env.md, "Config layers and former option names": one row per layer group, each
    option listed with its name in the layer."""
    text = (Path(__file__).parents[1] / "docs" / "env.md").read_text()
    rows = {}
    for line in text.splitlines():
        if line.startswith("| `cfg."):
            group, opts = line.strip("|").split("|", 1)
            rows[group.strip().strip("`")[len("cfg.") :]] = opts
    for flat, place in FLAT_TO_LAYER.items():
        group, name = place.rsplit(".", 1)
        if group.endswith("_loss"):  # a LossModel: message_loss.p
            group, name = group.rsplit(".", 1)[0], place.split(".", 2)[2]
        short = f"`{flat}`" if name == flat else f"`{flat}` → `{name}`"
        assert short in rows.get(group, ""), (flat, place)


def test_a_stored_study_column_under_a_former_name_is_read_as_todays_option():
    pd = pytest.importorskip("pandas")
    from patrol_env.study.analysis import config_columns

    df = pd.DataFrame({"cfg_recovery_time": [60.0], "cfg_noise": [0.1]})
    assert dict(config_columns(df)) == {
        "noise": "cfg_noise",
        "failure_recovery_time": "cfg_recovery_time",
    }


def _config_reads(tree):
    """(line, attribute) of every ``cfg.X``, ``config.X``, ``self.cfg.X``, ``sim.cfg.X``."""
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        v = node.value
        if (isinstance(v, ast.Name) and v.id in ("cfg", "config")) or (
            isinstance(v, ast.Attribute) and v.attr == "cfg"
        ):
            yield node.lineno, node.attr


def test_the_simulator_reads_its_config_through_the_layers():
    """Every ``cfg.<name>`` / ``config.<name>`` read in patrol_env/sim is a WorldConfig field
    (a flat option name there would be an AttributeError only when that line runs, e.g. only
    under backend="navground")."""
    allowed = {f.name for f in dataclasses.fields(WorldConfig)} | {"quorum"}
    bad, seen = [], 0
    for path in sorted((Path(__file__).parents[1] / "patrol_env" / "sim").glob("*.py")):
        for line, name in _config_reads(ast.parse(path.read_text())):
            seen += 1
            if name not in allowed:
                bad.append(f"{path.name}:{line}: .{name}")
    assert not bad, "flat option names read on the world config:\n" + "\n".join(bad)
    assert seen > 100  # the scan sees the simulator's reads


#: the env-layer modules that read a PatrolConfig: the parallel env, its reward, the batched env,
#: the observation writers and the decision view
ENV_LAYER_FILES = (
    "patrol_env/env.py",
    "patrol_env/reward.py",
    "patrol_env/batch.py",
    "patrol_env/graph_obs.py",
    "patrol_env/encode/snapshot.py",
    "agents/decision_env.py",
)


def _flat_reads(tree):
    """(line, source) of every read of a flat option on a config: ``cfg.X``, ``config.X`` or
    ``<anything>.config.X`` / ``.cfg.X`` with X a PatrolConfig field."""
    flat = {f.name for f in dataclasses.fields(PatrolConfig)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in flat:
            v = node.value
            if (isinstance(v, ast.Name) and v.id in ("cfg", "config")) or (
                isinstance(v, ast.Attribute) and v.attr in ("cfg", "config")
            ):
                yield node.lineno, ast.unparse(node)


def test_the_env_layer_reads_its_config_through_the_layers():
    """The env, its reward, the batched env, the observation writers and the decision view
    read ``cfg.env`` and ``cfg.world``, never a flat option (which would make the layering a
    facade over the flat object)."""
    root = Path(__file__).parents[1]
    bad = [
        f"{name}:{line}: {src}"
        for name in ENV_LAYER_FILES
        for line, src in _flat_reads(ast.parse((root / name).read_text()))
    ]
    assert not bad, "flat options read in the env layer:\n" + "\n".join(bad)
    # the scan finds such a read where there is one
    assert list(_flat_reads(ast.parse("x = env.config.duration + cfg.reward_f_weight"))) == [
        (1, "env.config.duration"),
        (1, "cfg.reward_f_weight"),
    ]


#: where the package's other modules may read flat options: a function that says why in a
#: comment starting with this marker (it builds or prints the config in the user's option names)
FLAT_MARKER = "# flat options:"


def _package_flat_reads(tree, source: str):
    """(line, function, source) of every flat-option read on a PatrolConfig outside a function
    marked with :data:`FLAT_MARKER`: on ``cfg`` / ``config`` / ``<anything>.cfg`` /
    ``<anything>.config``, or on a name the function assigns a ``PatrolConfig(...)`` /
    ``PatrolConfig.from_dict(...)`` to; a parameter annotated with another type (a
    ``MappoConfig`` named ``cfg``) is not one."""
    flat = {f.name for f in dataclasses.fields(PatrolConfig)}

    def made_here(fn) -> set[str]:
        out = set()
        for node in ast.walk(fn):
            if not isinstance(node, ast.Assign):
                continue
            for target in node.targets:
                pairs = [(target, node.value)]
                if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple):
                    pairs = list(zip(target.elts, node.value.elts))
                for t, v in pairs:
                    if (
                        isinstance(t, ast.Name)
                        and isinstance(v, ast.Call)
                        and ast.unparse(v.func).split(".")[0] == "PatrolConfig"
                    ):
                        out.add(t.id)
        return out

    def other_types(fn) -> set[str]:
        args = fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs
        return {
            a.arg
            for a in args
            if a.annotation is not None and "PatrolConfig" not in ast.unparse(a.annotation)
        }

    def scan(node, configs: set[str], where: str):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if FLAT_MARKER in (ast.get_source_segment(source, child) or ""):
                    continue
                yield from scan(
                    child, (configs | made_here(child)) - other_types(child), child.name
                )
                continue
            if isinstance(child, ast.Attribute) and child.attr in flat:
                v = child.value
                if (isinstance(v, ast.Name) and v.id in configs) or (
                    isinstance(v, ast.Attribute) and v.attr in ("cfg", "config")
                ):
                    yield child.lineno, where, ast.unparse(child)
            yield from scan(child, configs, where)

    yield from scan(tree, {"cfg", "config"}, "<module>")


def _package_modules():
    root = Path(__file__).parents[1]
    for top in ("patrol_env", "baselines", "agents"):
        for path in sorted((root / top).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if rel.startswith("patrol_env/sim/") or rel.startswith("patrol_env/config"):
                continue  # the simulator has its own scan; config*.py builds the layers
            yield rel, path.read_text()


def test_the_package_reads_its_config_through_the_layers():
    """Every module of patrol_env (but the config modules and the simulator, scanned above),
    baselines and agents reads ``cfg.world`` / ``cfg.env`` (the coordination view's
    ``world``), never a flat option, except in a function whose comment says why it needs
    the option as the user wrote it (:data:`FLAT_MARKER`)."""
    bad, marked = [], 0
    for rel, text in _package_modules():
        marked += text.count(FLAT_MARKER)
        for line, fn, src in _package_flat_reads(ast.parse(text), text):
            bad.append(f"{rel}:{line} ({fn}): {src}")
    assert not bad, "flat options read outside the config modules:\n" + "\n".join(bad)
    assert marked == 4  # cli.run_config, cli.setup_lines, evaluation_config, evaluation_setup
    # the scan finds such reads where there are some, and skips what is not a PatrolConfig
    probe = """
def f(env, cfg: MappoConfig):
    base = PatrolConfig(noise=0.1)
    return env.unwrapped.config.action_mode, base.noise, cfg.map, base.world.duration

def g(config):
    return config.duration

def h(cfg):
    # flat options: printed as written
    return cfg.noise
"""
    found = [(fn, src) for _, fn, src in _package_flat_reads(ast.parse(probe), probe)]
    assert found == [
        ("f", "env.unwrapped.config.action_mode"),
        ("f", "base.noise"),
        ("g", "config.duration"),
    ]


def test_the_simulator_never_touches_an_env_layer_field():
    """No module of patrol_env/sim names an option of the env layer as an attribute (the
    recording flags reach the simulator as its constructor's keywords), and a world config
    has none of them, so a read would fail on the first run."""
    env_only = set(_flat_names(EnvConfig)) - {"record_series", "record_trajectories"}
    env_only |= {f.name for f in dataclasses.fields(EnvConfig)}
    assert {"obs_mode", "reward", "reward_f_weight", "idleness_scale", "observation"} <= env_only
    world = PatrolConfig().world
    for name in env_only:
        assert not hasattr(world, name), name
    found = []
    for path in sorted((Path(__file__).parents[1] / "patrol_env" / "sim").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in env_only:
                found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    assert not found, "env-layer fields named in the simulator:\n" + "\n".join(found)
