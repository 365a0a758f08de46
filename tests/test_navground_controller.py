"""The controller layer of the navground backend under the ``ros`` preset (docs/model.md, "The
navground backend"): move_base's recovery cycle, the back-up after an abort, the resend limit
after recovery, and stalls with the dead-robot time."""

from __future__ import annotations

import importlib.util
import math

import pytest

import patrol_env
from tests.helpers import line_graph, run

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("navground") is None,
    reason="navground is not installed (the optional extra 'nav')",
)

#: a 4 m wide box round the 10 m line 0 - 1, closed by a wall across it at x = 5
BOX = [(-2, -2, 12, -2), (12, -2, 12, 2), (12, 2, -2, 2), (-2, 2, -2, -2)]
CLOSED = BOX + [(5, -2, 5, 2)]


def closed_corridor(duration: float = 330.0, **kw):
    g = line_graph([10.0])
    g.meta["walls"] = CLOSED
    opts = dict(
        n_robots=1,
        start_vertices=(0,),
        fidelity="ros",
        backend="navground",
        start_jitter=0.0,
        anomalies=(0,),
        duration=duration,
    )
    opts.update(kw)
    return patrol_env.make(g, **opts)


def decisions(env, goals):
    seen = []

    def watch(e):
        v = e.unwrapped.view
        if 0 in v.deciding:
            seen.append((v.time, v.leg_abandoned(0), v.position(0)))

    run(env, {"robot_0": goals}, before_step=watch)
    return seen


@pytest.mark.parametrize(
    "opts, cycle, aborts",
    [
        ({}, 5 * 5.0 + 2 * 0.05 + 1.01, 4),  # 3 resends: the 4th abort abandons
        ({"interference_resend_limit": 1}, 5 * 5.0 + 2 * 0.05 + 1.01, 2),
        ({"backup_time": 0.0}, 5 * 5.0 + 2 * 0.05, 4),
    ],
)
def test_recovery_cycles_backups_and_resends_then_abandon(opts, cycle, aborts):
    """A wall closes the way to vertex 1: the body stops in front of it and, with no progress,
    runs move_base's four recovery behaviours (each after 5 s, the two rotations 0.05 s), is
    aborted at 25.1 s, backs up 1.01 s and resends; past the resends it abandons the leg.  From
    one abandon to the next (the body already standing at the wall) that takes ``aborts`` x
    the cycle, up to one 0.2 s control step; the body has not moved."""
    env = closed_corridor(**opts)
    seen = decisions(env, [1, 1, 1])
    assert [a for _, a, _ in seen] == [False, True, True]
    (t1, _, p1), (t2, _, p2) = seen[1], seen[2]
    assert aborts * cycle <= t2 - t1 <= aborts * cycle + 0.2 + 1e-6
    assert p1 == pytest.approx(p2, abs=0.02) and p1[0] < 5.0 - 0.225
    s = env.unwrapped.summary()
    assert s["legs_abandoned"] >= 2
    assert s["recoveries"] >= 2 * aborts


def test_without_recovery_no_plan_abandons_after_the_patience():
    """``planner_recovery=False``: the backend's own rule, one new plan after 5 s without progress and
    the abandon when stuck again; behind the wall there is no plan, so the abandon comes after
    the 5 s (no back-up, no resend)."""
    env = closed_corridor(planner_recovery=False, duration=60.0)
    seen = decisions(env, [1, 1, 1])
    (t1, a1, _), (t2, a2, _) = seen[1], seen[2]
    assert a1 and a2
    assert 5.0 <= t2 - t1 <= 5.0 + 0.2 + 1e-6
    assert env.unwrapped.summary()["recoveries"] == 0


def test_recovery_is_deterministic():
    a = decisions(closed_corridor(duration=150.0), [1, 1, 1])
    b = decisions(closed_corridor(duration=150.0), [1, 1, 1])
    assert a == b


def two_in_a_box(**kw):
    g = line_graph([5.0, 5.0])
    g.meta["walls"] = BOX
    return patrol_env.make(
        g,
        n_robots=2,
        start_vertices=(0, 2),
        fidelity="ros",
        backend="navground",
        start_jitter=0.0,
        anomalies=(0,),
        duration=200.0,
        **kw,
    )


@pytest.mark.parametrize("mode, stall", [("dead_robot", 50.0), ("recover", 25.1 + 1.01)])
def test_a_collision_stalls_both_bodies_then_they_abandon(mode, stall):
    """Body 1 (heading for vertex 1) put 0.3 m from body 0 (heading for 2), closer than two
    0.225 m radii: in the first control step the discs collide (navground separates them to
    two radii), the collision is drawn (stall_probability 1) and both stand still for the
    stall time (``dead_robot_time``, or one recovery cycle and the back-up), then both
    abandon."""
    from navground import core

    env = two_in_a_box(stall_probability=1.0, stall_mode=mode, dead_robot_time=50.0)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.decide(0, 2)
    sim.decide(1, 1)
    sim.bodies.agents[1].pose = core.Pose2((0.3, 0.0), math.pi)
    sim.advance()
    assert 0.2 + stall - 1e-6 <= sim.now <= 0.2 + stall + 0.2 + 1e-6
    assert sorted(sim.pending) == [0, 1] and all(sim.abandoned)
    (x0, y0), (x1, y1) = sim.position(0), sim.position(1)
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(0.45, abs=0.02)  # separated, then held
    s = sim.summary()
    assert s["stalls"] == 1 and s["legs_abandoned"] == 2


def test_no_stall_without_the_probability():
    """The default stall_probability 0 draws nothing: the bodies part and go on."""
    from navground import core

    env = two_in_a_box()
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.decide(0, 2)
    sim.decide(1, 1)
    sim.bodies.agents[1].pose = core.Pose2((0.3, 0.0), math.pi)
    sim.advance()
    assert sim.summary()["stalls"] == 0 and not any(sim.abandoned)
