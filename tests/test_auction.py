"""DTAP as the reference code runs it (baselines/auction.py): hand-computed decisions on lines."""

from __future__ import annotations

import numpy as np
import pytest

import patrol_env
from baselines.auction import DynamicTaskAssignmentAuction, int16_field
from baselines.auction_events import ARRIVAL
from tests.helpers import line_graph, patrolling_sim_map
from tests.test_task_assignment import line, start

INF = float("inf")
# Line 0 (x=0) - 1 (4) - 2 (8) - 3 (12) - 4 (16): m = 5, so N = 5, G starts at 10 and
# U(cv, v) = G(v) - 2 hops(cv, v) 5.
LINE5 = line([0.0, 4.0, 8.0, 12.0, 16.0])


def test_scale_is_the_number_of_vertices():
    """G starts at 2N and U charges 2 hops N with N = 5 vertices (not the 2 robots)."""
    pol = DynamicTaskAssignmentAuction()
    start(LINE5, [0, 4], pol)
    assert pol.tables[0].tolist() == [10.0] * 5
    assert pol.utility(0, 0).tolist() == [10.0, 0.0, -10.0, -20.0, -30.0]
    pol = DynamicTaskAssignmentAuction(scale_n=2)  # overridable
    start(LINE5, [0, 4], pol)
    assert pol.tables[1].tolist() == [4.0] * 5 and pol.utility(1, 4)[0] == 4.0 - 16.0


def test_records_are_sticky_and_forced():
    """A record changes only for a bid at most its value (an equal bid takes it over); the
    auctioneer's own bid is forced; records of different robots may differ."""
    pol = DynamicTaskAssignmentAuction()
    start(LINE5, [0, 4], pol)
    steps = [
        (5.0, 0, 5.0, 0),
        (6.0, 1, 5.0, 0),
        (5.0, 1, 5.0, 1),
        (0.0, 0, 0.0, 0),
        (0.0, 1, 0.0, 1),
        (3.0, 0, 0.0, 1),
    ]  # a record of 0 yields only to another 0
    for b, sender, value, owner in steps:
        pol.record(1, 2, b, sender)
        assert (pol.value[1][2], pol.owner[1][2]) == (value, owner)
    pol.force(1, 2, 9.0)
    assert (pol.value[1][2], pol.owner[1][2]) == (9.0, 1)
    assert (pol.value[0][2], pol.owner[0][2]) == (INF, -1)  # robot 0's records are its own


def test_reply_is_the_record_and_only_by_its_owner():
    """Robot 1 owns vertex 2 with an old bid of 3: to robot 0's request (5) it replies 3, not its
    fresh bid (8 from its start 4); robot 0 records 3 and loses.  A non-owner does not reply."""
    pol = DynamicTaskAssignmentAuction()
    start(LINE5, [0, 4], pol)
    pol.record(1, 2, 3.0, 1)
    pol.centre[1] = 4
    assert pol.bid(1, 2) == 8.0 * (1 + 1)  # it owns {2}: 8 px from its centre, times 2
    pol.force(0, 2, 5.0)
    pol.request(0, 2, 5.0)
    assert (pol.value[1][2], pol.owner[1][2]) == (3.0, 1)
    assert (pol.value[0][2], pol.owner[0][2]) == (3.0, 1)
    assert pol.messages == {"table": 0, "request": 1, "bid": 1}
    pol.record(1, 3, 1.0, 0)  # robot 1 holds robot 0's bid 1 on vertex 3: no reply to 2
    pol.force(0, 3, 2.0)
    pol.request(0, 3, 2.0)
    assert pol.messages["bid"] == 1 and pol.owner[0][3] == 0


