"""The held-out split (``patrol_env.maps.heldout``) shares no map with what any shipped model
trained or was selected on."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from patrol_env.maps import PACKAGED_MAPS, resolve_map, saved_map_spec
from patrol_env.maps.heldout import (
    HELDOUT_GENERATED,
    HELDOUT_MAPS,
    HELDOUT_PACKAGED,
    heldout_map,
)

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "examples" / "models"


def training_maps(model: Path, seen: set[Path] | None = None) -> set[str]:
    """Every map spec a model's folder names: its training map, the maps of a multi-map view,
    the MAPPO run's map and maps, and those of its warm-start model and of the run it is a checkpoint
    of (followed recursively)."""
    seen = set() if seen is None else seen
    if model in seen:
        return set()
    seen.add(model)
    meta = json.loads((model / "env_config.json").read_text())
    out = {meta["patrol_config"]["map"]}
    out |= {e[0] for e in meta.get("view", {}).get("maps", [])}
    mappo = meta.get("mappo", {})
    if "map" in mappo:
        out.add(mappo["map"])
    for e in mappo.get("maps") or []:  # a run across maps: each found beside the model
        out.add(saved_map_spec(e["map"], model))
    for ref in (mappo.get("init_model"), meta.get("checkpoint_of")):
        if ref:
            out |= training_maps((ROOT / ref).resolve(), seen)
    return out


SHIPPED = sorted(p for p in MODELS.iterdir() if (p / "env_config.json").is_file())
TRAINED = set().union(*(training_maps(p.resolve()) for p in SHIPPED))


def same_graph(a, b) -> bool:
    return a.n_vertices == b.n_vertices and np.allclose(a.pos, b.pos)


def test_the_shipped_models_and_their_maps_are_found():
    assert len(SHIPPED) >= 8
    # graph_ros's curriculum and cumberland, reached through mappo_cumberland_ft's warm start
    assert {"cumberland", "office", "DIAG_labs", "random_geometric", "grid"} <= TRAINED


@pytest.mark.parametrize("name", HELDOUT_MAPS)
def test_no_heldout_map_is_a_training_map(name):
    assert name not in TRAINED
    g = resolve_map(heldout_map(name))
    for spec in TRAINED:
        assert not same_graph(g, resolve_map(spec)), (name, spec)


def test_the_split_holds_every_unused_packaged_map_and_generated_maps_of_30_to_80():
    unused = {m for m in PACKAGED_MAPS if m not in TRAINED}
    # the packaged grid.graph shares its name with the built-in grid a model trained on
    assert set(HELDOUT_PACKAGED) == unused - {"grid"}
    for name, (gen, params) in HELDOUT_GENERATED.items():
        g = resolve_map(heldout_map(name))
        assert 30 <= g.n_vertices <= 80, name
        assert g.meta["builtin"] == gen
        assert {k: g.meta["params"][k] for k in params} == params
    # fixed: the same map at every call
    a, b = (resolve_map(heldout_map("rg57")) for _ in range(2))
    assert np.array_equal(a.pos, b.pos)


def test_an_unknown_name_is_refused():
    with pytest.raises(ValueError, match="not a held-out map"):
        heldout_map("cumberland")
