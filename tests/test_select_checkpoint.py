"""examples/select_checkpoint.py: the selection rule on hand-made numbers (no training)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("sb3_contrib", reason="the RL extras (patrol_env[rl]) are not installed")

_PATH = Path(__file__).resolve().parents[1] / "examples" / "select_checkpoint.py"
_spec = importlib.util.spec_from_file_location("select_checkpoint", _PATH)
sel = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sel)


def test_margins_by_hand():
    best = {
        "time_avg_idleness": 40.0,
        "avg_idleness": 60.0,
        "worst_idleness": 200.0,
        "f_score": 0.98,
    }
    model = {
        "time_avg_idleness": 36.0,
        "avg_idleness": 61.5,
        "worst_idleness": 190.0,
        "f_score": 0.99,
    }
    m = sel.margins(model, best)
    assert m["time_avg_idleness"] == pytest.approx(0.1)  # 4 s below 40
    assert m["avg_idleness"] == pytest.approx(-0.025)  # 1.5 s above 60
    assert m["worst_idleness"] == pytest.approx(0.05)
    assert m["f_score"] == pytest.approx(0.5)  # half of the best baseline's error removed
    assert min(m.values()) == pytest.approx(-0.025)
    # a perfect best baseline: matching it is margin 0, falling short is -1
    assert sel.margins({**model, "f_score": 1.0}, {**best, "f_score": 1.0})["f_score"] == 0.0
    assert sel.margins(model, {**best, "f_score": 1.0})["f_score"] == -1.0


def test_checkpoints_in_step_order_then_the_final_model(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    for k in (100000, 50000, 150000):
        (tmp_path / "checkpoints" / f"model_{k}_steps.zip").write_bytes(b"")
    (tmp_path / "checkpoints" / "notes.zip").write_bytes(b"")
    (tmp_path / "model.zip").write_bytes(b"")
    names = [p.name for p in sel.checkpoints(tmp_path)]
    assert names == [
        "model_50000_steps.zip",
        "model_100000_steps.zip",
        "model_150000_steps.zip",
        "model.zip",
    ]
    with pytest.raises(FileNotFoundError, match="no checkpoints"):
        sel.checkpoints(tmp_path / "empty")
