"""The message-passing graph policy, training across maps, and the honest yardsticks of
evaluation (needs the RL extras)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sb3_contrib", reason="the RL extras (patrol_env[rl]) are not installed")

import torch  # noqa: E402

import patrol_env  # noqa: E402
from agents import load_policy  # noqa: E402
from agents.evaluate import Results, compare, comparison_table  # noqa: E402
from agents.graph_policy import GraphExtractor  # noqa: E402
from agents.train import TrainConfig, budget_fraction, train  # noqa: E402

SMALL = {"n_steps": 256, "batch_size": 128, "n_epochs": 2}


def _tensors(obs):
    return {k: torch.as_tensor(np.asarray(v, dtype=np.float32))[None] for k, v in obs.items()}


def test_extractor_is_equivariant_to_vertex_relabelling():
    """Renumbering the vertices renumbers the goal logits the same way and leaves the value
    features unchanged: the network does not depend on a vertex numbering."""
    torch.manual_seed(0)
    env = patrol_env.make("office", n_robots=3, obs_mode="graph", max_vertices=44)
    obs, _ = env.reset(seed=0)
    o = obs["robot_1"]["observation"]
    ext = GraphExtractor(env.observation_space("robot_1")["observation"], hidden=16, rounds=2)
    perm = np.concatenate([np.random.default_rng(1).permutation(40), np.arange(40, 44)])
    p = {
        "nodes": o["nodes"][perm],
        "edges": o["edges"][np.ix_(perm, perm)],
        "node_mask": o["node_mask"][perm],
        "robot": o["robot"],
        "time": o["time"],
    }
    with torch.no_grad():
        a, b = ext(_tensors(o))[0].numpy(), ext(_tensors(p))[0].numpy()
    np.testing.assert_allclose(b[:44], a[:44][perm], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(b[44:], a[44:], rtol=1e-4, atol=1e-5)


def test_extractor_on_no_entries_gives_empty_outputs_that_backpropagate():
    """A batch of 0 entries (e.g. a minibatch where no robot decided) gives (0, V) logits and
    (0, V + value) features, masked or not, and a loss over them backpropagates (zero
    gradients, or none for weights it does not reach) instead of failing in the message
    passing."""
    torch.manual_seed(0)
    env = patrol_env.make("office", n_robots=3, obs_mode="graph", max_vertices=44)
    obs, _ = env.reset(seed=0)
    ext = GraphExtractor(env.observation_space("robot_1")["observation"], hidden=16, rounds=2)
    one = _tensors(obs["robot_1"]["observation"])
    empty = {k: v[:0] for k, v in one.items()}
    full = ext(one)
    out = ext(empty)
    assert out.shape == (0, full.shape[1])
    assert ext.logits(empty).shape == (0, 44)
    masked = ext.logits(empty, torch.zeros(0, 44, dtype=torch.bool))
    assert masked.shape == (0, 44)
    (out.sum() + masked.sum()).backward()
    grads = [p.grad for p in ext.parameters()]
    assert any(g is not None for g in grads)
    assert all(g is None or not g.any() for g in grads)
    # and a non-empty batch after it is unchanged by the empty call
    torch.testing.assert_close(ext(one), full)


@pytest.fixture(scope="module")
def graph_run(tmp_path_factory):
    """A brief graph-policy run on two small maps with two team sizes, random starts."""
    out = tmp_path_factory.mktemp("graph")
    cfg = TrainConfig(
        map="ring",
        n_robots=2,
        timesteps=1024,
        env_options={"duration": 150.0, "start_vertices": "random"},
        ppo=SMALL,
        checkpoint_every=0,
        policy="graph",
        maps=[("ring", 2), ("grid", 3)],
        max_vertices=30,
    )
    return train(cfg, out, progress=False)


@pytest.mark.slow
def test_graph_policy_runs_on_a_map_and_team_size_it_never_saw(graph_run):
    """Trained on ring/2 and grid/3, the policy drives corridor with 4 robots."""
    pol = load_policy("ppo", graph_run.out_dir)
    env = patrol_env.make("corridor", n_robots=4, duration=150.0, obs_mode="graph", max_vertices=30)
    s = patrol_env.rollout(env, pol, seed=0)  # an invalid action would raise
    assert s["decisions"] > 0 and s["invalid_actions"] == 0
    res = compare(
        graph_run.out_dir,
        map="corridor",
        n_robots=4,
        start_vertices=None,
        seeds=[0],
        baselines=["CR"],
    )
    label = f"PPO {Path(graph_run.out_dir).name}"
    assert set(res) == {label, "CR"}
    assert res[label][0]["decisions"] == s["decisions"]  # compare runs the same episode
    with pytest.raises(ValueError, match="obs_mode='graph'"):
        pol.reset(patrol_env.make("corridor"), seed=0)
    with pytest.raises(ValueError, match="obs_visit_stats=False"):
        pol.reset(patrol_env.make("corridor", obs_mode="graph", obs_visit_stats=True), seed=0)


@pytest.mark.slow
def test_a_model_trained_on_small_maps_drives_a_larger_map_for_a_whole_episode(graph_run):
    """Trained only on maps of at most 30 vertices (padding 30), the saved model drives
    office (40 vertices) for a whole episode, re-padded at load time without retraining:
    every goal it picks is masked valid and a neighbour of the robot's vertex; evaluate,
    compare and ``patrol-env run`` accept the larger map too."""
    from agents.policy import read_meta
    from patrol_env.maps import resolve_map

    meta = read_meta(graph_run.out_dir)
    sizes = [resolve_map(m).n_vertices for m, _ in meta["view"]["maps"]]
    assert max(sizes) <= 30 and meta["patrol_config"]["max_vertices"] == 30
    pol = load_policy("ppo", graph_run.out_dir)
    env = patrol_env.make("office", n_robots=5, duration=300.0, **pol.env_options)
    graph = env.unwrapped.graph
    assert graph.n_vertices > max(sizes)
    obs, infos = env.reset(seed=3)
    pol.reset(env, seed=3)
    checked = 0
    while env.agents:
        actions = pol.act(obs, infos)
        for a, info in infos.items():
            if info["decision"]:
                g = actions[a]
                assert obs[a]["action_mask"][g] and g in graph.neighbors[info["vertex"]]
                checked += 1
        obs, _, _, _, infos = env.step(actions)
    s = env.unwrapped.summary()
    assert checked == s["decisions"] > 50 and s["invalid_actions"] == 0
    assert s["vertices_not_revisited"] < graph.n_vertices  # it moved around the map
    res = compare(
        graph_run.out_dir,
        map="office",
        n_robots=5,
        duration=300.0,
        start_vertices=None,
        seeds=[0],
        baselines=["CR"],
    )
    label = f"PPO {Path(graph_run.out_dir).name}"
    assert set(res) == {label, "CR"} and res[label][0]["invalid_actions"] == 0


@pytest.mark.slow
def test_padding_does_not_change_the_policy(graph_run):
    """The same episode at three paddings (none, 30 and 64 rows on a 25-vertex map): the
    re-padded network gives the same action probabilities on the map's vertices, so the
    trajectories are identical."""
    from sb3_contrib import MaskablePPO

    from agents.policy import fit_graph_policy

    model = MaskablePPO.load(graph_run.model_path, device="cpu")
    assert fit_graph_policy(model, 30) is model.policy
    envs = {
        V: patrol_env.make("grid", n_robots=3, duration=150.0, obs_mode="graph", max_vertices=V)
        for V in (None, 30, 64)
    }
    probs = {}
    for V, e in envs.items():
        first = e.reset(seed=2)[0]["robot_1"]
        o, mask = first["observation"], np.asarray(first["action_mask"], dtype=bool)
        net = fit_graph_policy(model, o["nodes"].shape[0])
        with torch.no_grad():
            t, _ = net.obs_to_tensor(o)
            dist = net.get_distribution(t, action_masks=mask[None])
            probs[V] = dist.distribution.probs[0].numpy()
    assert probs[None].shape == (25,) and probs[64].shape == (64,)
    for V in (30, 64):
        np.testing.assert_allclose(probs[V][:25], probs[None], rtol=1e-5, atol=1e-7)
        assert not probs[V][25:].any()  # padding vertices are masked
    pol = load_policy("ppo", graph_run.out_dir)
    runs = [patrol_env.rollout(e, pol, seed=2) for e in envs.values()]
    assert len({(r["decisions"], r["distance"], r["time_avg_idleness"]) for r in runs}) == 1


@pytest.mark.slow
def test_patrol_env_run_builds_the_graph_env_for_a_graph_model(graph_run, capsys):
    """``patrol-env run --alg ppo:DIR`` applies the model's env options (graph observation)."""
    import json

    from patrol_env.cli import main

    assert (
        main(
            [
                "run",
                "--alg",
                f"ppo:{graph_run.out_dir}",
                "--map",
                "corridor",
                "--robots",
                "3",
                "--duration",
                "100",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["config"]["obs_mode"] == "graph" and out["config"]["max_vertices"] is None
    assert out["invalid_actions"] == 0
    assert (
        main(
            [
                "run",
                "--alg",
                f"ppo:{graph_run.out_dir}",
                "--map",
                "office",
                "--robots",
                "3",
                "--duration",
                "100",
                "--json",
            ]
        )
        == 0
    )  # more vertices than its padding
    out = json.loads(capsys.readouterr().out)
    assert out["invalid_actions"] == 0 and out["decisions"] > 0


@pytest.mark.slow
def test_training_logs_the_headline_metrics(graph_run):
    text = (__import__("pathlib").Path(graph_run.out_dir) / "logs" / "progress.csv").read_text()
    for k in ("time_avg_idleness", "longest_gap", "vertices_not_revisited"):
        assert f"patrol/{k}" in text.splitlines()[0]
    assert graph_run.metric == "time_avg_idleness" and graph_run.last_metrics


def _fake(alg_values):
    res = Results()
    for alg, (tai, avg, nr, f) in alg_values.items():
        res[alg] = [
            {
                "time_avg_idleness": tai,
                "avg_idleness": avg,
                "worst_idleness": 10.0,
                "longest_gap": 20.0,
                "vertices_not_revisited": nr,
                "f_score": f,
            }
        ]
    return res


def test_table_ranks_by_the_metric_and_flags_neglect():
    """A neglectful policy with the best avg_idleness ranks last on time-averaged idleness."""
    res = _fake(
        {"PPO": (120.0, 10.0, 16, 0.5), "CR": (60.0, 59.0, 0, 0.9), "CBLS": (80.0, 54.0, 0, 1.0)}
    )
    rows = [line.split()[:2] for line in comparison_table(res).splitlines()[2:5]]
    assert rows == [["1", "CR"], ["2", "CBLS"], ["3", "PPO"]]
    assert "NEGLECT: 16 vertices never revisited" in comparison_table(res)
    rows = [
        line.split()[1] for line in comparison_table(res, metric="avg_idleness").splitlines()[2:5]
    ]
    assert rows == ["PPO", "CBLS", "CR"]
    rows = [line.split()[1] for line in comparison_table(res, metric="f_score").splitlines()[2:5]]
    assert rows == ["CBLS", "CR", "PPO"]  # higher is better
    with pytest.raises(ValueError, match="metric"):
        comparison_table(res, metric="speed")


def test_budget_fraction_follows_whichever_budget_binds():
    assert budget_fraction(100, 1000, 30.0, 60.0) == 0.5  # time binds
    assert budget_fraction(900, 1000, 30.0, 60.0) == 0.9  # steps bind
    assert budget_fraction(100, 1000, 5.0, None) == 0.1
    assert budget_fraction(2000, 1000, 0.0, None) == 1.0


@pytest.mark.slow
def test_study_runs_a_graph_model_with_the_env_it_needs(graph_run, tmp_path):
    """The study gives a graph model's jobs the graph observation at no padding (the
    baselines' jobs keep the flat default), its episodes are those of a direct rollout, the
    report keeps one scenario, and a map larger than the model's training padding runs."""
    from patrol_env.study import StudySpec, load_results, run_study
    from patrol_env.study.report import scenarios

    alg = f"ppo:{graph_run.out_dir}"
    spec = StudySpec(
        name="graph_ppo",
        algorithms=("CR", alg),
        seeds=(0, 1),
        grid={"noise": (0.0,)},
        config={"map": "corridor", "n_robots": 3, "duration": 150.0},
    )
    jobs = spec.jobs()
    by_alg = {j.algorithm: j.config for j in jobs}
    assert (by_alg[alg]["obs_mode"], by_alg[alg]["max_vertices"]) == ("graph", None)
    assert (by_alg["CR"]["obs_mode"], by_alg["CR"]["max_vertices"]) == ("flat", None)
    db = tmp_path / "g.sqlite"
    run_study(spec, db, workers=1, quiet=True)
    df = load_results(db)
    assert len(df) == 4 and set(df["status"]) == {"done"}
    env = patrol_env.make("corridor", n_robots=3, duration=150.0, obs_mode="graph")
    direct = patrol_env.rollout(env, load_policy("ppo", graph_run.out_dir), seed=1)
    row = df[(df["algorithm"] == f"PPO {Path(graph_run.out_dir).name}") & (df["seed"] == 1)].iloc[0]
    assert row["decisions"] == direct["decisions"]
    assert row["time_avg_idleness"] == pytest.approx(direct["time_avg_idleness"])
    assert len(scenarios(df)) == 1
    big = StudySpec(
        name="bigger",
        algorithms=(alg,),
        seeds=(0,),
        grid={"noise": (0.0,)},
        config={"map": "office", "n_robots": 3, "duration": 100.0},
    )
    run_study(big, tmp_path / "big.sqlite", workers=1, quiet=True)
    df = load_results(tmp_path / "big.sqlite")
    assert list(df["status"]) == ["done"] and df["invalid_actions"].iloc[0] == 0


@pytest.mark.slow
def test_a_model_without_visit_stats_is_widened_exactly(graph_run):
    """--init-model of a graph model trained without obs_visit_stats, into an env with them:
    the new columns start with zero weights, so every logit and value is the old model's."""
    from sb3_contrib import MaskablePPO

    from agents.train import GRAPH_POLICY_KWARGS, PPO_DEFAULTS, _check_init, _load_init, make_venv

    opts = {"n_robots": 2, "duration": 150.0, "obs_mode": "graph", "max_vertices": 30}
    venv = make_venv("ring", {**opts, "obs_visit_stats": True}, {}, 1, 0, "dummy")
    init = _check_init(graph_run.model_path, venv.observation_space, "graph", trust_model=False)
    assert init[2] is False  # widened from the weights alone: no trust needed
    new = _load_init(
        init, venv, 0, 0, {**PPO_DEFAULTS, **SMALL, "policy_kwargs": GRAPH_POLICY_KWARGS}
    )
    old = MaskablePPO.load(graph_run.model_path, device="cpu")
    env = patrol_env.make("ring", **opts, obs_visit_stats=True)
    obs, _ = env.reset(seed=1)
    for _ in range(5):  # a few steps, so that the visit-stat columns are not all trivial
        obs, *_ = env.step({a: int(np.flatnonzero(obs[a]["action_mask"])[0]) for a in obs})
    o = obs["robot_0"]["observation"]
    assert o["nodes"][:, 6].any()
    plain = {**o, "nodes": o["nodes"][:, :6]}
    with torch.no_grad():
        a = new.policy.features_extractor(_tensors(o)).numpy()
        b = old.policy.features_extractor(_tensors(plain)).numpy()
        va = new.policy.predict_values(_tensors(o)).numpy()
        vb = old.policy.predict_values(_tensors(plain)).numpy()
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(va, vb, rtol=1e-6, atol=1e-6)
    venv.close()
    flat = make_venv("ring", {"n_robots": 2, "duration": 150.0}, {}, 1, 0, "dummy")
    with pytest.raises(ValueError, match="observation space"):
        _check_init(graph_run.model_path, flat.observation_space, "mlp", trust_model=True)
    flat.close()


MODELS = sorted((Path(__file__).resolve().parents[1] / "examples" / "models").glob("*/model.zip"))


@pytest.mark.parametrize("zip_path", MODELS, ids=lambda p: p.parent.name)
@pytest.mark.slow
def test_committed_models_act_the_same_at_their_padding_and_at_none(zip_path):
    """Every committed graph model drives cumberland the same way with the env padded to its
    training padding (its own network) and with the env unpadded (the re-padded network)
    and also with a larger padding; on a map larger than its padding it gives valid goals."""
    from patrol_env.maps import builtin_map

    pol = load_policy("ppo", zip_path)
    pad = pol.model.observation_space["nodes"].shape[0]
    opts = {**pol.env_options, "n_robots": 8, "fidelity": "ros", "duration": 300.0}
    runs = [
        patrol_env.rollout(
            patrol_env.make("cumberland", **{**opts, "max_vertices": V}), pol, seed=0
        )
        for V in (pad, None, pad + 24)
    ]
    assert len({(r["decisions"], r["distance"], r["time_avg_idleness"]) for r in runs}) == 1
    grid = builtin_map("grid", rows=8, cols=8)  # 64 vertices, more than the padding
    assert grid.n_vertices > pad
    s = patrol_env.rollout(patrol_env.make(grid, **opts), pol, seed=0)  # invalid goals raise
    assert s["decisions"] > 0 and s["invalid_actions"] == 0