def test_centre_recomputed_on_task_change_and_skips_the_previous():
    """Line at x = 0, 2, 5, 6, 10, robot 0 at 0; tasks added one by one (summed path costs):
    {2}: cur 0: 5, 2: 0 -> 2.  {2, 3}: cur 11, 3: 1 (2, the previous centre, is skipped: it
    would tie at 1 and come first) -> 3.  {2, 3, 4}: cur 21, 2: 6, 4: 9 (3 skipped: it would
    win with 5) -> 2.  A record that changes no task leaves the centre alone."""
    pol = DynamicTaskAssignmentAuction()
    start(line([0.0, 2.0, 5.0, 6.0, 10.0]), [0, 4], pol)
    centres = []
    for v in (2, 3, 4):
        pol.record(0, v, 1.0, 0)
        centres.append(pol.centre[0])
    assert centres == [2, 3, 2] and pol.tasks(0) == [2, 3, 4] and pol.n_active[0] == 3
    assert pol.bid(0, 1) == 3.0 * 4
    pol.cur[0] = 4
    pol.record(0, 1, 7.0, 1)  # not a task of robot 0: no recomputation from the new cur
    assert pol.centre[0] == 2


def test_first_decisions_by_hand():
    """At t = 0 on LINE5 with robots at 0 and 4 (comments: the hand computation)."""
    pol = DynamicTaskAssignmentAuction()
    env, obs, infos = start(
        LINE5, [0, 4], pol, message_delay=0.0, decision_delay=0.2
    )  # the arrival times by hand
    # Robot 0, G0 = [0, 10, 10, 10, 10].  Auction from 0: U = [., 0, -10, -20, -30].
    #   1: bid 4 (from centre 0); robot 1 bids 12, records (4, 0), no reply -> won; tasks {1},
    #   centre 1 (sums 4, 0).  TABLE [0, 10, 10, 10, 10].
    # Auction from 1 (cur 0, 1 excluded): U = [-10, ., 0, -10, -20].
    #   2: bid 4 * 2 = 8; robot 1 bids 8 * 1 = 8 (equal: it takes the record), replies 8 ->
    #      lost; not stale (10 < 8 + 2 * 4).  Robot 1: tasks {2}, centre 2.
    #   3: bid 8 * 2 = 16; robot 1: 4 * 2 = 8, replies 8 -> lost.  Robot 1: tasks {2, 3}:
    #      centre 3 (cur 4: 12; 2 is the previous centre, skipped; 3: 4).
    #   4: bid 12 * 2 = 24; robot 1: 4 * 3 = 12, replies 12 -> lost.  Robot 1: {2, 3, 4},
    #      centre 4 (cur 4: 12; 2: 12 is not lower; 3 skipped).
    #   all lost: the exclusions are cleared but for cur 0; 1 (U = 10) comes first, its bid is
    #   0 (its next vertex) -> won: nn = 1 = nxt.  5 rounds: waits 1.0 + 4 * 1.1 = 5.4 s.
    # Robot 1, G1 = min([10, 10, 10, 10, 0], TABLE) = [0, 10, 10, 10, 0]; centre 4, 3 tasks.
    #   From 4: 3 (U 0): forced 4 * 4 = 16; robot 0 holds (8, 1) and bids 8 * 2 = 16 -> no
    #   reply -> won.  TABLE.  From 3: U = [-30, -10, 0, ., .]:
    #   2: 8 * 4 = 32; robot 0 bids 4 * 2 = 8 <= its record 8 -> replies 8 -> lost (robot 1
    #      loses task 2); robot 0: tasks {1, 2}, centre 2 (cur 0: 12; 1 skipped; 2: 4).
    #   1: 12 * 3 = 36; robot 0 bids 0 (its next) -> replies 0 -> lost, locked (record 0).
    #   0: 16 * 3 = 48; robot 0 bids 8 * 3 = 24 -> lost.  Pass 2: 3 (U 10) with bid 0 -> won.
    #   Waits 1.3 + 1.3 + 3 * 1.2 = 6.2 s.
    first = pol.act(obs, infos)
    assert first == {"robot_0": 1, "robot_1": 3}
    assert pol.nxt == [1, 3] and pol.nn == [1, 3] and pol.centre == [1, 4]
    assert pol.tasks(0) == [0, 1, 2] and pol.tasks(1) == [3, 4]
    assert pol.value[0] == [24.0, 0.0, 8.0, 0.0, 12.0] and pol.owner[0] == [0, 0, 0, 1, 1]
    assert pol.last_wait == pytest.approx([5.4, 6.2])
    assert pol.auction_rounds == 10 and pol.deadlocks == 0
    assert pol.messages == {"table": 2, "request": 10, "bid": 6}
    assert pol.tables[0].tolist() == [0.0, 10.0, 10.0, 10.0, 0.0]
    # both arrive at t = 6.2 where their next vertex is the one reached: each completes that
    # goal at once (a second table) and heads for the vertex of a new auction
    obs, _, _, _, infos = env.step(first)
    assert env.unwrapped.view.time == pytest.approx(6.2)
    acts = pol.act(obs, infos)
    assert pol.cur == [1, 3] and acts == {"robot_0": pol.nxt[0], "robot_1": pol.nxt[1]}
    assert 1 not in (pol.nxt[0], pol.nn[0]) and pol.messages["table"] == 2 + 2 * 2


