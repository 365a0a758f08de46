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
from agents.evaluate import compare, comparison_table, evaluate  # noqa: E402
from agents.train import dual_update, train  # noqa: E402
from patrol_env.cli import main as cli_main  # noqa: E402
from patrol_env.policies import resolve_policy  # noqa: E402
from tests.helpers import line_graph  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SMALL_PPO = {"n_steps": 512, "batch_size": 128, "n_epochs": 4, "gamma": 0.95,
             "policy_kwargs": {"net_arch": [64, 64]}}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """A 2048-decision run on the built-in ring with 2 robots and 2 envs."""
    out = tmp_path_factory.mktemp("smoke")
    res = train("ring", 2, 2048, out, n_envs=2, env_options={"duration": 200.0},
                ppo_kwargs=SMALL_PPO, checkpoint_every=1024, progress=False)
    return res


def test_training_writes_model_config_checkpoints_and_csv_log(smoke_run):
    """A smoke run saves model.zip, env_config.json, checkpoints and a CSV progress log."""
    out = Path(smoke_run.out_dir)
    assert smoke_run.timesteps >= 2048 and Path(smoke_run.model_path) == out / "model.zip"
    meta = json.loads((out / "env_config.json").read_text())
    assert meta["patrol_config"]["n_robots"] == 2 and meta["patrol_config"]["duration"] == 200.0
    assert meta["view"]["attribution"] == "robot" and meta["finished"]
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
    assert "time/total_timesteps" in (out / "logs" / "progress.csv").read_text()


def test_loaded_model_is_a_policy_for_rollout(smoke_run):
    """load_policy gives a baselines-protocol policy that rollout runs with valid actions."""
    pol = load_policy("ppo", smoke_run.out_dir)
    assert isinstance(pol, LearnedPolicy) and pol.action_mode == "neighbors"
    env = patrol_env.make("ring", n_robots=2, duration=200.0)  # invalid actions would raise
    s = patrol_env.rollout(env, pol, seed=0)
    assert s["algorithm"] == "PPO" and s["decisions"] > 0 and s["invalid_actions"] == 0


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


def test_idleness_scale_is_rescaled_to_the_training_convention(smoke_run):
    """On an env with another idleness_scale the policy makes the same choices."""
    pol = load_policy("ppo", smoke_run.out_dir)
    a = patrol_env.rollout(patrol_env.make("ring", n_robots=2, duration=200.0), pol, seed=0)
    b = patrol_env.rollout(patrol_env.make("ring", n_robots=2, duration=200.0,
                                           idleness_scale=37.0), pol, seed=0)
    assert a["distance"] == b["distance"] and a["avg_idleness"] == b["avg_idleness"]


def test_resolve_policy_accepts_ppo_path(smoke_run):
    """The registry's resolve_policy turns ppo:PATH (dir or zip) into the learned policy."""
    assert isinstance(resolve_policy(f"ppo:{smoke_run.out_dir}"), LearnedPolicy)
    assert resolve_policy(f"maskable_ppo:{smoke_run.model_path}").name == "PPO"


def test_deterministic_policy_is_reproducible_and_stochastic_is_seeded(smoke_run):
    """Same seed, same summary; stochastic choices come from the per-episode generator."""
    env = patrol_env.make("ring", n_robots=2, duration=200.0)
    for det in (True, False):
        pol = load_policy("ppo", smoke_run.out_dir, deterministic=det)
        a = patrol_env.rollout(env, pol, seed=4)
        b = patrol_env.rollout(env, pol, seed=4)
        assert a["avg_idleness"] == b["avg_idleness"] and a["distance"] == b["distance"]


def test_evaluate_gives_the_baselines_summary_metrics(smoke_run):
    """evaluate rebuilds the training env and returns one rollout summary per seed."""
    out = evaluate(smoke_run.out_dir, seeds=[0, 1])
    ref = patrol_env.rollout(patrol_env.make("ring", n_robots=2, duration=200.0),
                             baselines.make("RAND"), seed=0)
    assert [s["seed"] for s in out] == [0, 1]
    assert set(ref) <= set(out[0]) and out[0]["time"] == 200.0


