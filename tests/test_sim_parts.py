"""PatrolSim's parts declare what they touch (docs/architecture.md, "Simulator"): the event kinds
each handles make the dispatch table, the named signals connect the parts instead of references,
and every name callers read on the simulator is its owner's own state."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import patrol_env
from patrol_env.sim import core
from patrol_env.sim.anomalies import GroundTruth
from patrol_env.sim.apart import UntilApart
from patrol_env.sim.blocking import Blocking
from patrol_env.sim.channel import Channel
from patrol_env.sim.contacts import ContactSearch
from patrol_env.sim.core import PatrolSim
from patrol_env.sim.events import (
    ABORT,
    APART,
    ARRIVE,
    BLOCK,
    EXCH,
    FAIL,
    INTF,
    KIND_NAMES,
    PASS,
    RECOVER,
    REVIVE,
    STALL,
    TRUTH,
    UNBLOCK,
    Signals,
    SimError,
    dispatch_table,
)
from patrol_env.sim.exchanges import Exchanges
from patrol_env.sim.failures import Failures
from patrol_env.sim.legs import LegPlanner
from patrol_env.sim.readout import Readout
from patrol_env.sim.visits import Visiting

PART_TYPES = (
    GroundTruth,
    LegPlanner,
    ContactSearch,
    Blocking,
    UntilApart,
    Failures,
    Channel,
    Exchanges,
    Visiting,
    Readout,
)


def test_patrol_sim_inherits_from_nothing():
    assert PatrolSim.__bases__ == (object,)


def _run(env, seed: int, stop_at: float | None = None):
    """Random neighbours on the bare simulator, up to ``stop_at`` (or the end)."""
    sim = env.unwrapped.sim
    nb = env.unwrapped.graph.neighbors
    rng = np.random.default_rng(seed)
    sim.reset(np.random.default_rng(seed))
    while not sim.done and (stop_at is None or sim.now < stop_at):
        for i in list(sim.pending):
            n = nb[sim.vertex[i]]
            sim.decide(i, n[int(rng.random() * len(n))])
        sim.advance()
    return sim


#: the containers read on PatrolSim, by owner (a path from the simulator)
OWNED = {
    "world": "anomalies truth schedule sensor beliefs tracker detection",
    "robots": "vertex prev goal plan start_wait pending rest arrival depart travel leg leg_edge0 leg_arcs "
    "aborted abandoned cancelling cancels interference distance decisions",
    "pairs": "W last_exchange exchange_log",
    "visits": "last_visit last_visit_by visit_count visit_count_by visit_log route_log "
    "visit_reward",
    "blocking.state": "blocked_by block_since blocks lost yields recoveries",
    "failures.state": "alive failed_at failure_log",
}
#: the numbers read on PatrolSim, by owner
COUNTED = {
    "events": "now",
    "world": "invalid_actions",
    "pairs": "exchange_base n_exchanges",
    "visits": "visit_base n_visits",
    "blocking.state": "stalls stall_draws",
    "failures.state": "robot_failures",
    "channel": "exchanges_lost messages_lost message_draws exchange_draws message_draws_log",
}


def _owner(sim, path: str):
    obj = sim
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


@pytest.mark.parametrize(
    "kw",
    [
        dict(
            fidelity="ros", failure_rate=20.0, failure_recovery_time=30.0, record_trajectories=True
        ),
        dict(fidelity="ros_2014", failures=[(40.0, 1)], failure_mode="vanish"),
        dict(fidelity="fork", exchange_loss=0.3, message_channel="agent_loop", message_loss=0.2),
    ],
)
def test_every_name_read_on_the_simulator_is_its_owners_state(kw):
    """The containers on PatrolSim are the very objects of their owners, mid-episode and at
    the end (so no part ever replaces one); the numbers are their owners' and read-only."""
    env = patrol_env.make("office", n_robots=5, duration=300.0, **kw)
    for stop in (150.0, None):
        sim = _run(env, seed=4, stop_at=stop)
        for path, names in OWNED.items():
            owner = _owner(sim, path)
            for name in names.split():
                assert getattr(sim, name) is getattr(owner, name), (path, name, stop)
        for path, names in COUNTED.items():
            owner = _owner(sim, path)
            for name in names.split():
                assert getattr(sim, name) == getattr(owner, name), (path, name, stop)
    assert sim.n_visits == len(sim.visit_log) > 0  # record_trajectories or a short episode
    with pytest.raises(AttributeError):
        sim.now = 12.5
    sim.count_invalid_action()
    sim.count_invalid_action()
    assert sim.invalid_actions == sim.world.invalid_actions == 2


def test_the_simulators_calls_are_its_parts():
    env = patrol_env.make("office", n_robots=3, duration=50.0)
    sim = _run(env, seed=0)
    assert sim.metrics() == sim.readout.metrics()
    assert sim.summary() == sim.readout.summary()
    assert sim.idleness_integral(20.0) == sim.visiting.idleness_integral(20.0)
    assert sim.robots_remaining() == 3