def test_table_shared_at_departure():
    """On arrival robot 0 zeroes the vertex it LEFT and its next vertex, not the one reached, in
    the table it sends; robot 1 ages its own and keeps the element-wise minimum."""
    pol = DynamicTaskAssignmentAuction()
    env, obs, infos = start(LINE5, [0, 4], pol)
    pol.act(obs, infos)
    pol.cur[0], pol.nxt[0], pol.nn[0] = 0, 1, 2  # as if it had left 0 for 1, then 2
    pol.tables[0][:] = [5.0, 3.0, 7.0, 8.0, 1.25]
    pol.tables[1][:] = [9.0, 9.0, 9.0, 2.0, 0.0]
    sent = []
    pol.send_table = lambda i: (
        sent.append(pol.tables[i].copy()) or DynamicTaskAssignmentAuction.send_table(pol, i)
    )
    pol._goal_complete(0)
    assert sent[0].tolist() == [0.0, 3.0, 0.0, 8.0, 1.25]
    assert pol.tables[1].tolist() == [0.0, 3.0, 0.0, 2.0, 0.0]
    assert pol.cur[0] == 1 and pol.nxt[0] == 2


def test_int16_message_fields():
    """Bids travel as C ints, idleness in tenths; a field above 32767 is sent as 32000."""
    assert [int16_field(x) for x in (12.9, 32767.5, 32768.0, 45000.7)] == [12, 32767, 32000, 32000]
    pol = DynamicTaskAssignmentAuction()
    start(LINE5, [0, 4], pol)
    pol.tables[0][:] = [0.26, 3276.79, 3276.8, 4000.0, 10.0]
    pol.tables[1][:] = 5000.0
    pol.send_table(0)
    assert pol.tables[1].tolist() == [0.2, 3276.7, 3200.0, 3200.0, 10.0]


@pytest.mark.parametrize("robot1_next, taken", [(None, 1), (1, 4)])
def test_stale_neighbour_override_and_zero_lock(robot1_next, taken):
    """Robot 0 (centre 4, 3 tasks) takes its very stale neighbour 1 though robot 1 bids lower
    (4 < 48), unless robot 1 bids 0 (heading there): its record 0 locks 1; robot 0 then loses
    2 (32 vs 8) and 3 (16 vs 12) and wins 4 with bid 0."""
    pol = DynamicTaskAssignmentAuction()
    start(line([0.0, 4.0, 8.0, 12.0, 16.0, 20.0]), [0, 2], pol)
    for v in (3, 4, 5):
        pol.record(0, v, 0.5, 0)  # robot 0 owns {3, 4, 5}
    pol.centre[0] = 4
    pol.tables[0][:] = [0.0, 100.0, 0.0, 0.0, 0.0, 0.0]  # 100 > 16.7 + 2 * 37.3
    pol.nxt[1] = robot1_next
    assert pol.auction(0, 0) == taken


