"""Known answers of the ``ros_2014`` preset: the ``"until_apart"`` interference rule, the 2014
monitor's read-out and convergence rule, and the merged options, computed by hand.

Every leg is rest to rest at v = 1 m/s, a = 0.5 m/s^2: a leg of L >= 2 m takes L + 2 s, and the
position is interpolated linearly in time along it (docs/model.md, "Motion"): s(t) = L t / (L + 2).
Turns under ``graph``: angle / 1 rad/s.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import baselines
import patrol_env
from patrol_env.config import (
    FIDELITY_PRESETS,
    PRESET_FIELDS,
    PatrolConfig,
    UnknownOptionError,
)
from patrol_env.sim.metrics import MonitorCycles, monitor_2014_idleness
from tests.helpers import line_graph, run

MODELS = Path(__file__).resolve().parents[1] / "examples" / "models"


def apart_env(lengths, starts, duration, mode="until_apart", **kw):
    opts = dict(
        n_robots=len(starts),
        start_vertices=starts,
        start_jitter=0.0,
        interference_mode=mode,
        action_mode="any",
        duration=duration,
        anomalies=(0,),
    )
    opts.update(kw)
    return patrol_env.make(line_graph(list(lengths)), **opts)


def hold(robots, messages=1000):
    """before_step: the given robots send ``messages`` messages with their first decision,
    so they stand at their start vertex for ``0.2 * messages`` s (with a goal)."""

    def f(e):
        v = e.unwrapped.view
        if v.time == 0.0:
            for r in robots:
                v.send(r, messages)

    return f


def head_on(duration):
    """Robots 0 (x = 0 -> 10 -> 0) and 1 (x = 10 -> 0 -> 10) cross twice."""
    env = apart_env([10.0], (0, 1), duration)
    run(env, {"robot_0": [1, 0, 1], "robot_1": [0, 1, 0]})
    return env


def test_until_apart_counts_a_head_on_pass_once_and_does_not_stop_the_robot():
    """Distance 10 - 2 s(t) <= 2 from s = 4 (t = 4.8) to s = 6 (t = 7.2): robot 1 (the higher
    id) counts one interference at t = 4.8, robot 0 none; both arrive at 12 s as without
    interference (the 2014 agent waits in its own loop, move_base drives on)."""
    assert head_on(4.79).unwrapped.sim.interference == [0, 0]
    assert head_on(4.8).unwrapped.sim.interference == [0, 1]
    env = head_on(11.0)
    assert env.unwrapped.sim.interference == [0, 1]
    env = head_on(12.5)
    arr = sorted(t for t, _, _ in env.unwrapped.view.visit_log if t > 0)
    assert arr == pytest.approx([12.0, 12.0])


def test_until_apart_counts_again_after_separating_with_no_refractory_period():
    """Both reverse at 12 s (a turn of pi s) and meet again: the second pass is counted at
    12 + pi + 4.8, 9.6 + pi s after the first ended (the pause and ros modes wait 10 s)."""
    t2 = 12.0 + math.pi + 4.8
    assert head_on(t2 - 0.01).unwrapped.sim.interference == [0, 1]
    assert head_on(t2).unwrapped.sim.interference == [0, 2]
    assert head_on(30.0).unwrapped.sim.interference == [0, 2]


def close_goal(duration, mode="until_apart"):
    """x = 0, 10, 11, 12.  Robot 0 stands at x = 11 until t = 200; robot 1 goes 0 -> 10 (x),
    then back to 0: within 2 m of robot 0 from x = 9 (t = 10.8) until x = 9 on the way back."""
    env = apart_env([10.0, 1.0, 1.0], (2, 0), duration, mode=mode)
    run(env, {"robot_0": [3], "robot_1": [1, 0]}, before_step=hold([0]))
    return env


def test_until_apart_counts_once_more_when_a_new_goal_starts_close():
    """Robot 1 counts at t = 10.8 (distance 2), arrives at x = 10 at t = 12 (distance 1) and
    gets its next goal still 1 m from robot 0: one more (the reference's wait ends with the
    goal, the new goal's feedback finds the robots close).  It leaves after the reversal
    (pi s) and is 2 m away 1.2 s later: no more counts.  Under "pause" the 10 s cooldown
    allows only the first."""
    assert close_goal(10.79).unwrapped.sim.interference == [0, 0]
    assert close_goal(11.0).unwrapped.sim.interference == [0, 1]
    env = close_goal(40.0)
    assert env.unwrapped.sim.interference == [0, 2]
    back = [t for t, r, v in env.unwrapped.view.visit_log if r == 1 and v == 0 and t > 0]
    assert back == pytest.approx([12.0 + math.pi + 12.0])  # the motion is not changed
    assert close_goal(40.0, mode="pause").unwrapped.sim.interference == [0, 1]


def pass_by(x1, duration=40.0):
    """Robots 0 and 1 stand at x = 10 and x = x1 (with goals, for 200 s); robot 2 drives from
    x = 0 to 30 past both (blocking "none": it passes through)."""
    env = apart_env([10.0, x1 - 10.0, 30.0 - x1], (1, 2, 0), duration)
    run(env, {"robot_0": [0], "robot_1": [3], "robot_2": [3]}, before_step=hold([0, 1]))
    return env


def test_until_apart_is_per_robot_against_every_lower_id_robot():
    """Robot 2's 30 m leg: x(t) = 30 t / 32.  Robot 1 at x = 11.5: robot 2 is within 2 m of one
    of them on [8, 13.5] without a gap, so it counts once (at x = 8), and robot 1, 1.5 m from
    robot 0, once at t = 0.  Robot 1 at x = 15: the ranges [8, 12] and [13, 17] leave a gap,
    so robot 2 counts twice (at t = 8 * 32 / 30 and 13 * 32 / 30 = 13.87) and robot 1 none."""
    assert pass_by(11.5).unwrapped.sim.interference == [0, 1, 1]
    assert pass_by(15.0, duration=13.86).unwrapped.sim.interference == [0, 0, 1]
    assert pass_by(15.0).unwrapped.sim.interference == [0, 0, 2]


def test_until_apart_leaves_every_trajectory_as_without_interference():
    """The rule only counts: CR under ros_2014 (blocking on) visits exactly as with
    interference_mode="none", and counts interferences."""
    logs = []
    for mode in ("until_apart", "none"):
        env = patrol_env.make(
            "office",
            fidelity="ros_2014",
            interference_mode=mode,
            duration=900.0,
            record_trajectories=True,
        )
        s = patrol_env.rollout(env, baselines.make("CR"), seed=3)
        logs.append((env.unwrapped.view.visit_log, s["interference"]))
    assert logs[0][0] == logs[1][0]
    assert logs[0][1] > 0 and logs[1][1] == 0


def test_ros_2014_preset_has_every_field_and_that_versions_settings():
    """Every preset gives every preset field; ros_2014 is the 2014 move_base (robot_radius
    0.16 -> clearance 0.32), no message delay, no goal wait, no resend limit, until_apart."""
    for p in FIDELITY_PRESETS.values():
        assert set(p) == set(PRESET_FIELDS)
    c = PatrolConfig(fidelity="ros_2014")
    assert (c.speed, c.accel, c.turn_rate, c.turn_accel, c.goal_tolerance) == (
        1.0,
        0.5,
        1.0,
        0.75,
        0.40,
    )
    assert (c.message_delay, c.decision_delay, c.start_jitter) == (0.0, 0.0, 1.0)
    assert (c.interference_mode, c.interference_distance, c.blocking, c.blocking_clearance) == (
        "until_apart",
        2.0,
        "yield",
        0.32,
    )
    assert c.interference_resend_limit == 10**6
    assert PatrolConfig.from_json(c.to_json()) == c
    assert c.replace(fidelity="ros").message_delay == 0.2


# ---- the merged options: old saved configs load with the same behaviour ---------------------


def test_saved_models_configs_with_the_old_keys_load():
    """The shipped models saved with the old keys (goal_wait 0, interference true) load: their
    decision_delay and interference_mode are the saved ones (models saved later have neither
    key)."""
    files = sorted(MODELS.glob("*/env_config.json"))
    configs = [json.loads(f.read_text())["patrol_config"] for f in files]
    old = [c for c in configs if "goal_wait" in c or "interference" in c]
    assert len(old) >= 6
    for saved in old:
        assert "goal_wait" in saved and "interference" in saved
        cfg = PatrolConfig.from_dict(saved)
        assert cfg.decision_delay == saved["decision_delay"] + saved["goal_wait"]
        assert cfg.interference_mode == saved["interference_mode"]


def test_old_goal_wait_and_interference_false_load_as_the_merged_fields():
    """A saved config with goal_wait = 2, decision_delay = 0.5, interference = False loads as
    decision_delay = 2.5 and interference_mode = "none", and replays the same episode as the
    old one: one robot on a 10 m edge, departures 2.5 s after each arrival."""
    old = PatrolConfig(fidelity="ros").to_dict()
    old.update(
        goal_wait=2.0,
        decision_delay=0.5,
        interference=False,
        n_robots=1,
        start_vertices=[0],
        start_jitter=0.0,
        duration=40.0,
        anomalies=[0],
        goal_tolerance=0.0,
    )
    cfg = PatrolConfig.from_json(json.dumps(old))
    assert (cfg.decision_delay, cfg.interference_mode) == (2.5, "none")
    env = patrol_env.make(line_graph([10.0]), config=cfg)
    run(env, {"robot_0": [1, 0]})
    arr = [t for t, _, _ in env.unwrapped.view.visit_log if t > 0]
    turn = math.pi + 4.0 / 3.0  # a reversal at 1 rad/s, 0.75 rad/s^2
    assert arr == pytest.approx([2.5 + 12.0, 2.5 + 12.0 + turn + 2.5 + 12.0])
    on = PatrolConfig.from_dict({**old, "interference": True})
    assert on.interference_mode == "ros"
    with pytest.raises(UnknownOptionError, match="decision_delay"):
        PatrolConfig().replace(goal_wait=1.0)
    with pytest.raises(UnknownOptionError, match='interference_mode="none"'):
        PatrolConfig().replace(interference=False)


# ---- the 2014 monitor --------------------------------------------------------------------------


def test_monitor_blocks_at_each_completed_cycle_with_that_versions_figures():
    """Two vertices.  v0 at 2, 6, 9; v1 at 3, 8, 14.  The first visits open the series (their
    idleness 2 and 3 count only for worst); cycle 1 completes at t = 8 (intervals v0: 4,
    v1: 5), cycle 2 at t = 14 (v0: 4, 3 -> 3.5; v1: 5, 6 -> 5.5)."""
    mon = MonitorCycles(2, min_cycles=2)
    blocks = [mon.visit(t, v) for t, v in [(2, 0), (3, 1), (6, 0), (8, 1), (9, 0), (14, 1)]]
    assert [b is not None for b in blocks] == [False, False, False, True, False, True]
    b1, b2 = blocks[3], blocks[5]
    assert (b1["cycle"], b1["time"], b1["vertex_means"], b1["avg"], b1["median"], b1["worst"]) == (
        1,
        8.0,
        [4.0, 5.0],
        4.5,
        4.5,
        5.0,
    )
    assert (b2["cycle"], b2["vertex_means"], b2["avg"], b2["worst_avg"], b2["worst"]) == (
        2,
        [3.5, 5.5],
        4.5,
        5.5,
        6.0,
    )
    assert mon.converged_at is b2  # |4.5 - 4.5| <= 2.5 % of 4.5 at cycle 2 >= min_cycles
    assert (
        MonitorCycles(2, min_cycles=3)
        .feed([(2, 0), (3, 1), (6, 0), (8, 1), (9, 0), (14, 1)])
        .converged
        is False
    )


def test_monitor_first_visit_counts_for_worst_and_unrevisited_vertices_count_zero():
    """v0 first reached at 70, again at 80: its mean is 10 but the worst idleness is 70 (the
    monitor compares the first visit's time since the start too).  v1 reached once: its mean
    is 0 and counts in the average and the median."""
    f = monitor_2014_idleness([(65.0, 1), (70.0, 0), (80.0, 0)], 2)
    assert (f["vertex_means"], f["avg"], f["median"], f["worst"]) == ([10.0, 0.0], 5.0, 5.0, 70.0)


def test_monitor_convergence_truncates_the_difference_to_whole_seconds():
    """One vertex: intervals 50 (cycle 1), then 53.2 (cycle 2, mean 51.6).  The change 1.6 s
    exceeds 2.5 % of 51.6 (1.29 s) but truncates to 1 s, which does not: converged with the
    reference's integer abs(), not with the exact difference."""
    visits = [(10.0, 0), (60.0, 0), (113.2, 0)]
    mon = MonitorCycles(1, min_cycles=2).feed(visits)
    assert [b["avg"] for b in mon.blocks] == pytest.approx([50.0, 51.6])
    assert mon.converged and mon.converged_at["cycle"] == 2
    assert not MonitorCycles(1, min_cycles=2, truncate=False).feed(visits).converged
    with pytest.raises(ValueError, match="before"):
        MonitorCycles(1).feed([(5.0, 0), (4.0, 0)])


def sampled_count(segments, decisions, n, duration, d, dt=1e-3):
    """The until_apart count from positions sampled every ``dt``: per robot h, a count when
    it gets a goal within ``d`` of a lower-id robot, or when it comes within ``d`` of one
    while its current interference has ended."""
    ts = np.arange(0.0, duration + dt / 2, dt)
    pos = np.zeros((n, len(ts), 2))
    for i in range(n):
        for k, (t_from, plan) in enumerate(segments[i]):
            t_to = segments[i][k + 1][0] if k + 1 < len(segments[i]) else np.inf
            for t0, t1, x, y, vx, vy in plan:
                a, b = max(t0, t_from), min(t1, t_to)
                sel = (ts >= a) & (ts < b) if b > a else np.zeros(len(ts), bool)
                tau = ts[sel] - t0
                pos[i, sel, 0] = x + vx * tau
                pos[i, sel, 1] = y + vy * tau
    counts = [0] * n
    for h in range(1, n):
        dist = np.sqrt(((pos[:h] - pos[h][None]) ** 2).sum(axis=2)).min(axis=0)
        near = dist <= d
        dec = sorted(decisions[h])
        counted, j = False, 0
        for k, t in enumerate(ts):
            while j < len(dec) and dec[j] <= t:
                counted = bool(near[k])  # the goal's first feedback (decisions on the grid)
                counts[h] += counted
                j += 1
            if near[k] != counted:
                if near[k]:
                    counts[h] += 1
                counted = bool(near[k])
    return counts


@pytest.mark.parametrize("seed", range(3))
def test_until_apart_matches_a_sampled_reference(seed):
    """Three robots on random walks over a 2-d star: the exact count equals the count on
    positions sampled every 1 ms (the motion does not depend on the rule, so the plans taken
    at the decisions give every position)."""
    from tests.helpers import star_graph

    env = patrol_env.make(
        star_graph([6.0, 8.0, 10.0, 7.0]),
        n_robots=3,
        start_vertices=(1, 2, 3),
        interference_mode="until_apart",
        start_jitter=0.5,
        duration=150.0,
        anomalies=(0,),
        action_mode="any",
    )
    sim = env.unwrapped.sim
    rng = np.random.default_rng(seed)
    sim.reset(np.random.default_rng(seed))
    segments = [[] for _ in range(3)]
    decisions = [[] for _ in range(3)]
    while not sim.done:
        for i in list(sim.pending):
            goals = [v for v in range(sim.m) if v != sim.vertex[i]]
            sim.decide(i, goals[int(rng.integers(len(goals)))])
            segments[i].append((sim.now, list(sim.plan[i])))
            decisions[i].append(sim.now)
        sim.advance()
    # decisions falling on a sample instant are taken on the 1 ms grid
    dec = [[round(t, 3) for t in ds] for ds in decisions]
    counts = sampled_count(segments, dec, 3, 150.0, 2.0)
    assert sum(sim.interference) > 5
    assert sim.interference == counts


# ---- benchmarks/fidelity_grid2014.py's reading of the recorded runs ----------------------------


def _grid2014():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "fidelity_grid2014.py"
    spec = importlib.util.spec_from_file_location("patrol_grid2014", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_grid2014_recorded_runs_start_anew_where_the_cycle_does_not_rise(tmp_path):
    """A file with a one-block run numbered together with the next (cycle 1 twice), a complete
    run of 10 cycles and one stopped at 4: two runs reach 10 cycles; their final blocks give
    the interferences per minute (30 in 600 s = 3.0, 40 in 480 s = 5.0)."""
    head = (
        "file,run,cycle,worst_avg_node_idl,avg_graph_idl,median_graph_idl,std_graph_idl,"
        "worst_idl,interferences,time_elapsed,n_vertices\n"
    )
    lines = [f"grid_CR_4,1,{c},1,{50 + c},{40 + c},1,1,{3 * c},{60 * c},25" for c in range(1, 11)]
    lines += ["grid_CR_4,2,1,1,70,60,1,1,2,100,25"]  # stopped after one block
    lines += [f"grid_CR_4,2,{c},1,{60 - c},{50 - c},1,1,{4 * c},{48 * c},25" for c in range(1, 11)]
    lines += [f"grid_CR_4,3,{c},1,55,45,1,1,1,{50 * c},25" for c in range(1, 5)]
    (tmp_path / "cycles.csv").write_text(head + "\n".join(lines) + "\n")
    rec = _grid2014().recorded_runs(tmp_path)
    finals = rec[("CR", 4)]
    assert [(b["avg_graph_idl"], b["median_graph_idl"]) for b in finals] == [(60, 50), (50, 40)]
    assert [b["per_minute"] for b in finals] == pytest.approx([3.0, 5.0])


def test_grid2014_benchmark_skips_without_the_recorded_runs(tmp_path, monkeypatch, capsys):
    """Without cycles.csv the benchmark says where it looked and runs nothing."""
    import sys

    monkeypatch.setattr(sys, "argv", ["fidelity_grid2014.py", "--data", str(tmp_path)])
    _grid2014().main()
    assert "skipped: the recorded 2014 runs are not at" in capsys.readouterr().out
