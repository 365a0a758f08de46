"""examples/train_rllib.py learns and meets the classics on the honest observation unless told
otherwise (its configuration part needs no Ray; the env check does)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _example():
    spec = importlib.util.spec_from_file_location(
        "train_rllib", ROOT / "examples" / "train_rllib.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_run_and_its_comparison_with_the_classics_use_the_saved_observation(tmp_path):
    """The default observation is the honest one, saved with the run; --evaluate runs the policy
    and the classics on the saved one (a run saved before the option: the oracle one it learned
    from, the PatrolConfig default)."""
    from agents.evaluate import evaluate_baseline

    ex = _example()
    cfg = ex.env_config(ex.parse_args(["--map", "office", "--robots", "3", "--duration", "200"]))
    assert cfg["obs_knowledge"] == "channels"
    team = ex.env_config(ex.parse_args(["--map", "office", "--obs-knowledge", "team"]))
    assert team["obs_knowledge"] == "team"
    run = tmp_path / "run"
    run.mkdir()
    (run / "env_config.json").write_text(json.dumps(cfg))
    the_map, config = ex.saved_config(str(run))
    assert (the_map, config.obs_knowledge, config.n_robots) == ("office", "channels", 3)
    honest = evaluate_baseline("CR", the_map, config, [0])
    oracle = evaluate_baseline("CR", the_map, config.replace(obs_knowledge="team"), [0])
    assert honest[0]["time_avg_idleness"] == oracle[0]["time_avg_idleness"]  # a classic's own
    del cfg["obs_knowledge"]
    (run / "env_config.json").write_text(json.dumps(cfg))
    assert ex.saved_config(str(run))[1].obs_knowledge == "team"


def test_the_rllib_env_of_the_example_reads_the_honest_observation():
    pytest.importorskip(
        "ray.rllib", reason="needs the rllib extra: pip install 'patrol_env[rllib]'"
    )
    from patrol_env.integrations.rllib import PatrolRLlibEnv

    ex = _example()
    cfg = ex.env_config(ex.parse_args(["--map", "office", "--robots", "3", "--duration", "200"]))
    assert PatrolRLlibEnv(cfg).env.config.obs_knowledge == "channels"
