"""Abandoned legs as the reference handles them (docs/baselines.md, "Abandoned legs as the
reference handles them"): ``PatrolAgent::onGoalNotComplete`` per algorithm, on hand-set views
with known answers, and on cumberland under the ros preset."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import baselines
import patrol_env
from tests.helpers import line_graph, star_graph


class AbandonView:
    """A hand-set coordination view for one robot: its vertex, the time, its own visits, and
    whether it decides after an abandoned leg; ``world`` models the reference agent's loop."""

    def __init__(self, g, start: int, channel: str = "agent_loop"):
        self.graph, self.n_robots, self.n_vertices = g, 1, g.n_vertices
        self.vertex, self.start_vertex = [start], (start,)
        self.time = 0.0
        self.last_visit_by = np.zeros((1, g.n_vertices))
        self.abandoned = False
        self.world = patrol_env.PatrolConfig(message_channel=channel, message_delay=0.2).world

    def leg_abandoned(self, i: int) -> bool:
        return self.abandoned

    def reach(self, v: int, t: float) -> None:
        """The robot reaches v at t (a visit); its next decision follows a goal reached."""
        self.vertex[0], self.time, self.abandoned = v, t, False
        self.last_visit_by[0, v] = t

    def abandon(self, t: float) -> None:
        """The robot abandons its leg at t: it decides again from the vertex it left."""
        self.time, self.abandoned = t, True


def bind(policy, view, seed=0):
    env = SimpleNamespace(view=view, config=patrol_env.PatrolConfig(action_mode="any"))
    env.unwrapped = env
    policy.reset(env, seed=seed)
    return policy


def step(policy) -> int:
    """One decision of robot 0 through ``act`` (the base class applies the abandon rule)."""
    infos = {"robot_0": {"decision": True, "goal": policy.view.vertex[0]}}
    return policy.act({}, infos)["robot_0"]


# -- HPCC: the goal numbered by the new path's length ------------------------------------------
def hpcc_on_a_line(rule: str):
    """Line 0-1-...-9 (10 m edges); at t = 1000 the robot at 0 (start vertex) has visited every
    vertex at 999 but vertex 9 (never) and 0 (1000): HPCC's scores (Dmax = 90 m, Imax = 1000)
    give vertex 9 (score 1 against 0.890 for vertex 1), path 0, 1, ..., 9."""
    g = line_graph([10.0] * 9)
    view = AbandonView(g, 0)
    view.time = 1000.0
    view.last_visit_by[0] = 999.0
    view.last_visit_by[0, 9] = 0.0
    view.last_visit_by[0, 0] = 1000.0
    pol = bind(baselines.make("HPCC", abandon=rule), view)
    assert step(pol) == 1
    view.reach(1, 1010.0)
    assert step(pol) == 2
    view.reach(2, 1020.0)
    assert step(pol) == 3
    view.abandon(1025.0)
    return pol, view


def test_hpcc_abandon_goes_to_the_vertex_numbered_by_the_path_length():
    """Abandoning 2 -> 3: from vertex 2 with the table of t = 1020 (I = 20, 10, 0, 21 x 6,
    1020) vertex 9 scores 1 against 0.878 for vertex 3, so the new path is 2, 3, ..., 9: 8
    entries.  The reference sends the robot to vertex 8 (not a neighbour of 2) and leaves the
    array 2 3 4 5 6 7 8 9 | 8 9 (the old path's last two entries), length 10, index 3: at 8 it
    takes entry 4 (vertex 6), then 7, 8, 9, 8, 9 and re-plans."""
    pol, view = hpcc_on_a_line("reference")
    assert step(pol) == 8
    assert pol.length_goals == 1
    goals = []
    for v, t in ((8, 1090.0), (6, 1110.0), (7, 1120.0), (8, 1130.0), (9, 1140.0), (8, 1150.0)):
        view.reach(v, t)
        goals.append(step(pol))
    assert goals == [6, 7, 8, 9, 8, 9]
    plans = pol.plans[0]
    view.reach(9, 1160.0)
    step(pol)
    assert pol.plans[0] == plans + 1  # the array is used up: a new path


def test_hpcc_abandon_decide_replans_from_the_vertex_left():
    """The ordinary rule re-plans from vertex 2: the same path 2, ..., 9, so it heads for 3."""
    pol, view = hpcc_on_a_line("decide")
    assert step(pol) == 3
    assert pol.length_goals == 0


def test_hpcc_abandon_follows_the_config():
    """abandon=None: the reference rule under the reference agent's loop, else decide."""
    for channel, rule in (("agent_loop", True), ("global", False)):
        view = AbandonView(line_graph([10.0] * 3), 0, channel)
        assert bind(baselines.make("HPCC"), view).reference_abandon is rule


# -- CR: the same goal again, then random neighbours ---------------------------------------------
def cr_at_the_centre(rule: str, seed: int = 0):
    """Star with leaves 1, 2, 3; at t = 100 own visits 1 at 70, 2 at 0, 3 at 30: CR heads for
    leaf 2 (idleness 100), then abandons that leg at t = 110."""
    view = AbandonView(star_graph([10.0, 10.0, 10.0]), 0)
    view.time = 100.0
    view.last_visit_by[0, [0, 1, 2, 3]] = [100.0, 70.0, 0.0, 30.0]
    pol = bind(baselines.make("CR", abandon=rule), view, seed=seed)
    assert step(pol) == 2
    view.abandon(110.0)
    return pol


def test_cr_abandon_draws_another_neighbour():
    """The recomputed choice is leaf 2 again (the same table), so the reference draws random
    neighbours of the centre until one is not 2 (at most 10 draws)."""
    for seed in range(5):
        pol = cr_at_the_centre("reference", seed)
        assert step(pol) in (1, 3)
        assert pol.abandon_redraws == 1


