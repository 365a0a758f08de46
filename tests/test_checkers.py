"""The ecosystem's own checkers on the env as a user builds it (docs/env.md, "Checkers"):
PettingZoo's API, seed and render tests on the parallel and AEC forms, Gymnasium's
``check_env`` on the decision view, TorchRL's ``check_env_specs`` and policy-less sampling on
the TorchRL env; with the default options, with every fidelity preset and with faults on."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

import patrol_env
from agents.decision_env import PatrolDecisionEnv
from patrol_env.config import FIDELITY_PRESETS

#: the faults a user turns on: robot failures (scheduled and random), lost exchanges, noise
FAULTS = dict(noise=0.1, exchange_loss=0.3, failures=[(20.0, 1)], failure_rate=2.0)
#: the settings of the checker runs: the defaults (as the issue's user wrote them), each
#: fidelity preset with faults, coordination messages lost on the agent-loop channel
SETTINGS = {
    "default": dict(n_robots=4, duration=600.0, noise=0.1),
    **{
        f"{f}+faults": dict(n_robots=4, duration=300.0, fidelity=f, **FAULTS)
        for f in FIDELITY_PRESETS
    },
    "ros+message_loss": dict(n_robots=4, duration=300.0, fidelity="ros", message_loss=0.3),
}


def _quiet(fn, *args, **kwargs):
    """Run a checker with its warnings silenced (they are advice: "dead last turn" for the
    failed robots that stay in the dicts, docs/env.md; the observation's zeros)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


@pytest.mark.parametrize("name", list(SETTINGS))
def test_parallel_seed_test(name):
    """``parallel_seed_test`` samples actions without the mask and compares the infos of two
    envs: it passes with the default ``invalid_action="keep"`` and undefined metrics -1.0."""
    opts = SETTINGS[name]
    _quiet(parallel_seed_test, lambda: patrol_env.make("office", **opts))


@pytest.mark.parametrize("name", list(SETTINGS))
def test_aec_seed_test(name):
    opts = SETTINGS[name]
    _quiet(seed_test, lambda: patrol_env.env("office", **opts))


@pytest.mark.parametrize("name", list(SETTINGS))
def test_parallel_api_test(name):
    _quiet(parallel_api_test, patrol_env.make("office", **SETTINGS[name]), num_cycles=1000)


@pytest.mark.parametrize("name", list(SETTINGS))
def test_aec_api_test(name):
    _quiet(api_test, patrol_env.env("office", **SETTINGS[name]), num_cycles=1000)


def test_render_test():
    def fn(render_mode=None):
        return patrol_env.env("office", n_robots=4, duration=60.0, render_mode=render_mode)

    _quiet(render_test, fn)


@pytest.mark.parametrize("name", ["default", "ros+faults"])
def test_checkers_see_no_nan(name):
    """No NaN (nor inf) in any info or observation a checker reads, at any step."""
    env = patrol_env.make("office", **SETTINGS[name])
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while True:
        for a in env.possible_agents:
            assert all(np.isfinite(v) for v in infos[a].values()), a
            assert np.isfinite(obs[a]["observation"]).all(), a
            assert int(obs[a]["action_mask"].sum()) >= 1
        if not env.agents:
            break
        acts = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}  # unmasked
        obs, rew, terms, truncs, infos = env.step(acts)
        assert all(np.isfinite(r) for r in rew.values())
    assert infos["robot_0"]["invalid_actions"] > 0  # the unmasked samples were replaced


def test_gymnasium_check_env_on_the_decision_view_as_documented():
    """``check_env`` on ``PatrolDecisionEnv("office")`` with default arguments (docs/agents.md)."""
    _quiet(check_env, PatrolDecisionEnv("office"))


@pytest.mark.parametrize("name", ["ros+faults", "ros+message_loss"])
def test_gymnasium_check_env_on_the_decision_view_with_faults(name):
    _quiet(check_env, PatrolDecisionEnv("office", **SETTINGS[name]))


def test_decision_view_counts_the_replaced_actions():
    env = PatrolDecisionEnv("office", n_robots=2, duration=100.0)
    obs, info = env.reset(seed=0)
    assert info["invalid_actions"] == 0
    bad = int(np.flatnonzero(~info["action_mask"])[0])
    obs, r, term, trunc, info = env.step(bad)
    assert info["invalid_actions"] == 1


# ---- TorchRL ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trl():
    pytest.importorskip("torchrl", reason="the TorchRL checkers need the marl extra")
    from patrol_env.integrations import torchrl as trl

    return trl


