"""One grammar for the command line: comma lists, ``--set FIELD=VALUE`` on every command that
runs episodes, "did you mean" for options, fields and algorithm names, and the setup
``evaluate`` prints (docs/cli.md, conventions)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import patrol_env
from patrol_env.cli import build_parser, main, run_config
from patrol_env.cliargs import ArgumentError, parse_ids, parse_set, parse_value
from patrol_env.config import PatrolConfig, UnknownOptionError

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "examples" / "models"


# ---- values --------------------------------------------------------------------------------------
def test_colon_tuples_and_comma_lists():
    assert parse_value("300:2,1100:4") == ((300, 2), (1100, 4))
    assert parse_value("300:2") == ((300, 2),)  # one failure is still a schedule
    assert parse_value("100:3:1") == ((100, 3, 1),)  # an anomaly_schedule entry
    assert parse_value("30,0,12") == (30, 0, 12)
    assert parse_value("ppo:runs/x") == "ppo:runs/x"  # text with a colon stays text
    assert parse_ids("30,0,12", "--start-vertices") == (30, 0, 12)
    assert parse_ids("default", "--start-vertices", ("default", "random")) == "default"
    with pytest.raises(ArgumentError, match="--anomalies: expected"):
        parse_ids("3;4", "--anomalies")


def test_set_takes_a_failure_schedule_into_the_config():
    args = build_parser().parse_args(["run", "--set", "failures=300:2,1100:4", "--robots", "6"])
    config, note = run_config(args, "neighbors")
    assert config.failures == ((300.0, 2), (1100.0, 4)) and "failures" in note
    assert parse_set(["message_loss=0.5", "failures=300:2"]) == {
        "message_loss": 0.5,
        "failures": ((300, 2),),
    }
    with pytest.raises(ArgumentError, match="given twice"):
        parse_set(["noise=0.1", "noise=0.2"])
    with pytest.raises(ArgumentError, match="expects FIELD=VALUE"):
        parse_set(["noise"])


# ---- did you mean ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--set", "comm_rang=3"],
        ["study", "--set", "comm_rang=3", "--dry-run"],
        ["study", "--grid", "comm_rang=3,4", "--dry-run"],
        ["demo", "--set", "comm_rang=3"],
        ["train", "--set", "comm_rang=3", "--out", "unused"],
    ],
)
def test_a_misspelt_field_gets_one_short_line_with_the_suggestion(argv, capsys, tmp_path):
    if argv[0] == "train":
        pytest.importorskip("sb3_contrib")
    if argv[0] == "demo":
        argv = [*argv, "--out", str(tmp_path / "demo")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "'comm_rang' (did you mean 'comm_range'?)" in err
    assert len(err) < 300 and "quorum_fraction" not in err  # not the list of every field
    assert not (tmp_path / "demo").exists()  # rejected before anything ran


def test_make_and_patrolconfig_suggest_the_field():
    for build in (
        lambda: patrol_env.make("office", comm_rang=3),
        lambda: PatrolConfig(comm_rang=3),
        lambda: PatrolConfig().replace(comm_rang=3),
        lambda: PatrolConfig.from_dict({"comm_rang": 3}),
    ):
        with pytest.raises(UnknownOptionError) as e:
            build()
        assert "'comm_rang' (did you mean 'comm_range'?)" in str(e.value)
        assert len(str(e.value)) < 200
    with pytest.raises(TypeError, match="'noize' \\(did you mean 'noise'\\?\\)"):
        PatrolConfig(noize=0.1)  # still a TypeError, as Python's own
    assert PatrolConfig(comm_range=3.0).comm_range == 3.0  # known fields pass unchanged


@pytest.mark.parametrize(
    "argv", [["run", "--alg", "SEBZ"], ["study", "--alg", "SEBZ", "--dry-run"]]
)
def test_a_misspelt_algorithm_gets_the_suggestion(argv, capsys):
    assert main(argv) == 2
    assert "unknown algorithm 'SEBZ'; did you mean 'SEBS'?" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, hint",
    [
        (["run", "--sedd", "3"], "--sedd: did you mean --seed"),
        (["study", "--seeds", "2", "--sett", "noise=0", "--dry-run"], "did you mean --set"),
        (["evaluate", "m", "--stochastc"], "did you mean --stochastic?"),
        (["report", "db", "--out", "x", "--windw", "0"], "did you mean --window?"),
    ],
)
def test_a_misspelt_option_gets_the_suggestion(argv, hint, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and hint in capsys.readouterr().err


# ---- the same spelling everywhere ------------------------------------------------------------------
def test_lists_are_comma_separated_on_every_command():
    p = build_parser()
    ev = p.parse_args(["evaluate", "m", "--start-vertices", "3,4", "--anomalies", "30,5"])
    tr = p.parse_args(["train", "--out", "x", "--start-vertices", "3,4", "--maps", "office:4,ring"])
    run = p.parse_args(["run", "--start-vertices", "3,4", "--anomalies", "30,5"])
    assert ev.start_vertices == tr.start_vertices == run.start_vertices == "3,4"
    from agents import cli

    assert cli.evaluate_overrides(ev)["start_vertices"] == (3, 4)
    assert cli.evaluate_overrides(ev)["anomalies"] == (30, 5)
    assert cli._maps(tr.maps) == [("office", 4), ("ring", None)]
    for argv in (
        ["evaluate", "m"],
        ["train", "--out", "x"],
        ["run"],
        ["report", "db", "--out", "x"],
    ):
        assert p.parse_args([*argv, "--quiet"]).quiet  # every long command has --quiet
    for cmd in ("run", "study", "demo", "train", "evaluate"):
        sub = p._subparsers._group_actions[0].choices[cmd]
        assert "--set" in sub._option_string_actions, cmd


def test_evaluate_takes_set_and_checks_it(capsys):
    from agents import cli

    args = build_parser().parse_args(
        ["evaluate", "m", "--set", "failures=300:2", "--set", "message_loss=0.9", "--noise", "0.1"]
    )
    assert cli.evaluate_overrides(args) == {
        "noise": 0.1,
        "failures": ((300, 2),),
        "message_loss": 0.9,
    }
    args = build_parser().parse_args(["evaluate", "m", "--noise", "0.1", "--set", "noise=0.2"])
    with pytest.raises(ArgumentError, match="given twice"):
        cli.evaluate_overrides(args)


def test_metric_choices_stay_out_of_the_usage_line(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    out = capsys.readouterr().out
    usage = out.split("\n\n")[0]
    assert "[--metric METRIC]" in usage and "f_score," not in usage
    assert out.count("(default: time_avg_idleness)") == 1  # the default once, not twice


# ---- evaluate says what it ran ----------------------------------------------------------------------
def _setup(results) -> dict[str, tuple[str, str]]:
    from agents.evaluate import evaluation_setup

    return {label: (value, source) for label, value, source in evaluation_setup(results)}


@pytest.mark.slow
def test_evaluate_holds_back_the_training_faults_and_says_so():
    pytest.importorskip("sb3_contrib")
    from agents.evaluate import compare

    model = str(MODELS / "graph_resilience")  # fine-tuned with failure_rate and message loss
    res = compare(model, seeds=[0], baselines=["SEBS"], duration=60.0)
    cfg = res.config
    assert (cfg.failure_rate, cfg.message_loss, cfg.exchange_loss) == (0.0, 0.0, 0.0)
    value, source = _setup(res)["faults"]
    assert value == "none (fault-free)"
    assert "failure_rate=0.67" in source and "message_loss=0.5" in source
    assert "--training-faults" in source
    both = compare(model, seeds=[0], baselines=["SEBS"], duration=60.0, training_faults=True)
    assert both.config.failure_rate == 0.67 and both.config.message_loss == 0.5
    value, source = _setup(both)["faults"]
    assert "failure_rate=0.67" in value and source == "model"
    # a fault given by the caller applies, and says where it came from
    given = compare(model, seeds=[0], baselines=["SEBS"], duration=60.0, failures=((30.0, 1),))
    assert given.config.failures == ((30.0, 1),) and given.config.failure_rate == 0.0
    assert _setup(given)["faults"][0] == "failures=30:1"
    assert _setup(given)["faults"][1].startswith("command line")


def test_evaluate_on_another_map_takes_that_maps_rule():
    """A MAPPO model trained on cumberland with its start vertices and anomaly 30, evaluated on
    office with 4 robots: office's default start vertices and anomaly, said as such."""
    pytest.importorskip("sb3_contrib")
    from agents.evaluate import evaluation_config
    from patrol_env.maps import resolve_map
    from patrol_env.sim.placement import default_anomalies, default_start_vertices

    model = str(MODELS / "mappo_cumberland")
    same = evaluation_config(model)
    assert same.config.anomalies == (30,) and same.sources["anomalies"] == "model"
    other = evaluation_config(model, "office", n_robots=4)
    assert other.config.start_vertices is None and other.config.anomalies is None
    assert other.sources["start_vertices"] == other.sources["anomalies"] == "the map's rule"
    assert other.sources["map"] == other.sources["n_robots"] == "command line"
    assert other.sources["fidelity"] == "model" and other.config.fidelity == "ros"
    kept = evaluation_config(model, "office", n_robots=4, anomalies=(5,))
    assert kept.config.anomalies == (5,) and kept.sources["anomalies"] == "command line"
    office = resolve_map("office")
    assert len(default_start_vertices(office, 4)) == 4 and default_anomalies(office)


