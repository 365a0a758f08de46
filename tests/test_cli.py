"""Command-line conventions: help with defaults, --version, one --seeds grammar, name lists,
quiet exit on a closed pipe, one-line errors, the setup `run` prints."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import pytest

import patrol_env
from patrol_env.cli import build_parser, main, run_config
from patrol_env.cliargs import ArgumentError, parse_seeds, split_names
from patrol_env.study.cli import _algorithms


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    act = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(act.choices)


def test_help_shows_defaults_and_marks_required_options():
    """`report --help` shows --window's default and marks --out required; `run --help` shows
    the default algorithm; options without a default get no "(default: None)"."""
    subs = _subparsers(build_parser())
    rep = subs["report"].format_help()
    assert "(default: 300.0)" in rep and "output directory (required)" in rep
    run = subs["run"].format_help()
    assert "(default: RAND)" in run and "default: None" not in run


def test_every_help_text_is_plain_text():
    """No reST/Sphinx markup in the top help or any subcommand's help."""
    parser = build_parser()
    texts = [parser.format_help()] + [p.format_help() for p in _subparsers(parser).values()]
    for text in texts:
        for mark in ("``", ":func:", ":mod:", ":class:", "::"):
            assert mark not in text, (mark, text[:200])


def test_version(capsys):
    """--version prints the package version and exits 0."""
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"patrol-env {patrol_env.__version__}"


def test_seeds_grammar():
    """N is seeds 0..N-1, A-B is A..B, a comma list is itself; nonsense is one clear error."""
    assert parse_seeds("3") == (0, 1, 2)
    assert parse_seeds("5-7") == (5, 6, 7)
    assert parse_seeds("1,4,7") == (1, 4, 7) and parse_seeds("4,") == (4,)
    for bad, why in (
        ("0", "N must be >= 1"),
        ("-1", "N must be >= 1"),
        ("7-5", "A <= B"),
        ("x", "expected N"),
        ("1,-2", "negative"),
        ("1,1", "repeated"),
    ):
        with pytest.raises(ArgumentError, match=why):
            parse_seeds(bad)


def test_study_and_evaluate_read_seeds_alike(monkeypatch):
    """`--seeds 3` is seeds 0, 1, 2 for study and for evaluate."""
    from patrol_env.study.cli import spec_from_args

    args = build_parser().parse_args(["study", "--seeds", "3", "--db", "x.sqlite"])
    assert spec_from_args(args).seeds == (0, 1, 2)
    import agents.cli
    import agents.evaluate

    seen = {}

    def fake_compare(model, map, seeds, **kw):
        seen["seeds"], seen["baselines"] = tuple(seeds), kw["baselines"]
        return {}

    monkeypatch.setattr(agents.cli, "_rl_missing", lambda command: None)
    monkeypatch.setattr(agents.evaluate, "compare", fake_compare)
    monkeypatch.setattr(agents.evaluate, "comparison_table", lambda r: "")
    assert (
        main(["evaluate", "m", "--seeds", "3", "--baselines", "RAND,CR", "--baselines", "SEBS"])
        == 0
    )
    assert seen == {"seeds": (0, 1, 2), "baselines": ["RAND", "CR", "SEBS"]}


def test_algorithm_lists_mix_names_and_models():
    """--alg CR,ppo:DIR --alg SEBS gives the three, in order, without repeats."""
    assert split_names(["CR,ppo:runs/x", "SEBS", "CR"]) == ["CR", "ppo:runs/x", "SEBS"]
    assert _algorithms(["cr,ppo:runs/x"]) == ("cr", "ppo:runs/x")


def test_closed_pipe_exits_quietly():
    """Writing to a pipe nobody reads ends with exit code 141 and nothing on stderr."""
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "patrol_env.cli", "info", "office"],
            stdout=w,
            stderr=subprocess.PIPE,
            timeout=120,
        )
    finally:
        os.close(w)
    assert proc.returncode == 141 and proc.stderr == b""


def test_negative_seed_is_a_one_line_error(capsys):
    """`run --seed -1`: exit code 2 and one line naming the flag, no traceback."""
    assert main(["run", "--seed", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--seed -1" in err and "Traceback" not in err


def test_run_prints_the_setup_it_ran(capsys):
    """The text output starts with the map, team, noise, anomaly and duration actually run."""
    assert (
        main(
            [
                "run",
                "--alg",
                "CR",
                "--robots",
                "3",
                "--noise",
                "0.1",
                "--duration",
                "60",
                "--anomalies",
                "5",
            ]
        )
        == 0
    )
    lines = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines() if line)
    assert lines["map"].startswith("office (") and lines["robots"].startswith("3 (start")
    assert lines["noise"] == "0.1" and lines["anomalies"] == "5"
    assert lines["duration"] == "60 s" and lines["algorithm"].startswith("CR")


def test_run_config_of_a_model_comes_from_its_training(tmp_path):
    """--alg KIND:DIR starts from the saved env config; the flags given override it."""
    cfg = patrol_env.PatrolConfig(
        map="grid", n_robots=3, noise=0.2, duration=500.0, start_vertices=(0, 1, 2)
    )
    (tmp_path / "model.zip").write_bytes(b"")
    (tmp_path / "env_config.json").write_text(json.dumps({"patrol_config": cfg.to_dict()}))
    args = build_parser().parse_args(["run", "--alg", f"ppo:{tmp_path}"])
    got, note = run_config(args, "neighbors")
    assert (got.map, got.n_robots, got.noise, got.duration) == ("grid", 3, 0.2, 500.0)
    assert got.start_vertices == (0, 1, 2) and "training config" in note
    args = build_parser().parse_args(
        ["run", "--alg", f"ppo:{tmp_path}", "--robots", "2", "--noise", "0"]
    )
    got, note = run_config(args, "neighbors")
    assert (got.map, got.n_robots, got.noise) == ("grid", 2, 0.0)
    assert got.start_vertices is None and note.endswith("command line: n_robots, noise")


@pytest.mark.slow
def test_run_animate_writes_the_file(tmp_path, capsys):
    """`run --animate FILE.gif` writes the animation and still prints setup and summary."""
    out = tmp_path / "ep.gif"
    assert (
        main(
            [
                "run",
                "--alg",
                "CR",
                "--robots",
                "2",
                "--duration",
                "30",
                "--animate",
                str(out),
                "--frames",
                "3",
                "--vertex-ids",
                "--radio-range",
            ]
        )
        == 0
    )
    assert out.is_file() and out.stat().st_size > 1000
    assert "avg_idleness" in capsys.readouterr().out
    assert main(["run", "--duration", "30", "--animate", str(tmp_path / "x.avi")]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err