def _torchrl_env(trl, **kw):
    opts = dict(n_robots=3, duration=300.0, invalid_action="raise")
    opts.update(kw)
    return trl.PatrolTorchRLEnv("office", num_envs=2, **opts)


@pytest.mark.parametrize("faults", [False, True])
def test_torchrl_check_env_specs(trl, faults):
    from torchrl.envs.utils import check_env_specs

    env = _torchrl_env(trl, **(dict(FAULTS, fidelity="ros") if faults else {}))
    _quiet(check_env_specs, env, seed=0)


def test_torchrl_policy_less_sampling_respects_the_mask(trl):
    """``rollout`` with no policy, ``rand_step``, ``RandomPolicy(env.action_spec)`` and a
    policy-less ``Collector`` sample from the action spec (or a clone of it), whose mask the
    env updates every step: with ``invalid_action="raise"`` an action outside the mask would
    raise, and none is replaced."""
    from torchrl.collectors import Collector
    from torchrl.envs.utils import RandomPolicy

    env = _torchrl_env(trl, **FAULTS)
    env.set_seed(0)
    td = env.rollout(300, break_when_any_done=False)
    assert td.batch_size[1] == 300
    acts = td["robot", "action"]
    assert td["robot", "action_mask"].gather(-1, acts[..., None]).all()  # each in its mask
    td = env.reset()
    for _ in range(20):
        td = env.rand_step(td)
        assert td["robot", "action_mask"].gather(-1, td["robot", "action"][..., None]).all()
        td = env.step_mdp(td)
        if td["done"].any():
            td = env.reset()
    for spec in (env.full_action_spec, env.action_spec):
        td = env.rollout(200, RandomPolicy(spec), break_when_any_done=False)
        assert td.batch_size[1] == 200
    collector = Collector(env, None, frames_per_batch=100, total_frames=400)
    frames = sum(batch.numel() for batch in collector)
    collector.shutdown()
    assert frames == 400
    for sim in (e.sim for e in env.batch.envs):
        assert sim.invalid_actions == 0


def test_torchrl_action_spec_clones_share_the_live_mask(trl):
    """The spec's clones (what RandomPolicy and collectors keep) see each step's mask."""
    env = _torchrl_env(trl)
    clone = env.full_action_spec.clone()["robot", "action"]
    td = env.reset()
    for _ in range(5):
        assert (clone.mask == td["robot", "action_mask"]).all()
        td = env.step_mdp(env.rand_step(td))
    assert env.full_action_spec["robot", "action"].is_in(clone.rand())


# ---- the failed-robot rule in the batched and TorchRL envs -------------------------------------


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_batched_env_keeps_failed_robots_finite_with_one_action(obs_mode):
    benv = patrol_env.make_batch(
        "office", 2, n_robots=3, duration=200.0, failures=[(5.0, 1)], obs_mode=obs_mode
    )
    obs, info = benv.reset(seed=0)
    rng = np.random.default_rng(0)
    failed_seen = 0
    for _ in range(300):
        acts = rng.integers(0, benv.V, size=(2, benv.N))  # unmasked: replaced and counted
        obs, rew, term, trunc, info = benv.step(acts)
        leaves = obs["observation"].values() if obs_mode == "graph" else [obs["observation"]]
        assert all(np.isfinite(np.asarray(x, dtype=float)).all() for x in leaves)
        assert np.isfinite(obs["state"]).all() and np.isfinite(rew).all()
        assert all(np.isfinite(info[k]).all() for k in info if not k.startswith(("_", "final")))
        for k, env in enumerate(benv.envs):
            if not env.sim.alive[1]:
                failed_seen += 1
                assert not obs["deciding"][k, 1] and obs["robot_mask"][k, 1]
                assert int(obs["action_mask"][k, 1].sum()) == 1
                assert rew[k, 1] == rew[k, 0]  # the team reward
        if trunc.any():
            break
    assert failed_seen > 0


def test_torchrl_env_keeps_failed_robots_finite_with_one_action(trl):
    env = trl.PatrolTorchRLEnv(
        "office",
        num_envs=2,
        n_robots=3,
        duration=200.0,
        failures=[(5.0, 1)],
        episode_metrics=("avg_idleness", "consensus_time"),
    )
    env.set_seed(0)
    td = env.rollout(150, break_when_any_done=False)
    for key in td.keys(include_nested=True, leaves_only=True):
        value = td[key]
        if value.is_floating_point():
            assert value.isfinite().all(), key
    late = td[:, -1]
    assert (late["robot", "action_mask"][:, 1].sum(-1) == 1).all()
    assert not late["robot", "deciding"][:, 1].any()