def test_all_lost_keeps_looping_until_a_pass_repeats():
    """Robot 1 holds sticky low records on every vertex: robot 0's first auction loses every
    candidate in every pass; the second pass repeats the first, so it takes the best-U one."""
    pol = DynamicTaskAssignmentAuction()
    start(LINE5, [0, 4], pol)
    pol.auction_waits = []
    for k in (0, 1):
        for v in range(5):
            pol.record(k, v, 0.25, 1)
    assert pol.auction(0, 0) == 1
    assert pol.deadlocks == 1 and pol.auction_rounds == 8  # two passes over 1, 2, 3, 4
    assert pol.auction_waits == [pytest.approx(8.0)]


def test_round_wait_grows_with_tasks_up_to_the_timeout():
    """A lone robot wins every first round: waits 1.0 (no task) then 1.1 (one task); with
    timeout 1.05 the second round waits 1.05."""
    for timeout, wait in ((3.0, 2.1), (1.05, 2.05)):
        pol = DynamicTaskAssignmentAuction(timeout=timeout)
        env, obs, infos = start(LINE5, [0], pol)
        assert pol.act(obs, infos) == {"robot_0": 1}
        assert pol.nn == [2] and pol.last_wait == [pytest.approx(wait)]
        assert pol.msg_count == 3  # request, table, request
        assert pol.departure_wait == [pytest.approx(1.0)]  # the first auction, before leaving


def test_departure_wait_follows_the_reference_timeline():
    """At its arrival (t = 6.2) a lone robot departs at once (its next-next auction ran while it
    travelled, 2.1 s in all); had that auction lasted until t = 10, it would wait 3.8 s."""
    for busy, wait in ((None, 0.0), (10.0, 3.8)):
        pol = DynamicTaskAssignmentAuction()
        env, obs, infos = start(LINE5, [0], pol, message_delay=0.0, decision_delay=0.2)
        obs, _, _, _, infos = env.step(pol.act(obs, infos))
        assert env.unwrapped.view.time == pytest.approx(6.2)
        if busy is not None:
            pol._busy_until[0] = busy
        assert pol.act(obs, infos) == {"robot_0": 2}
        assert pol.departure_wait[0] == pytest.approx(wait)
        assert pol.last_wait[0] == pytest.approx(1.2)  # one round, 2 tasks


def test_goal_stays_valid_over_an_episode():
    """A cumberland episode: every goal is another vertex (the env raises otherwise), the records
    diverge between robots, and every vertex is some robot's task."""
    env = patrol_env.make(
        patrolling_sim_map("cumberland"), n_robots=8, action_mode="any", duration=600.0
    )
    pol = DynamicTaskAssignmentAuction()
    patrol_env.rollout(env, pol, seed=0)
    owned = {v for k in range(8) for v in pol.tasks(k)}
    assert owned == set(range(40))
    assert any(pol.value[k] != pol.value[0] for k in range(1, 8))
    assert np.isfinite(pol.tables[0]).all()


def test_max_passes_is_checked():
    """A pass bound below 1 is refused at reset, naming the parameter."""
    with pytest.raises(ValueError, match="max_passes"):
        start(LINE5, [0], DynamicTaskAssignmentAuction(max_passes=0))


def test_own_messages_delay_the_departure():
    """Each TABLE and REQUEST the deciding robot sends before its goal delays the departure by
    message_delay (replies block their senders; the next-next auction runs after the goal is
    sent): a lone robot's first decision sends request, table (then request while it
    travels), so it arrives 2 * 0.2 s later than without the delay."""
    times = []
    for delay in (0.0, 0.2):
        pol = DynamicTaskAssignmentAuction()
        env, obs, infos = start(LINE5, [0], pol, message_delay=delay)
        env.step(pol.act(obs, infos))
        assert pol.own_count == 3
        times.append(env.unwrapped.view.time)
    assert times[1] - times[0] == pytest.approx(2 * 0.2)


