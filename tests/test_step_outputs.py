"""The full step's outputs are exact read-outs of the state at the step's end (they are built
fast: one metrics conversion per step copied into every agent's info, the flat
observations block by block into one fresh array)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import patrol_env


def _drive(env, seed):
    """Random masked actions; yield (obs, infos) of the reset and of every step."""
    obs, infos = env.reset(seed=seed)
    yield obs, infos
    rng = np.random.default_rng(seed)
    while env.agents:
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, _, _, _, infos = env.step(acts)
        yield obs, infos


def _same(a, b) -> bool:
    return a == b or (
        isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    )


def _equal_infos(x: dict, y: dict) -> bool:
    """Equal info dicts, NaN equal to NaN."""
    return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
def test_infos_equal_the_metrics_at_the_same_time(fidelity):
    """At the reset and after every step, every agent's info holds exactly the numeric entries
    of env.metrics() read at that moment (None as -1.0), plus its own decision flag, vertex and
    goal; exchanges, visits and consensus changes happen during the episode."""
    env = patrol_env.make("office", n_robots=4, noise=0.1, duration=900.0, fidelity=fidelity)
    u = env.unwrapped
    steps = 0
    for _obs, infos in _drive(env, seed=5):
        full = u.metrics()
        expect = {
            k: (-1.0 if v is None else float(v))
            for k, v in full.items()
            if v is None or isinstance(v, (int, float))
        }
        assert "longest_gap" in expect and "algebraic_connectivity" in expect
        pending = set(u.sim.pending)
        for i, a in enumerate(u.possible_agents):
            info = infos[a]
            assert set(info) == set(expect) | {"decision", "elapsed", "vertex", "goal"}
            bad = [k for k, v in expect.items() if not _same(info[k], v)]
            assert not bad, (steps, a, {k: (info[k], expect[k]) for k in bad})
            assert info["decision"] is (i in pending)
            assert info["vertex"] == u.sim.vertex[i] and info["goal"] == u.sim.goal[i]
        assert len({id(d) for d in infos.values()}) == len(infos)  # one dict per agent
        steps += 1
    assert full["exchanges"] > 0 and full["visits"] > 20 and steps > 50


def test_flat_observations_match_the_single_robot_read_and_are_not_reused():
    """Every row equals observe(i) (built independently, robot by robot), the masks equal
    action_mask(i), and an observation kept from one step is not changed by the next."""
    env = patrol_env.make("office", n_robots=5, noise=0.2, duration=600.0)
    u = env.unwrapped
    kept = []
    for obs, _infos in _drive(env, seed=2):
        for i, a in enumerate(u.possible_agents):
            np.testing.assert_array_equal(obs[a]["observation"], u.observe(i))
            np.testing.assert_array_equal(obs[a]["action_mask"], u.action_mask(i))
            assert obs[a]["observation"].dtype == np.float32
        kept.append((obs["robot_1"]["observation"], obs["robot_1"]["observation"].copy()))
    assert len(kept) > 20
    for held, snapshot in kept:
        np.testing.assert_array_equal(held, snapshot)


def test_info_metrics_end_leaves_them_out_between_reset_and_the_last_step():
    """make(info_metrics="end"): the same observations, rewards and per-robot infos as the
    default, the team metrics only at the reset and the last step (then exact)."""
    a = patrol_env.make("office", n_robots=3, noise=0.1, duration=400.0)
    b = patrol_env.make("office", n_robots=3, noise=0.1, duration=400.0, info_metrics="end")
    per_robot = {"decision", "time", "elapsed", "vertex", "goal"}
    rng = np.random.default_rng(1)
    (oa, ia), (ob, ib) = a.reset(seed=4), b.reset(seed=4)
    assert all(_equal_infos(ia[x], ib[x]) for x in ia)
    steps = 0
    while a.agents:
        acts = {x: int(rng.choice(np.flatnonzero(oa[x]["action_mask"]))) for x in a.agents}
        oa, ra, _, ta, ia = a.step(acts)
        ob, rb, _, tb, ib = b.step(acts)
        assert ra == rb and ta == tb
        for x in a.possible_agents:
            np.testing.assert_array_equal(oa[x]["observation"], ob[x]["observation"])
            if a.agents:
                assert set(ib[x]) == per_robot
                assert ib[x] == {k: ia[x][k] for k in per_robot}
            else:
                assert _equal_infos(ib[x], ia[x])
        steps += 1
    assert steps > 20 and not b.agents and "f_score" in ib["robot_0"]
    with pytest.raises(ValueError, match="info_metrics"):
        patrol_env.make("office", info_metrics="never")
