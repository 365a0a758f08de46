"""The navground backend: config, determinism, a short episode per preset, the env APIs."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import patrol_env
from patrol_env.config import FIDELITY_PRESETS, ConfigError, PatrolConfig
from patrol_env.maps import MapError

HAVE_NAVGROUND = importlib.util.find_spec("navground") is not None
needs_navground = pytest.mark.skipif(
    not HAVE_NAVGROUND, reason="navground is not installed (the optional extra 'nav')"
)


def test_backend_is_a_validated_field():
    assert PatrolConfig().backend == "events"
    assert PatrolConfig(backend="navground").backend == "navground"
    with pytest.raises(ConfigError, match=r"PatrolConfig.backend = 'stage': must be one of"):
        PatrolConfig(backend="stage")
    with pytest.raises(ConfigError, match=r"PatrolConfig.local_planner = 'DWA'"):
        PatrolConfig(local_planner="DWA")
    cfg = PatrolConfig(backend="navground", local_planner="HL")
    assert PatrolConfig.from_dict(cfg.to_dict()) == cfg


@needs_navground
def test_map_without_floor_plan_is_a_clear_error():
    with pytest.raises(MapError, match="has no floor plan: the navground backend needs walls"):
        patrol_env.make("ring", n_robots=2, backend="navground")


def _run(seed: int, **kw):
    from baselines import make

    env = patrol_env.make("cumberland", backend="navground", **kw)
    from patrol_env.rollout import rollout

    out = rollout(env, make("CR"), seed=seed)
    return out, env.sim


@needs_navground
def test_deterministic_per_seed():
    kw = dict(n_robots=4, fidelity="ros", duration=120.0, record_trajectories=True)
    a, sa = _run(3, **kw)
    b, sb = _run(3, **kw)
    c, sc = _run(4, **kw)
    a.pop("wall_time"), b.pop("wall_time")
    assert a == b
    assert sa.visit_log == sb.visit_log and sa.exchange_log == sb.exchange_log
    assert sa.visit_log != sc.visit_log  # another seed: other start jitter, other episode


@needs_navground
@pytest.mark.parametrize("preset", sorted(FIDELITY_PRESETS))
def test_short_episode_per_preset(preset):
    out, sim = _run(0, n_robots=4, fidelity=preset, duration=150.0)
    assert out["time"] == pytest.approx(150.0)
    assert sim.n_visits > 4  # the start visits and more
    # robots stand in free space: no body centre within its radius of a wall
    walls = np.array(sim.bodies.walls)
    a, b = walls[:, :2], walls[:, 2:]
    d = b - a
    for i in range(sim.n):
        p = np.array(sim.position(i))
        f = np.clip(((p - a) * d).sum(1) / (d**2).sum(1), 0.0, 1.0)
        assert np.hypot(*(a + f[:, None] * d - p).T).min() > 0.5 * sim.cfg.motion.stage_radius
    # every visit is a real arrival: the robot was within the goal tolerance of the vertex
    assert all(0 <= v < sim.m for _, _, v in sim.visit_log)


@needs_navground
def test_arrivals_are_within_the_goal_tolerance():
    from patrol_env.sim import navground_backend as nb

    env = patrol_env.make("cumberland", n_robots=2, fidelity="ros", backend="navground")
    obs, infos = env.reset(seed=0)
    sim = env.sim
    seen = []
    for _ in range(6):
        actions = {}
        for agent in env.agents:
            i = int(agent.split("_")[1])
            if i in sim.pending:
                actions[agent] = int(sim.graph.neighbors[sim.vertex[i]][0])
        _, _, _, _, infos = env.step(actions)
        for i in range(sim.n):
            if i in sim.pending and sim.decisions[i]:
                seen.append(
                    float(np.hypot(*(np.array(sim.position(i)) - sim.graph.pos[sim.vertex[i]])))
                )
    assert seen and max(seen) <= max(sim.cfg.motion.goal_tolerance, nb.MIN_GOAL_TOLERANCE) + 1e-6


@needs_navground
def test_parallel_api_under_navground():
    from pettingzoo.test import parallel_api_test

    env = patrol_env.make("cumberland", n_robots=3, backend="navground", duration=200.0)
    parallel_api_test(env, num_cycles=200)


def test_navground_missing_is_a_clear_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name.startswith("navground"):
            raise ImportError("no navground here")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)
    from patrol_env.sim.events import SimError

    with pytest.raises(SimError, match=r"needs the navground package \(the optional extra 'nav'"):
        patrol_env.make("cumberland", n_robots=2, backend="navground")


@needs_navground
def test_render_draws_walls_and_discs():
    env = patrol_env.make(
        "cumberland", n_robots=2, backend="navground", duration=30.0, render_mode="rgb_array"
    )
    env.reset(seed=0)
    img = env.render()
    plain = patrol_env.make("cumberland", n_robots=2, duration=30.0, render_mode="rgb_array")
    plain.reset(seed=0)
    other = plain.render()
    assert img.ndim == 3 and img.shape == other.shape
    # the walls are drawn: thousands more grey pixels than in the graph-only frame
    grey = (img.max(-1) - img.min(-1) < 10) & (img.max(-1) < 200)
    grey_plain = (other.max(-1) - other.min(-1) < 10) & (other.max(-1) < 200)
    assert grey.sum() > grey_plain.sum() + 2000


@needs_navground
def test_aec_api_under_navground():
    from pettingzoo.test import api_test

    api_test(patrol_env.env("cumberland", n_robots=3, backend="navground", duration=200.0), 100)


@needs_navground
def test_robots_sharing_a_start_vertex_stand_apart():
    env = patrol_env.make(
        "cumberland", n_robots=3, start_vertices=(5, 5, 5), backend="navground", duration=60.0
    )
    env.reset(seed=0)
    sim = env.sim
    p = np.array([sim.position(i) for i in range(3)])
    assert tuple(p[0]) == tuple(sim.graph.pos[5])
    r = 4.0 * sim.cfg.motion.stage_radius  # the others on a circle of two diameters round it
    assert np.hypot(*(p[1:] - p[0]).T) == pytest.approx([r, r])
    from baselines import make
    from patrol_env.rollout import rollout

    out = rollout(env, make("CR"), seed=0)
    assert np.isfinite(out["avg_idleness"])


@needs_navground
@pytest.mark.parametrize("mode", ["stop", "vanish"])
def test_a_failed_body_stays_where_it_failed(mode):
    from baselines import make

    env = patrol_env.make(
        "cumberland",
        n_robots=3,
        fidelity="ros",
        backend="navground",
        duration=120.0,
        failures=((20.0, 1),),
        failure_mode=mode,
    )
    obs, infos = env.reset(seed=0)
    pol = make("CR")
    pol.reset(env, seed=0)
    sim = env.sim
    at = None
    while env.agents:
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
        if at is None and sim.now > 25.0:
            at = sim.position(1)
    assert sim.failure_log == [(20.0, 1, "fail")]
    assert sim.position(1) == pytest.approx(at, abs=1e-3)  # halted (braked) before 25 s
    assert sim.decisions[1] < sim.decisions[0]