def test_auction_waits_delay_the_departure():
    """With apply_waits the lone robot's first departure waits its first auction's rounds
    (departure_wait, recorded before the departure) on top of the messages; the default
    follows the env's fidelity: on under "ros", off under "graph"."""
    times, waits = [], []
    for apply in (False, True):
        pol = DynamicTaskAssignmentAuction(apply_waits=apply)
        env, obs, infos = start(LINE5, [0], pol)
        env.step(pol.act(obs, infos))
        times.append(env.unwrapped.view.time)
        waits.append(pol.departure_wait[0])
    assert waits[0] == waits[1] == pytest.approx(1.0)  # one round, no task yet: 1 + 0.1 * 0
    assert times[1] - times[0] == pytest.approx(waits[1])
    for fidelity, applied in (("graph", False), ("ros", True)):
        pol = DynamicTaskAssignmentAuction()
        start(LINE5, [0], pol, fidelity=fidelity)
        assert pol._apply_waits is applied


# ---- delivery="tables": messages on the reference's timeline (baselines/auction_events.py) ----
def _timeline(timeout: float, delay: float = 0.5):
    """Robots at 0 and 4 on LINE5, delivery on the timeline; robot 0 stands at 0 with next
    vertex 2 and a table that makes 3 its first candidate."""
    pol = DynamicTaskAssignmentAuction(delivery="tables", timeout=timeout)
    start(LINE5, [0, 4], pol, message_delay=delay)
    pol.nxt[0] = 2
    pol.tables[0][3] = 20.0
    return pol, pol.timeline


def _run(tl, i, body):
    """Run ``body`` (a generator of the timeline) as robot i's thread, from t = 0."""
    out = []

    def thread():
        out.append((yield from body))
        yield ARRIVAL

    tl.threads[i] = thread()
    tl._step(i, None)
    return out


@pytest.mark.parametrize("timeout, taken, rounds", [(3.0, 1, 2), (0.4, 3, 1)])
def test_a_bid_after_the_round_end_is_not_counted(timeout, taken, rounds):
    """Robot 0's auction from cv = 2: candidate 3 (U = 20 - 10), own bid 12 * 1; its REQUEST is
    published at d = 0.5; robot 1 bids 4 * 1 < 12 there and replies, published at 2d = 1.0.
    With W = min(3, 1 + 0) = 1 the round ends at 1.5: the bid counts, 3 is lost (not greedy:
    20 < mean 10 + 2 std 6.32), the next candidate 1 (bid 4 vs robot 1's 8 * 2) is won at
    1.5 + 0.5 + 1 = 3.0.  With timeout 0.4 the round ends at 0.9, before the bid: 3 is taken;
    the late bid is still recorded by robot 0 when it arrives, at 1.0."""
    pol, tl = _timeline(timeout)
    out = _run(tl, 0, tl._auction(0, 2))
    tl.run_until(0.95)
    assert out == ([3] if timeout < 0.5 else [])
    assert pol.owner[0][3] == 0
    tl.run_until(10.0)
    assert out == [taken] and pol.auction_rounds == rounds
    assert pol.owner[0][3] == 1 and pol.value[0][3] == 4.0  # robot 1's bid, recorded at 1.0
    assert pol.messages == {"table": 0, "request": rounds, "bid": 1}


def test_a_delayed_table_is_merged_at_its_arrival():
    """Robot 0's TABLE is filled when it is sent (t = 0) and reaches robot 1 at d = 0.5: until
    then robot 1's table is its own (10 everywhere); at 0.5 it ages to 10.5 and takes the
    minimum with the message, whatever robot 0's table became in between."""
    pol, tl = _timeline(3.0)
    pol.tables[0][:] = [0.0, 1.0, 2.0, 3.0, 4.0]
    _run(tl, 0, tl._send_table(0))
    pol.tables[0][:] = 100.0  # changed after the message was filled
    tl.run_until(0.49)
    assert pol.tables[1].tolist() == [10.0] * 5 and pol.messages["table"] == 0
    tl.run_until(0.5)
    assert pol.tables[1].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0] and pol._stamp[1] == 0.5
    tl.run_until(5.0)
    assert pol.age(1, 5.0).tolist() == [4.5, 5.5, 6.5, 7.5, 8.5]


