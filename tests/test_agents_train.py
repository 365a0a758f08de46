"""Training, saving, loading and evaluating MaskablePPO patrollers (needs the RL extras)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sb3_contrib", reason="the RL extras (patrol_env[rl]) are not installed")

import baselines  # noqa: E402
import patrol_env  # noqa: E402
from agents import LearnedPolicy, PatrolDecisionEnv, load_policy  # noqa: E402
from agents.decision_env import ExperimentalReward  # noqa: E402
from agents.evaluate import compare, comparison_table, evaluate  # noqa: E402
from agents.train import TrainConfig, TrainConfigError, dual_update, train  # noqa: E402
from patrol_env.cli import main as cli_main  # noqa: E402
from patrol_env.policies import resolve_policy  # noqa: E402
from tests.helpers import line_graph  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SMALL_PPO = {
    "n_steps": 512,
    "batch_size": 128,
    "n_epochs": 4,
    "gamma": 0.95,
    "policy_kwargs": {"net_arch": [64, 64]},
}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """A 2048-decision run on the built-in ring with 2 robots and 2 envs."""
    out = tmp_path_factory.mktemp("smoke")
    cfg = TrainConfig(
        map="ring",
        n_robots=2,
        timesteps=2048,
        n_envs=2,
        env_options={"duration": 200.0},
        ppo=SMALL_PPO,
        checkpoint_every=1024,
    )
    res = train(cfg, out, progress=False)
    return res


@pytest.mark.slow
def test_training_writes_model_config_checkpoints_and_csv_log(smoke_run):
    """A smoke run saves model.zip, env_config.json, checkpoints and a CSV progress log."""
    out = Path(smoke_run.out_dir)
    assert smoke_run.timesteps >= 2048 and Path(smoke_run.model_path) == out / "model.zip"
    meta = json.loads((out / "env_config.json").read_text())
    assert meta["patrol_config"]["n_robots"] == 2 and meta["patrol_config"]["duration"] == 200.0
    assert meta["view"]["attribution"] == "robot" and meta["finished"]
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
    assert "time/total_timesteps" in (out / "logs" / "progress.csv").read_text()


@pytest.mark.slow
def test_loaded_model_is_a_policy_for_rollout(smoke_run):
    """load_policy gives a baselines-protocol policy that rollout runs with valid actions."""
    pol = load_policy("ppo", smoke_run.out_dir)
    assert isinstance(pol, LearnedPolicy) and pol.action_mode == "neighbors"
    env = patrol_env.make("ring", n_robots=2, duration=200.0)  # invalid actions would raise
    s = patrol_env.rollout(env, pol, seed=0)
    label = f"PPO {Path(smoke_run.out_dir).name}"  # the model's kind and folder
    assert s["algorithm"] == label and s["decisions"] > 0 and s["invalid_actions"] == 0


@pytest.mark.slow
def test_policy_sees_what_the_decision_view_gives(smoke_run):
    """Driving the view with the model's choices and rolling out the policy give one episode."""
    pol = load_policy("ppo", smoke_run.out_dir)
    view = PatrolDecisionEnv("ring", n_robots=2, duration=200.0)
    pol.reset(view.par, seed=0)
    obs, _ = view.reset(seed=0)
    trunc = False
    while not trunc:
        obs, _, _, trunc, _ = view.step(pol.choose(obs, view.action_masks()))
    a = view.par.summary()
    b = patrol_env.rollout(patrol_env.make("ring", n_robots=2, duration=200.0), pol, seed=0)
    assert a["decisions"] == b["decisions"] and a["distance"] == b["distance"]
    assert a["avg_idleness"] == b["avg_idleness"]


@pytest.mark.slow
def test_idleness_scale_is_rescaled_to_the_training_convention(smoke_run):
    """On an env with another idleness_scale the policy makes the same choices."""
    pol = load_policy("ppo", smoke_run.out_dir)
    a = patrol_env.rollout(patrol_env.make("ring", n_robots=2, duration=200.0), pol, seed=0)
    b = patrol_env.rollout(
        patrol_env.make("ring", n_robots=2, duration=200.0, idleness_scale=37.0), pol, seed=0
    )
    assert a["distance"] == b["distance"] and a["avg_idleness"] == b["avg_idleness"]


