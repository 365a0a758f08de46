"""The scripted encounters of benchmarks/encounters_per_edge.py: the scenario builder and the
delay it measures (docs/results/encounters-per-edge.md)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from tests.helpers import line_graph

HALF_TURN = math.pi / 1.0 + 1.0 / 0.75  # pi rad at 1 rad/s, 0.75 rad/s^2 (the ros preset)


def _encounters():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "encounters_per_edge.py"
    spec = importlib.util.spec_from_file_location("patrol_encounters", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclass looks its module up
    spec.loader.exec_module(mod)
    return mod


E = _encounters()


def _lane_line():
    """0 - 1 - 2 - 3 on the x axis, 10 m edges, the middle one single-lane (0.8 m wide)."""
    g = line_graph([10.0, 10.0, 10.0])
    g.meta["passage_widths"] = {(1, 2): 0.8}
    return g


def test_head_on_delay_in_a_single_lane_passage_by_hand():
    """Robots 0 (1 -> 2) and 1 (2 -> 1) depart together into the 10 m single-lane edge, each
    at 10/12 m/s (10 m from rest in 12 s).  They meet 0.66 m apart at t_c; both are as far from
    the end behind them, so robot 1 (the higher id) yields: half a turn, back 10/12 t_c m to
    vertex 2 from rest.  Robot 0 goes on 0.2 s after, from rest, and arrives; robot 1 waits
    0.2 s more, turns again and drives the whole 10 m.  The delay is the two arrivals minus
    the 12 s each would take alone (no interference rule, no goal tolerance: by hand)."""
    g = _lane_line()
    run = E.Runner(g, "events", interference_mode="none", goal_tolerance=0.0)
    sc = E.Scenario("head_on", (1, 2), (1, 2), (2, 1), (0.0, 0.0))
    r = 10.0 / 12.0
    tc = (10.0 - 0.66) / (2.0 * r)
    back = r * tc
    t2 = tc + HALF_TURN + back + 2.0  # travel_time(back >= 2 m) = back/1 + 1/0.5
    a0 = t2 + 0.2 + (10.0 - back) + 2.0
    a1 = a0 + 0.2 + HALF_TURN + 12.0
    assert run.solo(1, 2) == pytest.approx(12.0)
    out = run.encounter(sc)
    assert out == {
        "delay": pytest.approx((a0 - 12.0) + (a1 - 12.0)),
        "deadlocked": 0,
        "abandoned": 0,
    }
    assert run.pair.yields == [0, 1]


def test_head_on_in_a_wide_passage_is_the_yield_block_by_hand():
    """The same meeting on a wide edge: robot 1 (higher id) stops where it comes within
    0.66 m of robot 0, 10/12 t_c m from vertex 2; robot 0 does not stop (it passes the robot
    at rest) and is 0.66 m past it at t_x; robot 1 goes on 0.2 s later from rest.  Only robot
    1 is delayed."""
    g = line_graph([10.0, 10.0, 10.0])
    run = E.Runner(g, "events", interference_mode="none", goal_tolerance=0.0)
    out = run.encounter(E.Scenario("head_on", (1, 2), (1, 2), (2, 1), (0.0, 0.0)))
    r = 10.0 / 12.0
    tc = (10.0 - 0.66) / (2.0 * r)
    rest = 10.0 - r * tc  # robot 1's way left to vertex 1
    t_x = (rest + 0.66) / r  # robot 0 (from x = 10) at 0.66 m past robot 1
    a1 = t_x + 0.2 + rest + 2.0
    assert out == {"delay": pytest.approx(a1 - 12.0), "deadlocked": 0, "abandoned": 0}
    assert run.pair.yields == [0, 0] and run.pair.blocks == [0, 1]


def test_scenario_builder_is_deterministic_per_seed():
    g = _lane_line()
    for kind in E.KINDS:
        a = [E.scenario(g, (1, 2), kind, s) for s in range(4)]
        assert a == [E.scenario(g, (1, 2), kind, s) for s in range(4)]
        assert len({sc.waits for sc in a}) == 4  # the jitter differs between seeds
    head = E.scenario(g, (1, 2), "head_on", 3)
    assert head.starts == (1, 2) and head.goals == (2, 1)
    assert all(0.0 <= w < E.START_JITTER for w in head.waits)


def test_following_ends_and_the_leaders_hold():
    """On 0 - 1 - 2 - 3, edge 1 - 2: the follower starts at 0 for 2, the leader at 1 for 3 and
    departs (10 m - FOLLOW_GAP) / 1 m/s (plus its jitter) after; an end edge uses the other
    direction where it has room; a two-vertex line has no following encounter."""
    g = _lane_line()
    sc = E.scenario(g, (1, 2), "following", 0)
    assert sc.starts == (1, 0) and sc.goals == (3, 2)
    jitter = E.scenario(g, (1, 2), "head_on", 0).waits
    assert sc.waits == pytest.approx((10.0 - E.FOLLOW_GAP + jitter[0], jitter[1]))
    assert E.scenario(g, (0, 1), "following", 0) is None  # vertex 0 is a dead end
    assert E.scenario(line_graph([10.0]), (0, 1), "following", 0) is None
    with pytest.raises(ValueError, match="unknown encounter kind"):
        E.scenario(g, (1, 2), "overtaking", 0)


def test_summary_flags_disjoint_seed_ranges():
    def row(b, d, seed):
        return {
            "map": "m",
            "edge": [0, 1],
            "kind": "head_on",
            "backend": b,
            "seed": seed,
            "delay": d,
            "deadlocked": 0,
            "abandoned": 0,
            "length": 1.0,
            "chord_width": 1.0,
            "planned_width": 1.3,
            "single_lane": True,
        }

    apart = [row("events", d, s) for s, d in enumerate((10, 11))]
    apart += [row("navground", d, s) for s, d in enumerate((2, 3))]
    assert E.summarise(apart)[0]["differs"] is True
    overlap = apart[:2] + [row("navground", d, s) for s, d in enumerate((2, 10))]
    assert E.summarise(overlap)[0]["differs"] is False


@pytest.mark.skipif(
    importlib.util.find_spec("navground") is None,
    reason="navground is not installed (the optional extra 'nav')",
)
def test_bodies_head_on_in_a_corridor_is_deterministic_and_passes():
    """Two bodies sent head-on along a 4 m wide walled corridor (the ros preset: the
    interference rule stops robot 1) pass each other: both arrive, with the same delay on
    two runs of the same scenario."""
    g = line_graph([10.0, 10.0, 10.0])
    g.meta["walls"] = [(-2, -2, 32, -2), (32, -2, 32, 2), (32, 2, -2, 2), (-2, 2, -2, -2)]
    sc = E.scenario(g, (1, 2), "head_on", 0)
    a, b = (E.Runner(g, "navground").encounter(sc) for _ in range(2))
    assert a == b
    assert a["deadlocked"] == 0 and a["abandoned"] == 0
    assert 0.0 < a["delay"] < 60.0


# ---- the rule derived from the encounters: single-lane classes from the planned widths -------


def test_lane_widths_option_default_and_errors():
    from patrol_env.config import ConfigError, PatrolConfig

    assert PatrolConfig().lane_widths == "chord"
    assert PatrolConfig(fidelity="ros").world.interference.lane_widths == "chord"
    with pytest.raises(ConfigError, match=r"PatrolConfig.lane_widths = 'road'"):
        PatrolConfig(lane_widths="road")


def test_planned_widths_make_the_lanes():
    """cumberland: 12 single-lane edges by the chord width table, none along the planned paths
    (every planned width is at least 1.334 m, above 3 x 0.33 + 0.225 = 1.215 m); a map with no
    occupancy image cannot give planned widths."""
    import patrol_env
    from patrol_env.maps.graph import MapError
    from patrol_env.maps.plans import plan_widths

    chord = patrol_env.make("cumberland", fidelity="ros").unwrapped.sim.blocking
    plans = patrol_env.make("cumberland", fidelity="ros", lane_widths="plans").unwrapped.sim
    widths = plan_widths(plans.graph)
    assert len(widths) == plans.graph.n_edges and min(widths.values()) >= 1.334 - 1e-3
    assert len(chord.lane_edges) == 12 and plans.blocking.lane_edges == frozenset()
    with pytest.raises(MapError, match="lane_widths='plans'"):
        patrol_env.make("office", fidelity="ros", lane_widths="plans")


def test_head_on_through_a_doorway_under_planned_widths_is_the_wide_rule():
    """cumberland's edge 0-2 (its chord crosses a wall, width 0; the planned path's doorway
    1.34 m): under the chord classes the head-on meeting makes one robot back out (tens of
    seconds); with lane_widths="plans" it is the ordinary meeting of a wide edge."""
    from patrol_env.maps import resolve_map

    g = resolve_map("cumberland")
    sc = E.scenario(g, (0, 2), "head_on", 0)
    lane = E.Runner(g, "events").encounter(sc)
    planned = E.Runner(g, "events", lane_widths="plans").encounter(sc)
    wide = E.Runner(g, "events", narrow_passages=False).encounter(sc)
    assert planned == wide
    assert lane["delay"] > 20.0 + planned["delay"]


def test_lane_widths_enters_a_job_id_only_when_not_the_default():
    """Stored studies keep their job ids (the default "chord" is left out of the key); the
    opt-in value is another job."""
    from patrol_env.study.spec import StudySpec

    def job(**cfg):
        return StudySpec(algorithms=("CR",), seeds=(0,), config={"fidelity": "ros", **cfg}).jobs()[
            0
        ]

    assert job().job_id == job(lane_widths="chord").job_id
    assert job(lane_widths="plans").job_id != job().job_id
    assert "lane_widths" not in job().key["config"]


# ---- the extra delay of a head-on meeting on a wide edge: head_on_avoidance="orca" ----------


@pytest.mark.parametrize("blocking", ["none", "yield"])
def test_head_on_extra_on_a_wide_edge_by_hand(blocking):
    """One wide 10 m edge, robots 0 (0 -> 1) and 1 (1 -> 0) sent together under the ros
    preset: the interference stop of robot 1; with head_on_avoidance="orca" it waits
    10.2 s m / 10 m = 1.02 s more, after its pause or, when robot 0 then blocks it, after that
    wait; robot 0 drives on as before, so the summed delay grows by exactly 1.02 s."""
    from patrol_env.sim.head_on import HEAD_ON_SECOND_METRES

    g = line_graph([10.0])
    sc = E.Scenario("head_on", (0, 1), (0, 1), (1, 0), (0.0, 0.0))
    kw = dict(blocking=blocking, goal_tolerance=0.0)
    stop = E.Runner(g, "events", **kw).encounter(sc)
    orca = E.Runner(g, "events", head_on_avoidance="orca", **kw).encounter(sc)
    assert HEAD_ON_SECOND_METRES == 10.2
    assert stop["delay"] > 2.0  # the stop itself: brake, pause, restart
    assert orca["delay"] == pytest.approx(stop["delay"] + 1.02)
    assert orca["abandoned"] == stop["abandoned"] == 0


def test_head_on_extra_leaves_the_single_lane_rule_and_following_alone():
    """In a single-lane passage the lane's rule decides (a back-out, no extra); a following
    meeting (same direction) has no extra either."""
    g = _lane_line()
    sc = E.Scenario("head_on", (1, 2), (1, 2), (2, 1), (0.0, 0.0))
    kw = dict(goal_tolerance=0.0)
    assert E.Runner(g, "events", head_on_avoidance="orca", **kw).encounter(sc) == E.Runner(
        g, "events", **kw
    ).encounter(sc)
    wide = line_graph([10.0, 10.0, 10.0])
    fol = E.scenario(wide, (1, 2), "following", 0)
    assert E.Runner(wide, "events", head_on_avoidance="orca", **kw).encounter(fol) == E.Runner(
        wide, "events", **kw
    ).encounter(fol)


def test_head_on_avoidance_option_default_and_errors():
    from patrol_env.config import ConfigError, PatrolConfig
    from patrol_env.study.spec import StudySpec

    assert PatrolConfig().head_on_avoidance == "none"
    assert PatrolConfig(fidelity="ros").world.interference.head_on_avoidance == "none"
    with pytest.raises(ConfigError, match=r"PatrolConfig.head_on_avoidance = 'hl'"):
        PatrolConfig(head_on_avoidance="hl")

    def job(**cfg):
        spec = StudySpec(algorithms=("CR",), seeds=(0,), config={"fidelity": "ros", **cfg})
        return spec.jobs()[0]

    assert job().job_id == job(head_on_avoidance="none").job_id
    assert job(head_on_avoidance="orca").job_id != job().job_id
    assert "head_on_avoidance" not in job().key["config"]
