"""The native RLlib env (patrol_env/integrations/rllib.py): only deciding robots are observed,
rewards add up to the parallel env's, RLlib's own env check passes, and PPO trains with the
example script on a local Ray cluster (needs the ``rllib`` extra)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="needs the rllib extra: pip install 'patrol_env[rllib]'")

import patrol_env  # noqa: E402
from patrol_env.integrations.rllib import PatrolRLlibEnv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"map": "office", "n_robots": 3, "duration": 300.0}


def _run(env, seed, policy):
    """One episode; returns (steps, observed agents per step, summed rewards per agent)."""
    obs, infos = env.reset(seed=seed)
    seen, totals = [sorted(obs)], dict.fromkeys(env.possible_agents, 0.0)
    while True:
        obs, rew, terms, truncs, infos = env.step({a: policy(a, o) for a, o in obs.items()})
        seen.append(sorted(obs))
        for a, r in rew.items():
            totals[a] += r
        assert set(rew) == set(obs) == set(infos)
        if truncs["__all__"]:
            return seen, totals, obs, truncs, infos


def _lowest_valid(agent, o):
    return int(np.flatnonzero(o["action_mask"])[0])


def test_only_deciding_robots_are_observed_and_returns_match_the_parallel_env():
    env = PatrolRLlibEnv(SMALL)
    par = patrol_env.make(SMALL["map"], n_robots=3, duration=300.0, invalid_action="keep")
    seen, totals, last, truncs, infos = _run(env, 4, _lowest_valid)
    # the same actions on the parallel env, step by step: its deciding robots are the observed
    pobs, pinfos = par.reset(seed=4)
    ret = dict.fromkeys(par.possible_agents, 0.0)
    k = 0
    while par.agents:
        deciding = sorted(a for a in par.agents if pinfos[a]["decision"])
        assert deciding == seen[k]
        acts = {a: int(np.flatnonzero(pobs[a]["action_mask"])[0]) for a in par.agents}
        pobs, prew, _, _, pinfos = par.step(acts)
        for a, r in prew.items():
            ret[a] += r
        k += 1
    assert k == len(seen) - 1
    assert seen[-1] == env.possible_agents  # every robot gets its last observation
    assert truncs == {**dict.fromkeys(env.possible_agents, True), "__all__": True}
    for a in env.possible_agents:
        assert totals[a] == pytest.approx(ret[a], rel=1e-12, abs=1e-12)
    # the last infos hold the team metrics, equal to the parallel env's summary
    assert infos["robot_0"]["time_avg_idleness"] == pytest.approx(
        par.summary()["time_avg_idleness"]
    )
    assert env.env.sim.invalid_actions == 0


def test_observation_layout_is_the_masking_modules():
    env = PatrolRLlibEnv(SMALL)
    obs, _ = env.reset(seed=0)
    space = env.observation_spaces["robot_0"]
    assert set(space.spaces) == {"observations", "action_mask"}
    for o in obs.values():
        assert space.contains(o)
        assert o["action_mask"].dtype == np.float32
        assert o["action_mask"].sum() >= 1


def test_random_actions_outside_the_mask_are_kept_and_counted():
    env = PatrolRLlibEnv(SMALL)
    rng = np.random.default_rng(0)
    m = env.env.n_vertices

    def anything(agent, o):
        return int(rng.integers(m))

    _run(env, 1, anything)
    assert env.env.sim.invalid_actions > 0


def test_graph_observations_are_refused():
    with pytest.raises(ValueError, match="obs_mode"):
        PatrolRLlibEnv({**SMALL, "obs_mode": "graph"})


def test_rllib_env_check_passes():
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    check_multiagent_environments(PatrolRLlibEnv(SMALL))


@pytest.mark.slow
def test_train_rllib_example_two_iterations_two_runners(tmp_path):
    """The documented example: 2 iterations of masked PPO with 2 env runners on a local Ray
    cluster, one line per iteration, finite figures."""
    cmd = [
        sys.executable,
        str(ROOT / "examples" / "train_rllib.py"),
        "--map",
        "office",
        "--robots",
        "3",
        "--fidelity",
        "graph",
        "--duration",
        "200",
        "--env-runners",
        "2",
        "--iterations",
        "2",
        "--batch",
        "400",
        "--out",
        str(tmp_path / "run"),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("iter ")]
    assert len(lines) == 2, out.stdout
    for n, ln in enumerate(lines, 1):
        f = ln.split()
        assert f[0:2] == ["iter", str(n)] and f[2] == "env_steps/s" and f[4] == "decisions/s"
        assert float(f[3]) > 0 and float(f[5]) > 0 and f[6] == "return"
    assert (tmp_path / "run" / "module").is_dir()


def test_a_failed_robot_is_not_observed_until_the_end_and_nothing_is_nan():
    env = PatrolRLlibEnv({**SMALL, "failures": ((60.0, 1),)})
    obs, _ = env.reset(seed=2)
    after = []
    while True:
        obs, rew, _, truncs, _ = env.step({a: _lowest_valid(a, o) for a, o in obs.items()})
        for o in obs.values():
            assert np.isfinite(o["observations"]).all() and o["action_mask"].sum() >= 1
        assert all(np.isfinite(r) for r in rew.values())
        if truncs["__all__"]:
            break
        if env.env.sim.now > 60.0:
            after.append(set(obs))
    assert after and all("robot_1" not in s for s in after)
    assert "robot_1" in obs  # its last observation, at the episode's end


def test_differential_reward_subtracts_the_previous_episodes_rate_per_second():
    """average_reward: the first episode's rewards are the plain ones, the rate is then the
    mean reward per robot per simulated second, and every robot's next-episode return is its
    plain return minus that rate times the duration (its observation times telescope)."""
    plain = PatrolRLlibEnv(SMALL)
    diff = PatrolRLlibEnv({**SMALL, "average_reward": True})
    _, ret1, _, _, _ = _run(plain, 4, _lowest_valid)
    _, dret1, _, _, _ = _run(diff, 4, _lowest_valid)
    assert dret1 == pytest.approx(ret1, rel=1e-12)
    duration, n = SMALL["duration"], SMALL["n_robots"]
    rho = sum(ret1.values()) / (n * duration)
    assert rho < 0 and diff.reward_rate == pytest.approx(rho, rel=1e-12)
    _, ret2, _, _, _ = _run(plain, 5, _lowest_valid)
    _, dret2, _, _, _ = _run(diff, 5, _lowest_valid)
    for a in plain.possible_agents:
        assert dret2[a] == pytest.approx(ret2[a] - rho * duration, rel=1e-9, abs=1e-12)
    # the rate then averages the two episodes' rates with weight 1/2
    rho2 = sum(ret2.values()) / (n * duration)
    assert diff.reward_rate == pytest.approx(0.5 * (rho + rho2), rel=1e-12)


def test_env_options_reach_the_parallel_env_and_bad_keys_are_refused():
    env = PatrolRLlibEnv({**SMALL, "noise": 0.2, "obs_idleness": "shared"})
    assert env.env.config.noise == 0.2 and env.env.config.n_robots == 3
    with pytest.raises(ValueError, match="average_reward"):
        PatrolRLlibEnv({**SMALL, "average_reward": "yes"})
