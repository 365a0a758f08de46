"""Normal use prints no warnings: the README's commands, the packaged maps, reset options
passed by generic tools, and action masks handed to torch."""

from __future__ import annotations

import gc
import warnings
from pathlib import Path

import pytest

import patrol_env
from patrol_env.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_cli_runs_without_a_warning(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    gc.collect()  # objects other tests left behind are not this test's warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert (
            main(
                [
                    "run",
                    "--alg",
                    "SEBS",
                    "--map",
                    "cumberland",
                    "--robots",
                    "8",
                    "--noise",
                    "0.1",
                    "--duration",
                    "200",
                ]
            )
            == 0
        )
        for name in ("example", "move_base_arena"):  # the two maps with known quirks
            assert main(["info", name]) == 0
        assert (
            main(
                [
                    "demo",
                    "--out",
                    str(tmp_path / "demo"),
                    "--seeds",
                    "1",
                    "--workers",
                    "1",
                    "--quiet",
                ]
            )
            == 0
        )
    capsys.readouterr()


def test_reset_ignores_foreign_option_keys_and_rejects_typos():
    env = patrol_env.make("office", n_robots=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0, options={"options": 1})  # what PettingZoo's API test passes
    with pytest.raises(ValueError, match="did you mean 'start_vertices'"):
        env.reset(seed=0, options={"start_vertex": [0, 1]})


def test_action_masks_are_writable_so_torch_takes_them_quietly():
    torch = pytest.importorskip("torch")
    from agents import PatrolDecisionEnv

    env = PatrolDecisionEnv("ring", n_robots=2, duration=50.0)
    obs, info = env.reset(seed=0)
    m = env.action_masks()
    assert m.flags.writeable and m.dtype == bool
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        torch.as_tensor(m)
        torch.as_tensor(info["action_mask"])
    m[:] = False  # a copy: the env's own mask is untouched
    assert env.action_masks().any()