def test_compare_skips_baselines_that_cannot_be_imported(smoke_run, monkeypatch):
    """A registered but unimportable baseline is listed as missing, the others run."""
    monkeypatch.setitem(baselines.ALGORITHMS, "NOTYET", "baselines.not_written_yet:Nope")
    res = compare(smoke_run.out_dir, seeds=[0], baselines=["RAND", "NOTYET"])
    assert list(res) == ["PPO", "RAND"] and "NOTYET" in res.missing
    table = comparison_table(res)
    assert "RAND" in table and "skipped NOTYET" in table


def test_policy_rejects_a_map_of_another_size(smoke_run):
    """Evaluating on a map whose observation size differs is a clear error."""
    pol = load_policy("ppo", smoke_run.out_dir)
    with pytest.raises(ValueError, match="observations of shape"):
        pol.reset(patrol_env.make("office", n_robots=2), seed=0)


def test_load_policy_rejects_unknown_kind(smoke_run):
    """An unknown model kind raises ValueError listing the known ones."""
    with pytest.raises(ValueError, match="known: ppo"):
        load_policy("dqn", smoke_run.out_dir)


def test_cli_train_and_evaluate(tmp_path, capsys):
    """patrol-env train writes a model; patrol-env evaluate prints the comparison table."""
    out = tmp_path / "cli"
    assert cli_main(["train", "--map", "ring", "--robots", "2", "--timesteps", "512",
                     "--duration", "100", "--out", str(out), "--no-progress",
                     "--checkpoint-every", "0"]) == 0
    assert (out / "model.zip").is_file()
    assert cli_main(["evaluate", str(out), "--seeds", "1", "--baselines", "RAND"]) == 0
    text = capsys.readouterr().out
    assert "PPO" in text and "RAND" in text and "avg_idleness" in text


def test_cli_train_fidelity_squared_weight_and_init_model(tmp_path, capsys):
    """--fidelity, --reward-sq-weight, --reward-visit-bonus and --reward-interval-weight reach the saved env config;
    --init-model continues the saved model (its weights, not a fresh network); evaluate
    --fidelity overrides it."""
    import torch
    from sb3_contrib import MaskablePPO

    first, second = tmp_path / "a", tmp_path / "b"
    common = ["train", "--map", "ring", "--robots", "2", "--timesteps", "256", "--duration",
              "100", "--no-progress", "--checkpoint-every", "0"]
    assert cli_main([*common, "--fidelity", "ros", "--reward-sq-weight", "0.5",
                     "--reward-visit-bonus", "30", "--reward-interval-weight", "0.25",
                     "--reward-interval-form", "continuous", "--out", str(first)]) == 0
    meta = json.loads((first / "env_config.json").read_text())
    assert meta["patrol_config"]["fidelity"] == "ros"
    assert meta["view"]["reward_sq_weight"] == 0.5
    assert meta["view"]["reward_visit_bonus"] == 30.0
    assert meta["view"]["reward_interval_weight"] == 0.25
    assert meta["view"]["reward_interval_form"] == "continuous"
    assert cli_main([*common, "--fidelity", "ros", "--init-model", str(first / "model.zip"),
                     "--seed", "1", "--out", str(second)]) == 0
    a = MaskablePPO.load(str(first / "model.zip"), device="cpu").policy.state_dict()
    b = MaskablePPO.load(str(second / "model.zip"), device="cpu").policy.state_dict()
    from agents.train import PPO_DEFAULTS

    fresh = MaskablePPO("MlpPolicy", PatrolDecisionEnv("ring", n_robots=2, duration=100.0),
                        seed=1, device="cpu",
                        policy_kwargs=PPO_DEFAULTS["policy_kwargs"]).policy.state_dict()
    key = next(k for k in a if k.endswith("weight"))
    # continued: moved from the first model by a few gradient steps, far less than a fresh
    # initialisation with the second run's seed differs from it
    assert float(torch.norm(b[key] - a[key])) < 0.5 * float(torch.norm(fresh[key] - a[key]))
    capsys.readouterr()
    rows = {}
    for fid in ("graph", "ros"):
        assert cli_main(["evaluate", str(first), "--seeds", "1", "--fidelity", fid,
                         "--json"]) == 0
        rows[fid] = json.loads(capsys.readouterr().out.splitlines()[0])
        direct = evaluate(str(first), seeds=[0], fidelity=fid)[0]
        assert rows[fid]["time_avg_idleness"] == pytest.approx(direct["time_avg_idleness"])
    assert rows["graph"]["time_avg_idleness"] != rows["ros"]["time_avg_idleness"]


