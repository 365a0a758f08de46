"""MAPPO on the batched TorchRL env (agents/mappo.py): learning mechanics on a small map."""

from __future__ import annotations

import importlib.util
import math
import multiprocessing

import numpy as np
import pytest

import patrol_env

if importlib.util.find_spec("torchrl") is None or importlib.util.find_spec("sb3_contrib") is None:
    pytest.skip(
        "torchrl / sb3-contrib not installed (pip install 'patrol_env[marl,rl]')",
        allow_module_level=True,
    )


@pytest.fixture
def mappo():
    """agents.mappo with torchrl imported; torchrl sets multiprocessing's start method to
    "spawn" (torchrl/__init__.py), restored after."""
    before = multiprocessing.get_start_method(allow_none=True)
    import patrol_env.integrations.torchrl  # noqa: F401
    from agents import mappo as mod

    yield mod
    multiprocessing.set_start_method(before, force=True)


def small(mod, obs, **kw):
    base = dict(
        map="ring",
        n_robots=3,
        env_options={"duration": 120.0},
        obs=obs,
        num_envs=2,
        steps=48,
        epochs=2,
        minibatch=16,
        hidden=8,
        rounds=1,
        critic_hidden=16,
        minutes=None,
        max_frames=3 * 2 * 48,
        seed=1,
    )
    base.update(kw)
    return mod.MappoConfig(**base)


def params(net):
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def test_gae_by_hand(mappo):
    import torch

    rew = torch.tensor([[1.0], [2.0], [3.0]])
    val = torch.full((3, 1), 0.5)
    done = torch.tensor([[False], [True], [False]])
    adv, ret = mappo.gae(rew, val, torch.tensor([1.0]), done, gamma=0.9, lam=0.5)
    # t=2: 3 + 0.9*1.0 - 0.5 = 3.4; t=1 ends its episode: 2 - 0.5 = 1.5;
    # t=0: (1 + 0.9*0.5 - 0.5) + 0.9*0.5*1.5 = 1.625
    assert adv[:, 0].tolist() == pytest.approx([1.625, 1.5, 3.4])
    assert ret[:, 0].tolist() == pytest.approx([2.125, 2.0, 3.9])


def test_sample_draws_as_the_categorical_distribution(mappo):
    """The collection's draw: the same goals and log-probabilities as
    ``Categorical(logits=...).sample()`` / ``log_prob`` from the same generator state, masked
    goals (logit -1e9) never drawn."""
    import torch

    gen = torch.Generator().manual_seed(3)
    logits = torch.randn(200, 9, generator=gen) * 3.0
    logits[torch.rand(200, 9, generator=gen) < 0.5] = -1e9
    logits[:, 4] = 0.5  # every row has an allowed goal
    torch.manual_seed(11)
    a, logp = mappo._sample(logits)
    torch.manual_seed(11)
    dist = torch.distributions.Categorical(logits=logits)
    expect = dist.sample()
    assert torch.equal(a, expect)
    assert torch.equal(logp, dist.log_prob(expect))
    assert (logits.gather(-1, a[:, None]) > -1e8).all()


def test_buffer_keeps_one_graph_once_and_indexes_as_a_copy_would(mappo):
    """The rollout's graph entries: one map's edges kept as one graph expanded, a batch of
    several graphs concatenated; indexing either gives what indexing the concatenation
    gives."""
    import torch

    gen = torch.Generator().manual_seed(0)
    g1, g2 = torch.rand(2, 5, 5, generator=gen)

    def part(n, graph):
        return {
            "nodes": torch.rand(n, 5, 3, generator=gen),
            "edges": graph.expand(n, 5, 5).clone(),
            "node_mask": torch.ones(n, 5, dtype=torch.int8),
            "time": torch.rand(n, 1, generator=gen),
        }

    idx = torch.tensor([4, 0, 2, 2])
    for graphs in ((g1, g1, g1), (g1, g2, g1)):
        parts = [part(n, g) for n, g in zip((2, 1, 3), graphs)]
        plain = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
        kept = mappo._cat_obs(parts, True)
        assert (kept["edges"].stride(0) == 0) == (graphs[1] is g1)
        for k in plain:
            assert torch.equal(kept[k], plain[k])
            assert torch.equal(mappo._index_obs(kept, idx, True)[k], plain[k][idx])


