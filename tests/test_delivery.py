"""Message delivery through private tables with the reference's polling loss
(baselines/delivery.py; docs/baselines.md): hand-computed times."""

from __future__ import annotations

import numpy as np
import pytest

import baselines
import patrol_env
from baselines.delivery import POLL_PERIOD, Mailbox, reference_agent_loop, resolve_delivery
from patrol_env.config import FIDELITY_PRESETS, PatrolConfig
from tests.helpers import line_graph


def test_poll_period_is_the_reference_loop_rate():
    assert POLL_PERIOD == pytest.approx(1 / 30)  # ros::Rate loop_rate(30), PatrolAgent.cpp:359


def test_mailbox_applies_the_last_message_of_each_poll():
    """Robot 2 decided at t = 0 and sent one message (busy 0.2 s): it polls at 0.2, 0.3, ...
    (P = 0.1 here).  Deliveries at 0.2 -> poll 0.2, 0.25 -> 0.3, 0.51 and 0.53 -> both at 0.6,
    the earlier lost; its own message is ignored; a robot that has not decided polls nothing."""
    box = Mailbox(3, message_delay=0.2, poll_period=0.1)
    box.restart(2, 0.0, 0.2)
    for t, sender, payload in (
        (0.0, 0, "a"),
        (0.05, 1, "b"),
        (0.2, 2, "own"),
        (0.31, 0, "c"),
        (0.33, 1, "d"),
    ):
        box.send(t, sender, payload)
    assert box.collect(0, 1.0) == []  # robot 0 has not decided: no polls yet
    got = box.collect(2, 1.0)
    assert [(s, p) for _, s, p in got] == [(0, "a"), (1, "b"), (1, "d")]
    assert [t for t, _, _ in got] == pytest.approx([0.2, 0.3, 0.6])
    assert (box.applied, box.lost) == (3, 1)
    # delivered at 0.95 and 1.05: the poll at 1.0 is the goal-handling tick of the decision
    # at 1.0, so both wait for the first poll after it (1.0 + 0.2), where the later wins
    box.send(0.75, 0, "e")
    box.send(0.85, 1, "f")
    assert box.collect(2, 1.0) == []
    box.restart(2, 1.0, 0.2)
    got = box.collect(2, 2.0)
    assert [(s, p) for _, s, p in got] == [(1, "f")]
    assert got[0][0] == pytest.approx(1.2)
    assert box.lost == 2
    with pytest.raises(ValueError, match="delivery order"):
        box.send(0.5, 0, "late")
    with pytest.raises(ValueError, match="poll_period"):
        Mailbox(2, 0.2, poll_period=0.0)


def test_delivery_default_follows_the_mechanism_not_the_preset_name():
    """The default delivery is "tables" exactly when the config sends messages through the
    reference agent's loop (``message_channel="agent_loop"``), whatever the preset's name and
    whatever the interference mode."""
    ros, graph = PatrolConfig(fidelity="ros"), PatrolConfig(fidelity="graph")
    assert resolve_delivery(None, ros) == "tables"
    assert resolve_delivery(None, graph) == "global"
    assert resolve_delivery(None, graph.replace(message_channel="agent_loop")) == "tables"
    assert resolve_delivery(None, ros.replace(message_channel="global")) == "global"
    assert resolve_delivery(None, ros.replace(interference_mode="none")) == "tables"
    assert reference_agent_loop(PatrolConfig(fidelity="fork"))
    assert reference_agent_loop(PatrolConfig(fidelity="ros_2014"))
    assert resolve_delivery("global", ros) == "global"
    with pytest.raises(ValueError, match="delivery"):
        resolve_delivery("instant", graph)
    for fidelity, used in (("graph", "global"), ("ros", "tables")):
        for name in ("GBS", "SEBS", "CBLS"):
            pol = baselines.make(name)
            env = patrol_env.make(line_graph([10.0, 10.0]), n_robots=2, fidelity=fidelity)
            env.reset(seed=0)
            pol.reset(env, seed=0)
            assert pol.delivery_used == used