def test_dual_update_by_hand():
    """w + step * (value - target) / target, never below 0."""
    assert dual_update(0.5, 66.0, 60.0, 1.0) == pytest.approx(0.6)
    assert dual_update(0.5, 54.0, 60.0, 2.0) == pytest.approx(0.3)
    assert dual_update(0.05, 30.0, 60.0, 1.0) == 0.0


def test_interval_target_updates_the_weight_after_every_episode(tmp_path):
    """train(..., interval_target=T): each finished episode's average idleness moves the weight
    by dual_update, in order from the starting weight, and the envs use it (a weight of 0
    makes the interval term vanish; the set-up errors name what is missing)."""
    out = tmp_path / "dual"
    train("office", 3, 1200, out, n_envs=2, progress=False, checkpoint_every=0,
          env_options={"duration": 150.0},
          view_options={"reward_interval_weight": 0.5, "reward_interval_form": "continuous"},
          interval_target=20.0, interval_step=0.5)
    dual = json.loads((out / "env_config.json").read_text())["dual"]
    assert dual["target"] == 20.0 and dual["step"] == 0.5 and len(dual["history"]) >= 4
    w = 0.5
    for value, new in dual["history"]:
        w = dual_update(w, value, 20.0, 0.5)
        assert new == pytest.approx(w, abs=1e-5)
    assert dual["weight"] == pytest.approx(w, abs=1e-5)
    with pytest.raises(ValueError, match="reward_interval_weight > 0"):
        train("office", 3, 100, tmp_path / "bad", progress=False, interval_target=20.0)
    env = PatrolDecisionEnv("office", n_robots=3, duration=150.0, reward="none",
                            reward_interval_weight=0.5, reward_interval_form="continuous")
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


def test_maskable_ppo_beats_rand_on_a_line(tmp_path):
    """On a 7-vertex line with dead ends, a short MaskablePPO run beats RAND's avg idleness."""
    g = line_graph([5.0] * 6)
    res = train(g, 1, 8192, tmp_path, seed=0,
                env_options={"duration": 600.0}, ppo_kwargs=SMALL_PPO, checkpoint_every=0,
                progress=False)
    env = patrol_env.make(g, n_robots=1, duration=2000.0)
    ppo = [patrol_env.rollout(env, load_policy("ppo", res.out_dir), seed=s) for s in range(5)]
    rand = [patrol_env.rollout(env, baselines.make("RAND"), seed=s) for s in range(5)]
    assert all(s["vertices_not_revisited"] == 0 for s in ppo)
    assert np.mean([s["avg_idleness"] for s in ppo]) < 0.95 * np.mean(
        [s["avg_idleness"] for s in rand])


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
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                       env={"PYTHONPATH": str(REPO), "PATH": ""}, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "HINT True" in r.stdout


def test_learned_model_is_one_more_algorithm_in_a_study(smoke_run, tmp_path):
    """A study with --alg ppo:PATH stores its runs and the report's tables list it."""
    from patrol_env.study import StudySpec, load_results, run_study, write_report

    spec = StudySpec(name="with_ppo", algorithms=("RAND", f"ppo:{smoke_run.out_dir}"),
                     seeds=(0, 1), grid={"noise": (0.0,)},
                     config={"map": "ring", "n_robots": 2, "duration": 200.0})
    db = tmp_path / "ppo.sqlite"
    run_study(spec, db, workers=1, quiet=True)
    df = load_results(db)
    assert len(df) == 4 and set(df["status"]) == {"done"}
    out = write_report(db, tmp_path / "report")
    md = Path(out["markdown"]).read_text()
    assert f"| ppo:{smoke_run.out_dir} |" in md and "| RAND |" in md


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