@pytest.mark.parametrize("obs", ["graph", "flat"])
def test_training_mechanics(mappo, tmp_path, obs):
    import torch

    cfg = small(mappo, obs)
    env = mappo.make_env(cfg)
    torch.manual_seed(0)
    actor, critic = mappo.build_nets(cfg, env)
    env.close()
    a0, c0 = params(actor), params(critic)
    res = mappo.train_mappo(cfg, tmp_path, actor=actor, critic=critic)
    assert res["frames"] == cfg.max_frames and len(res["rows"]) == 3
    for row in res["rows"]:
        assert math.isfinite(row["loss_actor"]) and math.isfinite(row["loss_critic"])
        assert math.isfinite(row["entropy"]) and row["actor_trained"]
    assert any(not torch.equal(a0[k], v) for k, v in actor.state_dict().items())
    assert any(not torch.equal(c0[k], v) for k, v in critic.state_dict().items())
    last = res["last_batch"]
    # every sampled goal was allowed by its mask (the env would also reject it)
    assert last["mask"][torch.arange(len(last["action"])), last["action"]].all()
    # the actor's entries are exactly the deciding robots of each step, no others
    dec = last["deciding"]
    assert dec.shape == (cfg.steps, cfg.num_envs, cfg.n_robots)
    entries = set(zip(last["step"].tolist(), last["env"].tolist(), last["robot"].tolist()))
    assert entries == set(map(tuple, dec.nonzero().tolist()))
    assert len(entries) == len(last["action"])
    assert 0 < dec.sum() < dec.numel()  # some robots were not deciding at some steps
    assert all((tmp_path / f).is_file() for f in ("log.jsonl", "mappo.pt", "mappo_config.json"))


def test_critic_warmup_leaves_the_actor_alone(mappo, tmp_path):
    import torch

    cfg = small(mappo, "graph", critic_warmup=3)
    env = mappo.make_env(cfg)
    actor, critic = mappo.build_nets(cfg, env)
    env.close()
    a0, c0 = params(actor), params(critic)
    res = mappo.train_mappo(cfg, tmp_path, actor=actor, critic=critic)
    assert not any(r["actor_trained"] for r in res["rows"])
    assert all(torch.equal(a0[k], v) for k, v in actor.state_dict().items())
    assert any(not torch.equal(c0[k], v) for k, v in critic.state_dict().items())


@pytest.mark.parametrize("obs", ["graph", "flat"])
def test_saved_model_is_the_actor(mappo, tmp_path, obs):
    """save_model gives a model.zip that agents.load_policy runs: its action probabilities are
    the actor's masked softmax, and an episode with it keeps every goal valid."""
    import torch

    import agents

    cfg = small(mappo, obs, max_frames=2 * 48)
    res = mappo.train_mappo(cfg, tmp_path)
    mappo.save_model(cfg, res["actor"], tmp_path)
    policy = agents.load_policy("ppo", tmp_path, name="MAPPO")
    env = patrol_env.make(
        "ring",
        n_robots=3,
        duration=120.0,
        obs_mode=obs,
        **({"max_vertices": 20} if obs == "graph" else {}),
    )
    obs_d, _ = env.reset(seed=3)
    o = obs_d["robot_0"]
    mask = np.asarray(o["action_mask"], dtype=bool)
    p = policy.action_probabilities(o["observation"], mask)
    if obs == "graph":
        t = {
            k: torch.as_tensor(np.asarray(v, dtype=np.float32))[None]
            for k, v in o["observation"].items()
        }
    else:
        t = torch.as_tensor(np.asarray(o["observation"], dtype=np.float32))[None]
    with torch.no_grad():
        q = torch.softmax(mappo._masked_logits(res["actor"], t, torch.as_tensor(mask)[None]), -1)[
            0
        ].numpy()
    assert np.allclose(p, q, atol=1e-5)
    assert p[~mask].max(initial=0.0) < 1e-6
    opts = {
        "n_robots": 3,
        "duration": 120.0,
        "obs_mode": obs,
        **({"max_vertices": 20} if obs == "graph" else {}),
    }
    # invalid_action="raise": a masked goal would raise
    ref = [patrol_env.rollout(env, policy, seed=s) for s in (3, 4)]
    fast = mappo.evaluate_actor(res["actor"], "ring", [3, 4], obs=obs, **opts)
    for a, b in zip(ref, fast):
        for k in ("time_avg_idleness", "avg_idleness", "worst_idleness", "f_score"):
            assert a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k]))


def test_actor_from_model_refuses_a_visit_statistics_model(mappo):
    """A graph MaskablePPO model that reads the visit-statistics columns cannot become a MAPPO
    actor (the actor builds the columns without them): a clear error naming the way to evaluate
    it, not a shape mismatch deep in torch."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "models" / "graph_cumberland_vs"
    with pytest.raises(ValueError, match="obs_visit_stats=True.*patrol-env evaluate"):
        mappo.actor_from_model(path)