@pytest.mark.slow
def test_resolve_policy_accepts_ppo_path(smoke_run):
    """The registry's resolve_policy turns ppo:PATH (dir or zip) into the learned policy."""
    assert isinstance(resolve_policy(f"ppo:{smoke_run.out_dir}"), LearnedPolicy)
    label = f"PPO {Path(smoke_run.out_dir).name}"
    assert resolve_policy(f"maskable_ppo:{smoke_run.model_path}").name == label
    assert resolve_policy(f"mappo:{smoke_run.out_dir}", name="mine").name == "mine"


@pytest.mark.slow
def test_deterministic_policy_is_reproducible_and_stochastic_is_seeded(smoke_run):
    """Same seed, same summary; stochastic choices come from the per-episode generator."""
    env = patrol_env.make("ring", n_robots=2, duration=200.0)
    for det in (True, False):
        pol = load_policy("ppo", smoke_run.out_dir, deterministic=det)
        a = patrol_env.rollout(env, pol, seed=4)
        b = patrol_env.rollout(env, pol, seed=4)
        assert a["avg_idleness"] == b["avg_idleness"] and a["distance"] == b["distance"]


@pytest.mark.slow
def test_evaluate_gives_the_baselines_summary_metrics(smoke_run):
    """evaluate rebuilds the training env and returns one rollout summary per seed."""
    out = evaluate(smoke_run.out_dir, seeds=[0, 1])
    ref = patrol_env.rollout(
        patrol_env.make("ring", n_robots=2, duration=200.0), baselines.make("RAND"), seed=0
    )
    assert [s["seed"] for s in out] == [0, 1]
    assert set(ref) <= set(out[0]) and out[0]["time"] == 200.0


@pytest.mark.slow
def test_compare_skips_baselines_that_cannot_be_imported(smoke_run, monkeypatch):
    """A registered but unimportable baseline is listed as missing, the others run."""
    monkeypatch.setitem(baselines.ALGORITHMS, "NOTYET", "baselines.not_written_yet:Nope")
    res = compare(smoke_run.out_dir, seeds=[0], baselines=["RAND", "NOTYET"])
    assert list(res) == [f"PPO {Path(smoke_run.out_dir).name}", "RAND"]
    assert "NOTYET" in res.missing
    table = comparison_table(res)
    assert "RAND" in table and "skipped NOTYET" in table


@pytest.mark.slow
def test_policy_rejects_a_map_of_another_size(smoke_run):
    """Evaluating on a map whose observation size differs is a clear error."""
    pol = load_policy("ppo", smoke_run.out_dir)
    with pytest.raises(ValueError, match="observations of shape"):
        pol.reset(patrol_env.make("office", n_robots=2), seed=0)


@pytest.mark.slow
def test_load_policy_rejects_unknown_kind(smoke_run):
    """An unknown model kind raises ValueError listing the known ones."""
    with pytest.raises(ValueError, match="known: ppo"):
        load_policy("dqn", smoke_run.out_dir)


@pytest.mark.slow
def test_cli_train_and_evaluate(tmp_path, capsys):
    """patrol-env train writes a model; patrol-env evaluate prints the comparison table."""
    out = tmp_path / "cli"
    assert (
        cli_main(
            [
                "train",
                "--map",
                "ring",
                "--robots",
                "2",
                "--timesteps",
                "512",
                "--duration",
                "100",
                "--out",
                str(out),
                "--no-progress",
                "--checkpoint-every",
                "0",
            ]
        )
        == 0
    )
    assert (out / "model.zip").is_file()
    assert cli_main(["evaluate", str(out), "--seeds", "1", "--baselines", "RAND"]) == 0
    text = capsys.readouterr().out
    assert "PPO" in text and "RAND" in text and "avg_idleness" in text


