"""The ten classic baselines under robot failures (docs/baselines.md, "Under robot failures"):
each keeps its reference logic with no oracle of who failed; one behavioural pin per family."""

from __future__ import annotations

import pytest

import baselines
import patrol_env

T_FAIL = 200.0


def _run(alg, seed=3, n=4, **kw):
    pol = baselines.make(alg)
    opts = dict(n_robots=n, noise=0.1, duration=3600.0, failures=[(T_FAIL, 1)])
    opts.update(kw)
    env = patrol_env.make("office", action_mode=pol.action_mode, **opts)
    s = patrol_env.rollout(env, pol, seed=seed)
    return env.unwrapped.sim, pol, s


def _after(sim, t=T_FAIL):
    return [(tt, i, v) for tt, i, v in sim.visit_log if tt > t]


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
@pytest.mark.parametrize("mode", ["stop", "vanish"])
@pytest.mark.parametrize("alg", list(baselines.CLASSIC))
def test_every_baseline_runs_on_with_the_team_that_remains(alg, mode, fidelity):
    """Two robots of six fail (one while others wait for it, in DTAP's auctions or DTAG's
    re-targets); the episode runs to its end and no failed robot acts again."""
    sim, _, s = _run(
        alg,
        n=6,
        duration=900.0,
        fidelity=fidelity,
        failure_mode=mode,
        failures=[(100.0, 2), (150.0, 4)],
    )
    assert sim.now == 900.0 and s["robots_remaining"] == 4 and s["robot_failures"] == 2
    assert not [e for e in sim.visit_log if e[1] == 2 and e[0] > 100.0]
    assert not [e for e in sim.visit_log if e[1] == 4 and e[0] > 150.0]


@pytest.mark.parametrize("alg", ["RAND", "CR", "HCR", "HPCC", "GBS", "SEBS", "DTAG"])
def test_the_remaining_robots_keep_visiting_every_vertex(alg):
    """Reactive, cognitive and idleness-driven algorithms hold no claim on a vertex for a
    teammate: the three robots left visit every vertex after the failure."""
    sim, _, _ = _run(alg)
    assert {v for _, _, v in _after(sim)} == set(range(sim.m))


def test_cgg_the_team_that_remains_follows_its_routes_unchanged():
    """CGG's robots follow the shared cycle and ignore each other: with no interference the
    failure only removes robot 1's later visits; every other visit stays, at the same time."""
    kw = dict(interference_mode="none")
    failed, _, _ = _run("CGG", **kw)
    whole, _, _ = _run("CGG", failures=[], **kw)
    want = [e for e in whole.visit_log if not (e[1] == 1 and e[0] > T_FAIL)]
    assert failed.visit_log == want
    assert {v for _, _, v in _after(failed)} == set(range(failed.m))


def test_dtap_the_failed_robots_tasks_are_left_unvisited():
    """DTAP: the failed robot's last bids stand in every record (a record is replaced only by
    a lower bid; none comes from it again), so its tasks are never taken over: the vertices
    left unvisited after the failure are exactly those every remaining robot records as
    robot 1's."""
    sim, pol, _ = _run("DTAP")
    unvisited = set(range(sim.m)) - {v for _, _, v in _after(sim)}
    assert unvisited
    for k in (0, 2, 3):
        assert {v for v in range(sim.m) if pol.owner[k][v] == 1} == unvisited


def test_cbls_the_failed_robots_last_intention_is_never_visited():
    """CBLS excludes the neighbours other robots intend; the failed robot's last announced
    goal stays in every table, so no robot takes that vertex again."""
    sim, _, _ = _run("CBLS")
    goal = sim.goal[1]
    assert goal not in {v for _, _, v in _after(sim)}