def test_delivery_reads_the_world_config_of_any_view():
    """The policies resolve delivery from the coordination view's ``world`` (the world config
    the simulator runs), so a view made on the simulator alone, whose ``config`` is that world
    config and has no flat ``message_channel``, decides as the env's own view does; a lossy
    channel makes "global" an error through either."""
    cfg = PatrolConfig(fidelity="ros", message_loss=0.25)
    env = patrol_env.make(line_graph([10.0, 10.0]), n_robots=2, config=cfg)
    env.reset(seed=0)
    bare = patrol_env.CoordinationView(env.sim)
    assert bare.config is bare.world is env.view.world is env.sim.cfg
    for config in (cfg, cfg.world, env.view.world, bare.world):
        assert reference_agent_loop(config)
        assert resolve_delivery(None, config) == "tables"
        with pytest.raises(ValueError, match="loses coordination messages"):
            resolve_delivery("global", config)
    lossless = PatrolConfig(fidelity="ros").world
    assert resolve_delivery("global", lossless) == "global"
    assert not reference_agent_loop(None)


@pytest.mark.parametrize("alg", ["GBS", "SEBS", "CBLS", "DTAG", "DTAP"])
def test_the_ros_mechanisms_set_by_hand_give_the_ros_episode(alg):
    """A user who sets the ros preset's fields by hand under fidelity="graph" gets exactly the
    ros episode: the policies read the mechanisms (delivery, DTAP's waits), not the name."""
    pol = baselines.make(alg)
    kw = {"n_robots": 4, "duration": 300.0, "action_mode": pol.action_mode}
    by_name = patrol_env.rollout(patrol_env.make("office", fidelity="ros", **kw), pol, seed=1)
    by_hand = patrol_env.make("office", fidelity="graph", **FIDELITY_PRESETS["ros"], **kw)
    assert pol.delivery_used == "tables"
    got = patrol_env.rollout(by_hand, pol, seed=1)
    assert pol.delivery_used == "tables"
    for key in ("avg_idleness", "decisions", "interference", "worst_idleness"):
        assert got[key] == by_name[key], key


def sebs_on_a_line():
    """SEBS with private tables on the line 0-1-2-3-4 (10 m edges), robots at 0, 2, 4."""
    env = patrol_env.make(
        line_graph([10.0] * 4),
        n_robots=3,
        start_vertices=(0, 2, 4),
        interference_mode="none",
        start_jitter=0.0,
    )
    pol = baselines.make("SEBS", delivery="tables")
    obs, infos = env.reset(seed=0)
    pol.reset(env, seed=0)
    return env, pol, obs, infos


def test_sebs_tables_are_fed_by_polled_messages():
    """At t = 0 all three decide and send (vertex, intention), delivered at 0.2 s, when every
    robot's loop restarts after its own 0.2 s send: each robot's first poll (0.2) holds the
    messages of the two others and applies only the later sent one (robot 0 and robot 1
    keep robot 2's, robot 2 keeps robot 1's).  Every leg is 10 m: all arrive at 0.2 + 12 = 12.2 and robot 0, first in id order,
    decides with last_visit = 0.1 at its start (the reference's init), 12.2 at its own visit,
    0.2 at vertex 4 (robot 2's start, applied at the poll), 0 elsewhere; it knows robot 2's
    intention (3) and not robot 1's (lost)."""
    env, pol, obs, infos = sebs_on_a_line()
    actions = pol.act(obs, infos)
    assert actions["robot_0"] == 1 and actions["robot_2"] == 3
    obs, _, _, _, infos = env.step(actions)
    assert env.unwrapped.view.time == pytest.approx(12.2)
    assert env.unwrapped.view.deciding == (0, 1, 2)
    pol.act(obs, infos)
    assert pol.last_seen[0].tolist() == pytest.approx([0.1, 12.2, 0.0, 0.0, 0.2])
    assert pol.tab_intention[0].tolist() == [-1, -1, 3]
    assert pol.tab_intention[2].tolist() == [-1, int(actions["robot_1"]), -1]
    assert pol.mailbox.lost == 3 and pol.mailbox.applied == 3
    # robot 0's idleness at its decision is its own table's: 12.2 - last_visit
    assert pol.inst[0].tolist() == pytest.approx([12.1, 0.0, 12.2, 12.2, 12.0])