@pytest.mark.slow
def test_cli_train_fidelity_squared_weight_and_init_model(tmp_path, capsys):
    """--fidelity, --reward-sq-weight, --reward-visit-bonus and --reward-interval-weight reach the saved env config;
    --init-model continues the saved model (its weights, not a fresh network); evaluate
    --fidelity overrides it."""
    import torch
    from sb3_contrib import MaskablePPO

    first, second = tmp_path / "a", tmp_path / "b"
    common = [
        "train",
        "--map",
        "ring",
        "--robots",
        "2",
        "--timesteps",
        "256",
        "--duration",
        "100",
        "--no-progress",
        "--checkpoint-every",
        "0",
    ]
    assert (
        cli_main(
            [
                *common,
                "--fidelity",
                "ros",
                "--reward-sq-weight",
                "0.5",
                "--reward-visit-bonus",
                "30",
                "--reward-interval-weight",
                "0.25",
                "--reward-interval-form",
                "continuous",
                "--out",
                str(first),
            ]
        )
        == 0
    )
    meta = json.loads((first / "env_config.json").read_text())
    assert meta["patrol_config"]["fidelity"] == "ros"
    assert meta["view"]["experimental"] == {
        "sq_weight": 0.5,
        "visit_bonus": 30.0,
        "interval_form": "continuous",
    }
    assert meta["view"]["reward_interval_weight"] == 0.25
    saved = TrainConfig.load(first)
    assert saved.experimental == ExperimentalReward(
        sq_weight=0.5, visit_bonus=30.0, interval_form="continuous"
    )
    assert (saved.map, saved.n_robots, saved.timesteps, saved.env_options["fidelity"]) == (
        "ring",
        2,
        256,
        "ros",
    )
    assert (
        cli_main(
            [
                *common,
                "--fidelity",
                "ros",
                "--init-model",
                str(first / "model.zip"),
                "--trust-model",
                "--seed",
                "1",
                "--out",
                str(second),
            ]
        )
        == 0
    )
    a = MaskablePPO.load(str(first / "model.zip"), device="cpu").policy.state_dict()
    b = MaskablePPO.load(str(second / "model.zip"), device="cpu").policy.state_dict()
    from agents.train import PPO_DEFAULTS

    fresh = MaskablePPO(
        "MlpPolicy",
        PatrolDecisionEnv("ring", n_robots=2, duration=100.0),
        seed=1,
        device="cpu",
        policy_kwargs=PPO_DEFAULTS["policy_kwargs"],
    ).policy.state_dict()
    key = next(k for k in a if k.endswith("weight"))
    # continued: moved from the first model by a few gradient steps, far less than a fresh
    # initialisation with the second run's seed differs from it
    assert float(torch.norm(b[key] - a[key])) < 0.5 * float(torch.norm(fresh[key] - a[key]))
    capsys.readouterr()
    rows = {}
    for fid in ("graph", "ros"):
        assert cli_main(["evaluate", str(first), "--seeds", "1", "--fidelity", fid, "--json"]) == 0
        rows[fid] = json.loads(capsys.readouterr().out.splitlines()[0])
        direct = evaluate(str(first), seeds=[0], fidelity=fid)[0]
        assert rows[fid]["time_avg_idleness"] == pytest.approx(direct["time_avg_idleness"])
    assert rows["graph"]["time_avg_idleness"] != rows["ros"]["time_avg_idleness"]


def test_dual_update_by_hand():
    """w + step * (value - target) / target, never below 0."""
    assert dual_update(0.5, 66.0, 60.0, 1.0) == pytest.approx(0.6)
    assert dual_update(0.5, 54.0, 60.0, 2.0) == pytest.approx(0.3)
    assert dual_update(0.05, 30.0, 60.0, 1.0) == 0.0


@pytest.mark.slow
def test_interval_target_updates_the_weight_after_every_episode(tmp_path):
    """train(..., interval_target=T): each finished episode's average idleness moves the weight
    by dual_update, in order from the starting weight, and the envs use it (a weight of 0
    makes the interval term vanish; the set-up errors name what is missing)."""
    out = tmp_path / "dual"
    cfg = TrainConfig(
        map="office",
        n_robots=3,
        timesteps=1200,
        n_envs=2,
        checkpoint_every=0,
        env_options={"duration": 150.0},
        reward_interval_weight=0.5,
        experimental=ExperimentalReward(
            interval_form="continuous", interval_target=20.0, interval_step=0.5
        ),
    )
    train(cfg, out, progress=False)
    dual = json.loads((out / "env_config.json").read_text())["dual"]
    assert dual["target"] == 20.0 and dual["step"] == 0.5 and len(dual["history"]) >= 4
    w = 0.5
    for value, new in dual["history"]:
        w = dual_update(w, value, 20.0, 0.5)
        assert new == pytest.approx(w, abs=1e-5)
    assert dual["weight"] == pytest.approx(w, abs=1e-5)
    with pytest.raises(TrainConfigError, match="reward_interval_weight > 0"):
        TrainConfig(map="office", n_robots=3, experimental={"interval_target": 20.0})
    env = PatrolDecisionEnv(
        "office",
        n_robots=3,
        duration=150.0,
        reward="none",
        reward_interval_weight=0.5,
        experimental=ExperimentalReward(interval_form="continuous"),
    )
    env.set_interval_weight(0.0)
    env.reset(seed=0)
    total = 0.0
    while True:
        _, r, _, trunc, _ = env.step(int(np.flatnonzero(env.action_masks())[0]))
        total += r
        if trunc:
            break
    assert total == 0.0
    with pytest.raises(ValueError, match="reward_interval_weight > 0"):
        PatrolDecisionEnv("office", n_robots=3).set_interval_weight(1.0)