def test_delivery_follows_the_fidelity():
    """The timeline is on under "ros" (the switch of GBS/SEBS/CBLS/DTAG), off under "graph";
    the usual decision's goal is the next-next vertex, sent after its TABLE (departure wait
    0 besides that message), and a decision that needs a fresh auction is forced."""
    for fidelity, on in (("graph", False), ("ros", True)):
        pol = DynamicTaskAssignmentAuction()
        start(LINE5, [0], pol, fidelity=fidelity)
        assert (pol.timeline is not None) is on
    with pytest.raises(ValueError, match="delivery"):
        start(LINE5, [0], DynamicTaskAssignmentAuction(delivery="instant"))
    env = patrol_env.make(
        patrolling_sim_map("cumberland"),
        n_robots=8,
        action_mode="any",
        duration=300.0,
        fidelity="ros",
    )
    pol = DynamicTaskAssignmentAuction()
    s = patrol_env.rollout(env, pol, seed=0)
    tl = pol.timeline
    assert 8 <= tl.forced_decisions < s["decisions"] / 4
    assert 0 < tl.forced_rounds < pol.auction_rounds


def _dtap_first(seed: int, **cfg):
    """DTAP's t = 0 act on the line 0-1-2-3 (10 m edges), robots at 0 and 2, start jitter on;
    the auctions (global) or forced threads (tables) recorded with the policy's clock."""
    env = patrol_env.make(
        line_graph([10.0] * 3),
        n_robots=2,
        start_vertices=(0, 2),
        action_mode="any",
        start_jitter=1.0,
        **cfg,
    )
    obs, infos = env.reset(seed=seed)
    pol = DynamicTaskAssignmentAuction()
    pol.reset(env, seed=seed)
    calls = []
    if pol.timeline is None:
        auction = pol.auction
        pol.auction = lambda i, cv: calls.append((i, round(pol._now(), 4))) or auction(i, cv)
    else:
        force = pol.timeline._force
        pol.timeline._force = lambda i, *a: (
            calls.append((i, round(pol.timeline.now, 4))) or force(i, *a)
        )
    pol.act(obs, infos)
    return env.unwrapped.view.start_wait, pol, calls


def test_dtap_first_decisions_at_the_start_jitter_times():
    """Seed 0: start waits (0.6370, 0.2698): robot 1's two first auctions (next, next-next)
    run at 0.2698, then robot 0's at 0.6370 (its table aged to then from the simulator's
    start).  With the reference agent's loop
    (tables), the forced first threads run in the same order at the same times, and the
    departure wait is the first auction's rounds alone (the simulator adds the jitter)."""
    waits, pol, calls = _dtap_first(0)
    assert [round(w, 4) for w in waits] == [0.6370, 0.2698]
    assert calls == [(1, 0.2698), (1, 0.2698), (0, 0.6370), (0, 0.6370)]
    waits, pol, calls = _dtap_first(0, interference_mode="ros", message_channel="agent_loop")
    assert pol.delivery_used == "tables"
    assert calls == [(1, 0.2698), (0, 0.6370)]
    for i in (0, 1):
        assert pol.departure_wait[i] == pytest.approx(pol.last_wait[i])
        assert pol.last_wait[i] > 0.0


def test_dtap_first_at_jitter_off_decides_all_at_zero_in_id_order():
    env = patrol_env.make(
        line_graph([10.0] * 3),
        n_robots=2,
        start_vertices=(0, 2),
        action_mode="any",
        start_jitter=1.0,
    )
    obs, infos = env.reset(seed=0)
    pol = DynamicTaskAssignmentAuction(first_at_jitter=False)
    pol.reset(env, seed=0)
    calls = []
    auction = pol.auction
    pol.auction = lambda i, cv: calls.append((i, pol._now())) or auction(i, cv)
    pol.act(obs, infos)
    assert calls == [(0, 0.0), (0, 0.0), (1, 0.0), (1, 0.0)]
