"""Command-line conventions: did-you-mean for options and choices, the subcommand's own usage on
an unknown option, ``run --fidelity/--set``, ``export --out`` (positional still accepted), and
``evaluate`` printing its setup."""

from __future__ import annotations

from pathlib import Path

import pytest

from patrol_env.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _fail(capsys, argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


def test_option_typo_gets_did_you_mean_and_the_subcommands_usage(capsys):
    err = _fail(capsys, ["run", "--alg", "CR", "--sed", "3"])
    assert err.startswith("usage: patrol-env run ")
    assert "unrecognized arguments: --sed 3" in err and "did you mean --seed" in err
    err = _fail(capsys, ["report", "x.sqlite", "--out", "d", "--windw=5"])
    assert err.startswith("usage: patrol-env report ") and "--windw: did you mean --window?" in err
    err = _fail(capsys, ["info", "office", "--nothing-like-it"])
    assert err.startswith("usage: patrol-env info ") and "did you mean" not in err


def test_invalid_choice_suggests_the_close_one(capsys):
    err = _fail(capsys, ["run", "--fidelity", "rso"])
    assert "did you mean 'ros'?" in err and "choose from" in err


def test_run_takes_fidelity_and_set(capsys):
    assert (
        main(
            [
                "run",
                "--alg",
                "CR",
                "--fidelity",
                "ros",
                "--set",
                "duration=50",
                "--set",
                "comm_range=3",
                "--set",
                "start_vertices=0,1,2,3,4,5,6,7",
            ]
        )
        == 0
    )
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines()]
    assert ["fidelity", "ros"] in lines
    assert any(ln[:2] == ["time", "50"] for ln in lines)
    assert any(ln[:3] == ["comm_range", "/", "comm_timeout"] and ln[3] == "3" for ln in lines)
    assert any(
        ln[:4] == ["robots", "8", "(start", "vertices"] and ln[4] == "0,1,2,3,4,5,6,7)"
        for ln in lines
    )


def test_run_set_errors_name_the_problem(capsys):
    assert main(["run", "--set", "duration"]) == 2
    assert "--set expects FIELD=VALUE" in capsys.readouterr().err
    assert main(["run", "--duration", "5", "--set", "duration=6"]) == 2
    assert "duration is given twice" in capsys.readouterr().err
    assert main(["run", "--set", "no_such_field=1"]) == 2
    assert "no_such_field" in capsys.readouterr().err


def test_export_writes_to_out_and_still_accepts_the_positional_file(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    assert (
        main(
            [
                "study",
                "--alg",
                "RAND",
                "--seeds",
                "1",
                "--set",
                "duration=30",
                "--db",
                str(db),
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["export", str(db), "--out", str(tmp_path / "a.csv")]) == 0
    assert (tmp_path / "a.csv").is_file() and "deprecated" not in capsys.readouterr().err
    assert main(["export", str(db), str(tmp_path / "b.csv")]) == 0
    assert "positional file is deprecated; use --out" in capsys.readouterr().err
    assert (tmp_path / "b.csv").read_text() == (tmp_path / "a.csv").read_text()
    assert main(["export", str(db)]) == 2
    assert "--out FILE" in capsys.readouterr().err


def test_study_alg_classic_is_the_ten(capsys):
    assert main(["study", "--alg", "classic", "--seeds", "1", "--db", "x.sqlite", "--dry-run"]) == 0
    assert "10 jobs" in capsys.readouterr().out


def test_evaluate_prints_the_setup_it_ran(tmp_path, monkeypatch, capsys):
    pytest.importorskip("sb3_contrib")
    monkeypatch.chdir(tmp_path)  # a folder with no ../shared: the saved map name resolves
    model = ROOT / "examples" / "models" / "graph_cumberland_vs"
    assert (
        main(["evaluate", str(model), "--seeds", "1", "--duration", "120", "--baselines", "RAND"])
        == 0
    )
    out = capsys.readouterr().out
    lines = [ln.split() for ln in out.splitlines()]
    assert ["map", "cumberland", "(40", "vertices)", "model"] in lines
    assert ["fidelity", "ros", "model"] in lines
    assert ["duration", "120", "s", "command", "line"] in lines
    assert ["start", "vertices", "30,0,12,22,33,4,26,6", "model"] in lines
    assert ["seeds", "0", "(1", "seed)"] in lines
    assert [
        "faults",
        "none",
        "(fault-free)",
        "none",
        "in",
        "the",
        "model's",
        "config",
        "or",
        "given",
    ] in lines
    assert "95 % Student-t interval" in out


def test_reference_preset_runs_on_the_packaged_cumberland_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["study", "--preset", "reference", "--db", "x.sqlite", "--dry-run"]) == 0
    assert "800 jobs" in capsys.readouterr().out
    from patrol_env.study.spec import preset

    assert preset("reference")["grid"]["map"] == ("cumberland",)