def test_the_dispatch_table_names_one_part_per_kind():
    """Each kind the event backend can push is handled by the part that declares it."""
    env = patrol_env.make("office", n_robots=4, duration=50.0, fidelity="ros", failures=[(10.0, 1)])
    sim = env.unwrapped.sim
    owner = {kind: h.__self__ for kind, h in enumerate(sim.handlers) if hasattr(h, "__self__")}
    want = {
        TRUTH: sim.ground,
        ARRIVE: sim.legs,
        PASS: sim.legs,
        ABORT: sim.legs,
        EXCH: sim.contacts,
        INTF: sim.contacts,
        BLOCK: sim.blocking,
        UNBLOCK: sim.blocking,
        RECOVER: sim.blocking,
        STALL: sim.blocking,
        FAIL: sim.failures,
        REVIVE: sim.failures,
    }
    assert owner == want
    with pytest.raises(SimError, match="no part handles APART"):  # interference_mode="ros"
        sim.handlers[APART](1, 0, 3.0, 0)
    apart = patrol_env.make("office", n_robots=4, fidelity="ros_2014").unwrapped.sim
    assert apart.handlers[APART].__self__ is apart.contacts
    plain = patrol_env.make("office", n_robots=4, interference_mode="none").unwrapped.sim
    with pytest.raises(SimError, match="no part handles INTF"):
        plain.handlers[INTF](1, 0, 3.0, 0)


def test_two_parts_declaring_one_kind_is_an_error():
    sim = patrol_env.make("office", n_robots=2).unwrapped.sim

    class Rival:
        def handles(self):
            return {FAIL: lambda a, b, t, ver: None}

    with pytest.raises(SimError, match="two parts handle FAIL events: Failures and Rival"):
        dispatch_table((*sim.parts, Rival()))
    assert len(KIND_NAMES) == len(sim.handlers) == 13


def test_signals_are_named_and_called_in_order():
    signals = Signals()
    got = []
    signals.connect("arrived", lambda i, v, t: got.append(("first", i, v, t)))
    signals.connect("arrived", lambda i, v, t: got.append(("second", i, v, t)))
    signals.arrived.send(2, 7, 1.5)
    assert got == [("first", 2, 7, 1.5), ("second", 2, 7, 1.5)]
    with pytest.raises(SimError, match="no signal 'arrival'; the signals are decided, arrived"):
        signals.connect("arrival", print)


def test_a_listener_sees_every_arrival_and_pass():
    """A part listening to ``arrived`` and ``passed`` sees each vertex reached, as the route log
    records it (the route log is the visiting part's own listener)."""
    env = patrol_env.make("office", n_robots=4, duration=400.0, record_trajectories=True)
    sim = env.unwrapped.sim
    seen = []
    sim.signals.connect("arrived", lambda i, v, t: seen.append((t, i, v)))
    sim.signals.connect("passed", lambda i, v, t: seen.append((t, i, v)))
    _run(env, seed=1)
    assert seen == sim.route_log[4:]  # the start vertices are logged at t = 0
    assert len(seen) > 20


def test_parts_hold_no_other_part_but_their_declared_collaborators():
    """The parts talk through signals; the only references left are the pair search's rules
    (blocking, the 2014 count), its exchanges, and the exchanges' channel."""
    for kw in (dict(fidelity="ros"), dict(fidelity="ros_2014", failure_mode="vanish")):
        sim = patrol_env.make("office", n_robots=3, **kw).unwrapped.sim
        sim.reset(np.random.default_rng(0))
        held = {}
        for part in sim.parts + (sim.exchanges, sim.channel):
            refs = {type(v).__name__ for v in vars(part).values() if isinstance(v, PART_TYPES)}
            if refs:
                held[type(part).__name__] = refs
        assert held == {
            "ContactSearch": {"Blocking", "UntilApart", "Exchanges"},
            "Exchanges": {"Channel"},
        }


def test_the_motion_seam_chooses_the_event_parts():
    sim = patrol_env.make("office", n_robots=3).unwrapped.sim
    assert sim.bodies is None
    assert sim.parts[-3:] == (sim.contacts, sim.blocking, sim.apart)
    assert {type(p).__name__ for p in sim.parts[:-3]} == {
        "GroundTruth",
        "LegPlanner",
        "Failures",
        "Visiting",
        "Readout",
    }


def test_no_name_is_bound_by_setattr():
    """Every name on PatrolSim is written out (an IDE or grep finds its owner)."""
    import inspect

    assert "setattr" not in inspect.getsource(core)


@pytest.mark.skipif(
    importlib.util.find_spec("navground") is None, reason="navground is not installed"
)
def test_the_motion_seam_swaps_the_motion_and_contact_parts():
    """Under navground the bodies replace the event model's motion and contact parts; the
    shared parts and their events (TRUTH, FAIL, REVIVE) are the same."""
    sim = patrol_env.make(
        "cumberland", n_robots=2, backend="navground", failures=[(5.0, 1)]
    ).unwrapped.sim
    assert sim.contacts is None and sim.apart is None and sim.bodies is not None
    assert {type(p).__name__ for p in sim.parts} == {
        "GroundTruth",
        "LegPlanner",
        "Failures",
        "Visiting",
        "Readout",
    }
    assert sim.handlers[TRUTH].__self__ is sim.ground
    assert sim.handlers[FAIL].__self__ is sim.handlers[REVIVE].__self__ is sim.failures
    for kind in (EXCH, INTF, APART, BLOCK, UNBLOCK, RECOVER, STALL):
        with pytest.raises(SimError, match=f"no part handles {KIND_NAMES[kind]}"):
            sim.handlers[kind](1, 0, 1.0, 0)
    sim.reset(np.random.default_rng(0))
    assert sim.decide == sim.bodies.decide and sim.advance == sim.bodies.advance