@pytest.mark.slow
def test_maskable_ppo_beats_rand_on_a_line(tmp_path):
    """On a 7-vertex line with dead ends, a short MaskablePPO run beats RAND's avg idleness."""
    g = line_graph([5.0] * 6)
    from patrol_env.maps import save_graph

    path = tmp_path / "line.graph"
    save_graph(g, path)
    res = train(
        TrainConfig(
            map=str(path),
            n_robots=1,
            timesteps=8192,
            seed=0,
            env_options={"duration": 600.0},
            ppo=SMALL_PPO,
            checkpoint_every=0,
        ),
        tmp_path / "run",
        progress=False,
    )
    env = patrol_env.make(g, n_robots=1, duration=2000.0)
    ppo = [patrol_env.rollout(env, load_policy("ppo", res.out_dir), seed=s) for s in range(5)]
    rand = [patrol_env.rollout(env, baselines.make("RAND"), seed=s) for s in range(5)]
    assert all(s["vertices_not_revisited"] == 0 for s in ppo)
    assert np.mean([s["avg_idleness"] for s in ppo]) < 0.95 * np.mean(
        [s["avg_idleness"] for s in rand]
    )


def test_agents_import_without_torch():
    """import agents / agents.cli works without torch; load_policy names the rl extra."""
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'stable_baselines3', 'sb3_contrib'):\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import agents, agents.cli, agents.decision_env\n"
        "try:\n"
        "    agents.load_policy('ppo', 'nowhere')\n"
        "except ImportError as e:\n"
        "    print('HINT', 'patrol_env[rl]' in str(e))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(REPO), "PATH": ""},
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "HINT True" in r.stdout


@pytest.mark.slow
def test_learned_model_is_one_more_algorithm_in_a_study(smoke_run, tmp_path):
    """A study with --alg ppo:PATH stores its runs and the report's tables list it."""
    from patrol_env.study import StudySpec, load_results, run_study, write_report

    spec = StudySpec(
        name="with_ppo",
        algorithms=("RAND", f"ppo:{smoke_run.out_dir}"),
        seeds=(0, 1),
        grid={"noise": (0.0,)},
        config={"map": "ring", "n_robots": 2, "duration": 200.0},
    )
    db = tmp_path / "ppo.sqlite"
    run_study(spec, db, workers=1, quiet=True)
    df = load_results(db)
    assert len(df) == 4 and set(df["status"]) == {"done"}
    out = write_report(db, tmp_path / "report")
    md = Path(out["markdown"]).read_text()
    assert f"| PPO {Path(smoke_run.out_dir).name} |" in md and "| RAND |" in md  # short label


@pytest.mark.slow
def test_run_with_a_model_uses_its_training_config(smoke_run, capsys):
    """`patrol-env run --alg ppo:DIR` runs the training env (ring, 2 robots, 200 s) without
    any flag; a flag overrides one field and the setup says so."""
    assert cli_main(["run", "--alg", f"ppo:{smoke_run.out_dir}"]) == 0
    out = capsys.readouterr().out
    assert "ring (" in out and "training config" in out
    assert any(line.split()[:2] == ["robots", "2"] for line in out.splitlines())
    assert any(line.split()[:2] == ["time", "200"] for line in out.splitlines())
    assert cli_main(["run", "--alg", f"ppo:{smoke_run.out_dir}", "--duration", "100"]) == 0
    out = capsys.readouterr().out
    assert "from the command line: duration" in out
    assert any(line.split()[:2] == ["time", "100"] for line in out.splitlines())


