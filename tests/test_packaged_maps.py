"""The patrolling_sim maps ship with the package: found by name from any folder, in the wheel,
and saved models store map names (never a path into a sibling folder)."""

from __future__ import annotations

import json
from fnmatch import fnmatch
from pathlib import Path

import pytest

import patrol_env
from patrol_env.maps import (
    PACKAGED_MAP_DIR,
    PACKAGED_MAPS,
    locate_map,
    portable_map_spec,
    resolve_map,
    saved_map_spec,
)

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "examples" / "models").glob("*/env_config.json"))


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """A working folder with no ``../shared`` beside it and no ``PATROL_ENV_MAPS``."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    monkeypatch.delenv("PATROL_ENV_MAPS", raising=False)
    return work


def test_the_nine_patrolling_sim_maps_are_packaged_with_their_licence():
    assert PACKAGED_MAPS == (
        "1r5",
        "DIAG_floor1",
        "DIAG_labs",
        "broughton",
        "ctcv",
        "cumberland",
        "example",
        "grid",
        "move_base_arena",
    )
    assert (PACKAGED_MAP_DIR / "params" / "initial_poses.txt").is_file()
    licence = (PACKAGED_MAP_DIR / "LICENSE").read_text()
    assert "Copyright (c) 2014, ISR University of Coimbra." in licence
    assert "BSD" in licence


def test_make_cumberland_works_from_any_folder(elsewhere):
    """By name, with the reference start vertices read from the packaged initial poses."""
    env = patrol_env.make("cumberland", n_robots=8)
    assert env.unwrapped.n_vertices == 40
    assert env.unwrapped.view.start_vertex == (30, 0, 12, 22, 33, 4, 26, 6)
    assert locate_map("cumberland") == PACKAGED_MAP_DIR / "cumberland.graph"


def test_patrol_env_maps_folders_come_before_the_packaged_maps(elsewhere, tmp_path, monkeypatch):
    own = tmp_path / "mine"
    own.mkdir()
    (own / "cumberland.graph").write_text((PACKAGED_MAP_DIR / "grid.graph").read_text())
    monkeypatch.setenv("PATROL_ENV_MAPS", str(own))
    assert locate_map("cumberland") == own / "cumberland.graph"
    assert resolve_map("cumberland").n_vertices == resolve_map("grid.graph").n_vertices != 40


def test_old_saved_shared_paths_resolve_by_name(elsewhere):
    """Configs saved with ``../shared/maps/patrolling_sim/NAME.graph`` still load anywhere."""
    old = "../shared/maps/patrolling_sim/cumberland.graph"
    assert not Path(old).exists()
    assert locate_map(old) == PACKAGED_MAP_DIR / "cumberland.graph"
    with pytest.raises(ValueError, match="nowhere"):  # other absent paths still fail
        locate_map("../elsewhere/nowhere.graph")


def test_portable_map_spec_names_relative_and_absolute(elsewhere, tmp_path):
    assert portable_map_spec("office") == "office"
    assert portable_map_spec(PACKAGED_MAP_DIR / "ctcv.graph") == "ctcv"
    assert portable_map_spec("ctcv") == "ctcv"
    model = tmp_path / "model"
    (model / "maps").mkdir(parents=True)
    mine = model / "maps" / "mine.graph"
    mine.write_text((PACKAGED_MAP_DIR / "example.graph").read_text())
    assert portable_map_spec(mine, base=model) == "maps/mine.graph"
    assert saved_map_spec("maps/mine.graph", model) == str(model / "maps" / "mine.graph")
    other = tmp_path / "other.graph"
    other.write_text(mine.read_text())
    assert portable_map_spec(other, base=model) == str(other.resolve())
    assert saved_map_spec("cumberland", model) == "cumberland"


@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.parent.name)
def test_committed_models_store_map_names_and_load_anywhere(path, elsewhere):
    from agents.evaluate import eval_config
    from agents.policy import read_meta

    text = path.read_text()
    assert "shared/" not in text and "../" not in text  # no path into the reference folder
    meta = read_meta(path.parent)
    the_map, cfg = eval_config(str(path.parent))
    assert resolve_map(the_map).n_vertices > 0
    for spec, _n in meta["view"].get("maps", []):
        assert resolve_map(spec).n_vertices > 0


def test_portable_meta_writes_names_and_relative_paths(tmp_path):
    from agents.policy import portable_meta, read_meta

    model = tmp_path / "run"
    model.mkdir()
    (model / "model.zip").write_bytes(b"")
    own = model / "own.graph"
    own.write_text((PACKAGED_MAP_DIR / "grid.graph").read_text())
    view = {"maps": [(str(PACKAGED_MAP_DIR / "1r5.graph"), 2), ("office", 4), (str(own), 3)]}
    meta = portable_meta(
        {"patrol_config": {"map": str(PACKAGED_MAP_DIR / "cumberland.graph")}, "view": view}, model
    )
    assert meta["patrol_config"]["map"] == "cumberland"
    assert meta["view"]["maps"] == [["1r5", 2], ["office", 4], ["own.graph", 3]]
    assert view["maps"][0][0].endswith("1r5.graph")  # the caller's dict is left as it was
    (model / "env_config.json").write_text(json.dumps(meta))
    back = read_meta(model)["view"]["maps"]
    assert back[2] == [str(own), 3] and back[0] == ["1r5", 2]


def test_the_wheel_ships_every_packaged_map_file():
    """pyproject's package-data globs cover every file of the packaged map folder."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["patrol_env.maps"]
    base = ROOT / "patrol_env" / "maps"
    files = [p.relative_to(base).as_posix() for p in (base / "data").rglob("*") if p.is_file()]
    assert files
    for f in files:
        assert any(fnmatch(f, g) for g in globs), f"{f} is not in the wheel's package data"


def test_a_model_saved_with_an_old_shared_path_still_evaluates_anywhere(elsewhere, tmp_path):
    """env_config.json written before the maps were packaged (``../shared/...`` paths in the
    config and in the view's map list) rebuilds its env from any folder."""
    from agents.evaluate import eval_config
    from agents.policy import read_meta

    model = tmp_path / "old"
    model.mkdir()
    (model / "model.zip").write_bytes(b"")
    old = "../shared/maps/patrolling_sim/"
    (model / "env_config.json").write_text(
        json.dumps(
            {
                "patrol_config": {"map": old + "cumberland.graph", "n_robots": 8},
                "view": {"maps": [[old + "ctcv.graph", 4], ["office", 8]]},
            }
        )
    )
    the_map, cfg = eval_config(str(model))
    env = patrol_env.make(the_map, config=cfg)
    assert env.unwrapped.n_vertices == 40
    assert env.unwrapped.view.start_vertex == (30, 0, 12, 22, 33, 4, 26, 6)
    spec = read_meta(model)["view"]["maps"][0][0]
    assert resolve_map(spec).name == "ctcv"