def test_global_delivery_reads_the_exact_shared_table():
    """The same start with delivery="global": intentions of the lower ids decided in the
    same instant are known at once, and no mailbox exists."""
    env = patrol_env.make(
        line_graph([10.0] * 4),
        n_robots=3,
        start_vertices=(0, 2, 4),
        interference_mode="none",
        start_jitter=0.0,
    )
    pol = baselines.make("SEBS")
    obs, infos = env.reset(seed=0)
    pol.reset(env, seed=0)
    assert pol.delivery_used == "global" and pol.mailbox is None
    pol.act(obs, infos)
    assert pol._others_intend(2) == [1, pol._chosen[1]]


def test_cbls_running_mean_takes_the_previous_updates_idleness():
    """CBLS's table folds a visit with the idleness of its previous update
    (CBLS_Agent.cpp:153-164): robot k's inst at v is 5 (updated at t = 5), a visit of v
    polled at t = 9 gives avg = (0 * 0 + 5) / 1 = 5, not 9; afterwards inst = t - last."""
    env = patrol_env.make(
        line_graph([10.0, 10.0]),
        n_robots=2,
        start_vertices=(0, 2),
        interference_mode="none",
        start_jitter=0.0,
    )
    pol = baselines.make("CBLS", delivery="tables")
    env.reset(seed=0)
    pol.reset(env, seed=0)
    assert pol.node_count.tolist() == [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    pol.last_seen[0] = [0.1, 0.0, 0.0]
    np.subtract(5.0, pol.last_seen[0], out=pol.inst[0])
    pol._on_message(0, 9.0, 1, (1, 0))
    assert pol.node_count[0].tolist() == [1.0, 1.0, 0.0]
    assert pol.avg_idleness[0].tolist() == [0.0, 5.0, 0.0]
    assert pol.inst[0].tolist() == pytest.approx([8.9, 0.0, 9.0])
    assert pol.tab_intention[0].tolist() == [-1, 0]
    # A(v) = (a n + I) / (n + 1) from robot 0's own table
    assert pol.expected_idleness(0).tolist() == pytest.approx([8.9 / 2, 5.0 / 2, 9.0])


def test_dtag_tables_arrive_after_the_message_delay():
    """DTAG with delivery="tables" on the line 0-1-2-3-4 (4 m apart), robots at 0 and 4: at
    t = 0 robot 0 heads for 1 and robot 1 for 3 (U = 100 - 0.75 c - 5 d), neither seeing the
    other's table, which arrives at 0.2 s: robot 0's table then ages to 0.2 (100.2 each, 0.2
    at its start) and takes the min with robot 1's table of t = 0 (100 each, 0 at its goal 3 and
    its start 4).  Both arrive at 0.2 + 6 = 6.2 s, where robot 0 ages its table by 6 s and zeroes
    its vertex 1: [6.2, 0, 106, 6, 6] (with instant delivery it would be 106.2 at 2)."""
    from tests.test_auction import LINE5
    from tests.test_task_assignment import start

    pol = baselines.make("DTAG", delivery="tables")
    env, obs, infos = start(LINE5, [0, 4], pol)
    actions = pol.act(obs, infos)
    assert actions == {"robot_0": 1, "robot_1": 3}
    assert pol.tables[1].g.tolist() == [100.0, 100.0, 100.0, 100.0, 0.0]  # nothing received
    obs, _, _, _, infos = env.step(actions)
    assert env.unwrapped.view.time == pytest.approx(6.2)
    pol.act(obs, infos)
    assert pol.tables[0].g.tolist() == pytest.approx([6.2, 0.0, 106.0, 6.0, 6.0])
    assert pol.tables[1].g.tolist() == pytest.approx([6.0, 6.0, 106.0, 0.0, 6.2])
    assert len(pol._queue) == 2  # the two TABLEs of t = 6.2, due at 6.4
    pol = baselines.make("DTAG")  # graph fidelity: instant delivery, as before
    env, obs, infos = start(LINE5, [0, 4], pol)
    pol.act(obs, infos)
    assert pol.delivery_used == "global"
    assert pol.tables[1].g.tolist() == [0.0, 0.0, 100.0, 100.0, 0.0]