def test_train_config_is_frozen_validated_and_round_trips():
    """TrainConfig: JSON round trip to an equal config, frozen, and each bad value a
    TrainConfigError naming the field (train() refuses anything else)."""
    import dataclasses

    cfg = TrainConfig(
        map="grid",
        n_robots=3,
        timesteps=500,
        env_options={"duration": 150.0, "start_vertices": (0, 5, 9)},
        policy="graph",
        maps=["ring", ("grid", 4)],
        reward_interval_weight=0.5,
        experimental={"interval_form": "linear"},
        ppo={"policy_kwargs": {"net_arch": (8,)}},
    )
    assert cfg.maps == (("ring", 3), ("grid", 4))  # a bare map gets n_robots
    assert cfg.experimental == ExperimentalReward(interval_form="linear")
    back = TrainConfig.from_json(cfg.to_json())
    assert back == cfg and back.to_dict() == cfg.to_dict()
    assert back.env_options["start_vertices"] == [0, 5, 9]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 3
    with pytest.raises(TypeError):
        cfg.env_options["duration"] = 10.0  # read-only mapping
    assert cfg.replace(seed=4).seed == 4 and cfg.seed == 0
    bad = [
        ({"timesteps": 0}, "timesteps"),
        ({"time_gamma": 0.0}, "time_gamma"),
        ({"noise": 1.5}, "noise"),
        ({"vec_env": "threads"}, "vec_env"),
        ({"maps": ["ring"]}, "maps"),
        ({"max_vertices": 40}, "max_vertices"),
        ({"env_options": {"n_robots": 3}}, "set by TrainConfig.n_robots"),
        ({"env_options": {"durration": 9.0}}, "did you mean 'duration'"),
        ({"env_options": {"duration": -1.0}}, "duration"),
        ({"experimental": {"sq_weight": -1}}, "sq_weight"),
        ({"metric": "speed"}, "metric"),
        ({"map": ""}, "map"),
        ({"ppo": {"lr": object()}}, "JSON-serialisable"),
    ]
    for changes, match in bad:
        with pytest.raises(TrainConfigError, match=match):
            TrainConfig(**changes)
    with pytest.raises(TrainConfigError, match="did you mean 'timesteps'"):
        TrainConfig.from_dict({"time_steps": 100})
    with pytest.raises(TypeError, match="takes a TrainConfig"):
        train("ring", "out")


def test_cli_train_reports_a_bad_config(tmp_path, capsys):
    """patrol-env train checks its TrainConfig before anything runs: exit 2, the field named."""
    assert (
        cli_main(["train", "--map", "ring", "--timesteps", "0", "--out", str(tmp_path / "x")]) == 2
    )
    assert "TrainConfig.timesteps = 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_the_config_is_saved_beside_the_model(smoke_run):
    """train_config.json beside the model is the TrainConfig the run was given."""
    cfg = TrainConfig(
        map="ring",
        n_robots=2,
        timesteps=2048,
        n_envs=2,
        env_options={"duration": 200.0},
        ppo=SMALL_PPO,
        checkpoint_every=1024,
    )
    assert (Path(smoke_run.out_dir) / "train_config.json").is_file()
    assert TrainConfig.load(smoke_run.out_dir) == cfg
    assert TrainConfig.load(smoke_run.model_path) == cfg


@pytest.mark.parametrize("name", ["graph_cumberland_ft", "graph_cumberland_vs", "graph_ros"])
def test_old_saved_training_configs_load(name):
    """The committed models' env_config.json (saved before train_config.json) give their
    TrainConfig: the graph policy, its padding, the view options, the maps of the multi-map
    run, the interval weight of the visit-stats run; an old-style experimental term moves into
    ExperimentalReward."""
    cfg = TrainConfig.load(REPO / "examples" / "models" / name)
    meta = json.loads((REPO / "examples" / "models" / name / "env_config.json").read_text())
    assert cfg.policy == "graph" and cfg.max_vertices == 40 and cfg.average_reward
    assert (cfg.n_robots, cfg.env_options["fidelity"], cfg.timesteps) == (8, "ros", 5_000_000)
    assert cfg.reward_interval_weight == meta["view"].get("reward_interval_weight", 0.0)
    assert cfg.experimental == ExperimentalReward()
    assert cfg.ppo["policy_kwargs"] == {"features_extractor_kwargs": {"hidden": 32, "rounds": 3}}
    if name == "graph_ros":
        assert cfg.maps[0] == ("office", 8) and len(cfg.maps) == len(meta["view"]["maps"])
    assert TrainConfig.from_json(cfg.to_json()) == cfg
    old = {
        **meta,
        "view": {**meta["view"], "reward_sq_weight": 0.5, "reward_interval_form": "linear"},
        "dual": {"target": 60.0, "step": 0.5},
    }
    exp = TrainConfig.from_saved_meta(
        {**old, "view": {**old["view"], "reward_interval_weight": 0.7}}
    )
    assert exp.experimental == ExperimentalReward(
        sq_weight=0.5, interval_form="linear", interval_target=60.0, interval_step=0.5
    )
