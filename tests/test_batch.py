"""The batched env: the parallel env's trajectories, as arrays, with autoreset and padding."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import patrol_env
from patrol_env.batch import StaleInfoError
from patrol_env.config import FIDELITY_PRESETS
from patrol_env.env import ActionError, info_scalars


def masked_random(rng, mask):
    """A uniformly random valid action per (env, robot) of an int8 mask (B, N, V)."""
    return (rng.random(mask.shape) * mask).argmax(-1)


def same_scalars(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        (math.isnan(x) and math.isnan(b[k])) or x == b[k] for k, x in a.items()
    )


def check_against_parallel(pars, benv, obs, k, j_seen):
    """Batch row k equals parallel env pars[k] (observations, masks, deciding, state)."""
    par = pars[k]
    sim = par.sim
    n = par.config.n_robots
    pobs = par._observations()
    for i, a in enumerate(par.possible_agents):
        if benv.graph_mode:
            for key, arr in pobs[a]["observation"].items():
                np.testing.assert_array_equal(obs["observation"][key][k, i], arr, err_msg=key)
        else:
            np.testing.assert_array_equal(obs["observation"][k, i], pobs[a]["observation"])
        np.testing.assert_array_equal(obs["action_mask"][k, i], pobs[a]["action_mask"])
    assert obs["deciding"][k, :n].tolist() == [i in sim.pending for i in range(n)]
    np.testing.assert_array_equal(obs["state"][k], par.state())


@pytest.mark.parametrize("fidelity", sorted(FIDELITY_PRESETS))
@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
@pytest.mark.slow
def test_same_trajectories_as_the_parallel_env(fidelity, obs_mode):
    """For every preset: each batch row follows the parallel env reset with the documented
    episode seed and stepped with the same actions, across an automatic reset (rewards,
    observations, masks, state, truncation, live and final metrics)."""
    _same_trajectories(
        dict(n_robots=3, duration=120.0, fidelity=fidelity, noise=0.1, obs_mode=obs_mode)
    )


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
@pytest.mark.parametrize("mode", ["stop", "vanish"])
@pytest.mark.slow
def test_same_trajectories_under_robot_failures(fidelity, obs_mode, mode):
    """The same with robot failures (scheduled, random, recovering): failed robots never
    decide and read like absent ones in both envs; ``robots_remaining`` per row."""
    _same_trajectories(
        dict(
            n_robots=3,
            duration=120.0,
            fidelity=fidelity,
            noise=0.1,
            obs_mode=obs_mode,
            failures=[(10.0, 1), (30.0, 0)],
            failure_rate=40.0,
            failure_mode=mode,
            failure_recovery_time=25.0,
        ),
        faults=True,
    )


def _same_trajectories(opts, faults=False):
    B = 3
    benv = patrol_env.make_batch("office", B, **opts)
    pars = [patrol_env.make("office", **opts) for _ in range(B)]
    obs, info = benv.reset(seed=7)
    for k in range(B):
        pars[k].reset(seed=benv.episode_seed(k, 0))
    episodes = [0] * B
    seen_failures = False
    rng = np.random.default_rng(1)
    for _ in range(400):
        for k in range(B):
            check_against_parallel(pars, benv, obs, k, episodes[k])
            assert same_scalars(
                {
                    key: info[key][k]
                    for key in info
                    if key not in ("elapsed",) and not key.startswith(("final", "_final"))
                },
                info_scalars(pars[k].metrics()),
            )
        acts = masked_random(rng, obs["action_mask"])
        obs, rew, term, trunc, info = benv.step(acts)
        assert not term.any()
        for k in range(B):
            par = pars[k]
            pacts = {a: int(acts[k, i]) for i, a in enumerate(par.possible_agents)}
            _, prew, _, ptrunc, pinfo = par.step(pacts)
            # the parallel env's dicts hold the step's agents (failed ones left in an earlier step)
            assert set(prew) == set(pinfo) and set(prew) <= set(par.possible_agents)
            assert [rew[k][i] for i, a in enumerate(par.possible_agents) if a in prew] == [
                prew[a] for a in par.possible_agents if a in prew
            ]
            assert info["elapsed"][k] == next(iter(pinfo.values()))["elapsed"]
            assert bool(trunc[k]) == par.done
            if faults:
                seen_failures |= par.sim.robot_failures > 0
                if not trunc[k]:
                    assert info["robots_remaining"][k] == sum(par.sim.alive)
                    assert not obs["deciding"][k][[not a for a in par.sim.alive]].any()
            if trunc[k]:
                assert info["_final_info"][k] and info["_final_obs"][k]
                final = {key: v[k] for key, v in info["final_info"].items()}
                assert same_scalars(final, info_scalars(par.metrics()))
                np.testing.assert_array_equal(info["final_obs"]["state"][k], par.state())
                episodes[k] += 1
                par.reset(seed=benv.episode_seed(k, episodes[k]))
    assert min(episodes) >= 1  # every row went through an automatic reset
    assert seen_failures or not faults


def test_episode_seeds_follow_the_documented_derivation():
    benv = patrol_env.make_batch("ring", 2, n_robots=2)
    benv.reset(seed=5)
    ss = np.random.SeedSequence(5, spawn_key=(1, 3)).generate_state(2)
    assert benv.episode_seed(1, 3) == int(ss[0])
    assert benv.episode_seed(0, 0) != benv.episode_seed(1, 0)


def test_mixed_maps_and_team_sizes_are_padded_with_masks():
    """Entries of several sizes: rows beyond a map's vertices and team stay padding; padding
    robots never decide and have one valid action; each row matches its entry's parallel env
    in the padded layout."""
    maps = [("ring", 2), ("office", 4)]
    benv = patrol_env.make_batch("office", 6, maps=maps, duration=80.0)
    N, V = benv.N, benv.V
    assert N == 4 and V == patrol_env.make("office").n_vertices
    obs, _ = benv.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(150):
        for k, env in enumerate(benv.envs):
            n, m = env.config.n_robots, env.n_vertices
            seen.add((n, m))
            assert obs["robot_mask"][k].tolist() == [True] * n + [False] * (N - n)
            assert not obs["deciding"][k, n:].any()
            assert (obs["action_mask"][k, n:].sum(-1) == 1).all()
            assert not obs["action_mask"][k, :n, m:].any()
            pobs = env._observations()
            for i in range(n):
                row, ref = obs["observation"][k, i], pobs[f"robot_{i}"]["observation"]
                for blk in range(5):
                    np.testing.assert_array_equal(
                        row[blk * V : blk * V + m], ref[blk * m : (blk + 1) * m]
                    )
                    assert not row[blk * V + m : (blk + 1) * V].any()
                assert row[5 * V] == ref[5 * m]
        teams = [env.config.n_robots for env in benv.envs]  # before an automatic reset
        obs, rew, _, _, _ = benv.step(masked_random(rng, obs["action_mask"]))
        for k, n in enumerate(teams):
            assert not rew[k, n:].any() and len(set(rew[k, :n].tolist())) == 1
    assert len(seen) == 2  # both entries were drawn


def test_rejected_step_changes_nothing():
    benv = patrol_env.make_batch("office", 2, n_robots=2, invalid_action="raise")
    obs, _ = benv.reset(seed=0)
    acts = masked_random(np.random.default_rng(0), obs["action_mask"])
    bad = acts.copy()
    k, i = 1, int(np.flatnonzero(obs["deciding"][1])[0])
    bad[k, i] = int(np.flatnonzero(obs["action_mask"][k, i] == 0)[0])
    before = [e.sim.now for e in benv.envs], [list(e.sim.goal) for e in benv.envs]
    with pytest.raises(ActionError, match=re.escape('make_batch(..., invalid_action="keep")')):
        benv.step(bad)
    with pytest.raises(ActionError):
        benv.step(acts.astype(float))
    assert ([e.sim.now for e in benv.envs], [list(e.sim.goal) for e in benv.envs]) == before
    benv.step(acts)  # the valid actions still work


def test_disabled_autoreset_waits_for_a_masked_reset():
    benv = patrol_env.make_batch("ring", 2, n_robots=2, duration=40.0, autoreset_mode="disabled")
    obs, _ = benv.reset(seed=1)
    rng = np.random.default_rng(0)
    while True:
        obs, _, _, trunc, info = benv.step(masked_random(rng, obs["action_mask"]))
        if trunc.any():
            break
    assert "final_obs" not in info and info["_final_info"].any()
    with pytest.raises(RuntimeError):
        benv.step(masked_random(rng, obs["action_mask"]))
    obs, info = benv.reset(options={"reset_mask": trunc})
    assert (info["time"][trunc] == 0.0).all()


def test_team_metrics_of_an_earlier_step_are_not_served_stale():
    benv = patrol_env.make_batch("office", 2, n_robots=2)
    obs, info0 = benv.reset(seed=0)
    obs, _, _, _, info1 = benv.step(masked_random(np.random.default_rng(0), obs["action_mask"]))
    assert info1["time_avg_idleness"].shape == (2,)
    assert (info0["time"] == 0.0).all()  # eager entries stay readable
    with pytest.raises(StaleInfoError):
        info0["avg_idleness"]


def test_callable_maps_draw_from_the_documented_generator():
    """maps=callable(rng) gets numpy.random.default_rng(second seed word) per episode."""
    m_office = patrol_env.make("office").n_vertices
    drawn = []

    def sampler(rng):
        n = int(rng.integers(1, 4))
        drawn.append(n)
        return ("office", n)

    benv = patrol_env.make_batch(
        "office", 3, maps=sampler, max_robots=3, max_vertices=m_office, duration=30.0
    )
    drawn.clear()
    benv.reset(seed=4)
    expect = [
        int(np.random.default_rng(benv.episode_seeds(4, k, 0)[1]).integers(1, 4)) for k in range(3)
    ]
    assert drawn == expect
    assert [e.config.n_robots for e in benv.envs] == expect
    with pytest.raises(ValueError, match="max_robots"):
        patrol_env.make_batch("office", 2, maps=sampler)


def test_detour_routes_stay_in_their_episode():
    """Episodes of a batch on one map share the route caches until a halted robot closes a
    passage in one of them: its detour routes are its own (every cached route of every
    episode follows that episode's own next hops)."""
    benv = patrol_env.make_batch(
        "cumberland",
        4,
        n_robots=6,
        fidelity="ros",
        duration=900.0,
        failure_rate=20.0,
    )
    obs, info = benv.reset(seed=3)
    rng = np.random.default_rng(0)
    closed_seen = False
    for _ in range(300):
        obs, rew, term, trunc, info = benv.step(masked_random(rng, obs["action_mask"]))
        for slot in benv._slots:
            legs = slot.sim.legs
            closed_seen |= bool(slot.sim.failures.state.closed)
            hop = legs._route_hop
            for (u, v), (verts, *_rest) in legs._paths.items():
                w, walk = u, [u]
                while w != v:
                    w = int(hop[w, v])
                    walk.append(w)
                assert verts == walk
    assert closed_seen
