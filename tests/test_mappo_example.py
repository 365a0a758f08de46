"""examples/mappo_torchrl.py trains briefly on a small built-in map (CPU) on both backends."""

from __future__ import annotations

import importlib.util
import multiprocessing
from pathlib import Path

import pytest

if importlib.util.find_spec("torchrl") is None:
    pytest.skip(
        "torchrl not installed (optional: pip install 'patrol_env[marl]')", allow_module_level=True
    )

EXAMPLE = Path(__file__).resolve().parents[1] / "examples/mappo_torchrl.py"


@pytest.fixture
def example():
    """The example as a module (torchrl's import sets the "spawn" start method; restored)."""
    before = multiprocessing.get_start_method(allow_none=True)
    spec = importlib.util.spec_from_file_location("mappo_torchrl_example", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    yield mod
    multiprocessing.set_start_method(before, force=True)


@pytest.mark.parametrize("backend", ["native", "pettingzoo"])
@pytest.mark.slow
def test_trains_briefly_and_evaluates(example, backend, tmp_path):
    assert example.parser().get_default("duration") == 3600.0  # PatrolConfig's, as evaluate
    import torch

    args = example.parser().parse_args(
        [
            "--map",
            "ring",
            "--robots",
            "2",
            "--duration",
            "60",
            "--envs",
            "4",
            "--frames",
            "256",
            "--minibatch",
            "128",
            "--epochs",
            "1",
            "--max-frames",
            "512",
            "--minutes",
            "5",
            "--eval-seeds",
            "1",  # seed 0 (N seeds, as patrol-env's --seeds)
            "--backend",
            backend,
            "--out",
            str(tmp_path),
        ]
    )
    result = example.train(args)
    assert result["frames"] >= 512 and len(result["rows"]) >= 2
    assert all(r["decisions"] > 0 for r in result["rows"])
    assert (tmp_path / "log.jsonl").exists() and (tmp_path / "summary.json").exists()
    lines = example.summary_lines(result)  # what main() prints: readable, not JSON
    assert lines[0] == f"trained {result['frames']:,} frames in {result['seconds']:.1f} s"
    assert lines[1].startswith("greedy   seed 0: time_avg_idleness ") and "{" not in lines[1]
    if backend == "native":  # agents.mappo (its mechanics: tests/test_mappo.py); saved model
        (s,) = result["summary"]["greedy"]
        assert s["time_avg_idleness"] > 0 and (tmp_path / "model.zip").exists()
        return
    for mode in ("greedy", "sampled"):  # the trained policy runs the parallel env to its end
        (s,) = result["summary"][mode]
        assert s["time_avg_idleness"] > 0
    # the actor's terms count only deciding entries: with none, they vanish; the critic's not
    loss, batch = result["loss"], result["batch"].reshape(-1)[:64]
    batch.set(("robot", "w_actor"), torch.zeros_like(batch.get(("robot", "w_actor"))))
    obj, ent, crit = example.weighted_losses(loss, batch)
    assert float(obj) == 0.0 and float(ent) == 0.0 and float(crit) > 0.0