def test_cr_abandon_decide_resends_the_same_goal():
    pol = cr_at_the_centre("decide")
    assert step(pol) == 2
    assert pol.abandon_redraws == 0


def test_cr_abandon_at_a_leaf_resends_the_goal():
    """At a leaf the only neighbour is the abandoned goal: ten draws give it again, and the
    reference resends it."""
    view = AbandonView(star_graph([10.0, 10.0]), 1)
    pol = bind(baselines.make("CR"), view)
    assert step(pol) == 0
    view.abandon(5.0)
    assert step(pol) == 0
    assert pol.abandon_redraws == 0


def test_hcr_abandon_draws_the_other_neighbour():
    """At the centre of a star with arms 10, 20 m and own visits of both leaves at 0 (t = 10):
    scores (20-10)/20 + 1 = 1.5 (leaf 1) and 0 + 1 = 1 (leaf 2): leaf 1.  After the abandon
    the recomputed choice is leaf 1 again, and the draws give leaf 2 (the only other
    neighbour)."""
    view = AbandonView(star_graph([10.0, 20.0]), 0)
    view.time = 10.0
    view.last_visit_by[0, 0] = 10.0
    pol = bind(baselines.make("HCR"), view)
    assert step(pol) == 1
    view.abandon(500.0)
    assert step(pol) == 2


# -- CGG: the entry after the abandoned goal -----------------------------------------------------
def cgg_on_a_star():
    view = AbandonView(star_graph([10.0, 12.0, 14.0]), 1)
    pol = bind(baselines.make("CGG"), view)
    return pol, view


def test_cgg_abandon_skips_to_the_entry_after_the_goal():
    """The shared route on the star is an out-and-back over the centre 0; the robot at leaf 1
    heads for 0, abandons, and is sent to the entry after 0, another leaf (not a neighbour of
    leaf 1)."""
    pol, view = cgg_on_a_star()
    cyc = pol._cycle
    p = pol._ptr[0]
    assert cyc[p] == 1
    assert step(pol) == cyc[(p + 1) % len(cyc)] == 0
    view.abandon(3.0)
    want = cyc[(p + 2) % len(cyc)]
    assert want not in (0, 1)
    assert step(pol) == want
    view.reach(want, 30.0)
    assert step(pol) == cyc[(p + 3) % len(cyc)]


def test_cgg_abandon_into_a_leaf_skips_the_vertex_left():
    """At the centre heading for a leaf, the entry after the leaf is the centre, where the
    robot's leg began (a goal must be another vertex): the entry after that one."""
    pol, view = cgg_on_a_star()
    step(pol)
    view.reach(0, 12.0)
    p = pol._ptr[0]
    leaf = step(pol)
    cyc = pol._cycle
    assert leaf == cyc[(p + 1) % len(cyc)] != 0 and cyc[(p + 2) % len(cyc)] == 0
    view.abandon(14.0)
    assert step(pol) == cyc[(p + 3) % len(cyc)]
    assert pol.skipped == 1


def test_abandon_parameter_is_checked():
    with pytest.raises(baselines.base.ParameterError, match="abandon"):
        baselines.make("CR", abandon="retry")


# -- on cumberland, ros, every interference abandons ------------------------------------------
@pytest.mark.parametrize("alg", ["RAND", "CR", "HCR", "HPCC", "CGG", "GBS", "SEBS", "CBLS"])
def test_abandoned_goal_is_not_taken_again_on_cumberland(alg):
    """With no resend every interference abandons a leg; under the reference rule a robot that
    abandoned a leg heads for another goal unless the vertex it left has only that neighbour
    (or ten draws gave it again), and every goal is valid."""
    pol = baselines.make(alg)
    env = patrol_env.make(
        "cumberland",
        n_robots=8,
        fidelity="ros",
        interference_resend_limit=0,
        action_mode=pol.action_mode,
        duration=600.0,
    )
    obs, infos = env.reset(seed=1)
    pol.reset(env, seed=1)
    view = env.unwrapped.view
    g = view.graph
    seen = 0
    while env.agents:
        last = list(pol.last_goal)
        actions = pol.act(obs, infos)
        for i in view.deciding:
            goal = actions[f"robot_{i}"]
            assert 0 <= goal < g.n_vertices and goal != view.vertex[i]
            if view.leg_abandoned(i) and last[i] >= 0:
                seen += 1
                if alg not in ("HPCC", "CGG"):
                    assert goal in g.neighbors[view.vertex[i]]
                assert goal != last[i] or len(g.neighbors[view.vertex[i]]) == 1
        obs, _, _, _, infos = env.step(actions)
    assert 0 < seen <= env.unwrapped.summary()["legs_abandoned"]


@pytest.mark.parametrize("alg", ["HPCC", "CGG"])
def test_default_rule_on_a_neighbours_env_decides_again_with_a_warning(alg):
    """The first try - a reference-preset env built with the default action mode and a policy
    left at its defaults - runs (the rule falls back to a new decision, and says so); asking
    for the reference rule there is a clear error; the fallback is the "decide" episode."""
    env = patrol_env.make("office", n_robots=4, fidelity="ros", duration=300.0)
    with pytest.warns(UserWarning, match="abandon='decide'"):
        fallback = patrol_env.rollout(env, baselines.make(alg), seed=1)
    decided = patrol_env.rollout(env, baselines.make(alg, abandon="decide"), seed=1)
    assert fallback["avg_idleness"] == decided["avg_idleness"]
    with pytest.raises(ValueError, match="action_mode='any'"):
        patrol_env.rollout(env, baselines.make(alg, abandon="reference"), seed=1)