@pytest.mark.slow
def test_evaluate_prints_every_setting_with_its_source(tmp_path, monkeypatch, capsys):
    pytest.importorskip("sb3_contrib")
    monkeypatch.chdir(tmp_path)
    model = MODELS / "graph_cumberland_ft"  # saved start vertices for cumberland's 8 robots
    argv = ["evaluate", str(model), "--seeds", "1", "--duration", "60", "--baselines", "SEBS"]
    assert main([*argv, "--quiet", "--map", "office", "--robots", "4"]) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln for ln in out.splitlines() if ln.startswith("  ")}
    for label in ("map", "robots", "fidelity", "duration", "start", "anomalies", "noise"):
        assert label in rows, label
    assert "faults" in rows and "seeds" in rows and "model" in rows  # model actions
    assert rows["map"].split()[1:] == ["office", "(40", "vertices)", "command", "line"]
    assert rows["fidelity"].split()[1:] == ["ros", "model"]
    assert rows["duration"].split()[1:] == ["60", "s", "command", "line"]
    assert "the map's rule (the model's were for cumberland" in rows["start"]
    assert (
        rows["faults"].split()[1:]
        == "none (fault-free) none in the model's config or given".split()
    )
    assert "95 % Student-t interval" in out


def test_deterministic_loops_get_a_note_suggesting_stochastic(tmp_path):
    from agents.cli import deterministic_note
    from agents.evaluate import Results

    (tmp_path / "model.zip").write_bytes(b"")
    meta = {"patrol_config": {}, "last_episode_metrics": {"time_avg_idleness": 186.0}}
    (tmp_path / "env_config.json").write_text(json.dumps(meta))
    res = Results()
    res.model_path = str(tmp_path)
    res["PPO"] = [{"time_avg_idleness": 997.0, "vertices_not_revisited": 24}]
    note = deterministic_note(res)
    assert "997 s against 186 s" in note and "24 vertices never revisited" in note
    assert "--stochastic" in note
    res["PPO"] = [{"time_avg_idleness": 190.0, "vertices_not_revisited": 0}]
    assert deterministic_note(res) is None  # as in training: nothing to say
    meta["last_episode_metrics"]["vertices_not_revisited"] = 24
    (tmp_path / "env_config.json").write_text(json.dumps(meta))
    res["PPO"] = [{"time_avg_idleness": 190.0, "vertices_not_revisited": 24}]
    assert deterministic_note(res) is None  # the same neglect as in training
    res["PPO"] = [{"time_avg_idleness": 997.0, "vertices_not_revisited": 24}]
    res.deterministic = False
    assert deterministic_note(res) is None  # already sampling
