"""Belief-aware policies (baselines/perceptive.py): hand-computed decisions, the reductions to
HPCC, and latent-inhibition probabilities by seeded counts."""

from __future__ import annotations

import numpy as np
import pytest

import baselines
import patrol_env
from tests.helpers import star_graph


def star_env(n_robots: int = 1, **kw):
    """Centre 0, leaves 1, 2, 3 at 1, 2, 3 m; every robot at the centre; anomaly at leaf 3."""
    return patrol_env.make(
        star_graph([1.0, 2.0, 3.0]),
        n_robots=n_robots,
        start_vertices=(0,) * n_robots,
        anomalies=(3,),
        duration=60.0,
        interference_mode="none",
        **kw,
    )


def bound(name: str, beliefs: list[list[int]], n_robots: int = 1, **params):
    """A policy reset on the star env at t = 0 with the given own-belief rows of the robots."""
    env = star_env(n_robots)
    env.reset(seed=0)
    pol = baselines.make(name, **params)
    pol.reset(env, seed=0)
    env.unwrapped.sim.beliefs[:] = np.array(beliefs, dtype=np.int8)
    return env, pol


# ---- hand-computed decisions ---------------------------------------------------------------
# At t = 0 every idleness is 0, so HPCC's score is the distance term (Dmax - D) / Dmax with
# D = 1, 2, 3 for leaves 1, 2, 3 (Dmax = 3): 2/3, 1/3, 0.  HPCC goes to leaf 1.


def test_hpcc_reference_decision():
    _, pol = bound("HPCC", [[-1, -1, 0, 1]])
    assert pol.decide(0) == 1


@pytest.mark.parametrize("w, want", [(1.0, 2), (0.25, 1), (0.4, 2)])
def test_perception_term_hand_computed(w, want):
    """Leaf 1 free (2/3), leaf 2 uncertain (1/3 + w), leaf 3 positive but never read by the
    robot itself (0 + w): w = 1 -> leaf 2 (4/3 > 1 > 2/3); w = 0.25 -> leaf 1 (2/3 > 0.583);
    w = 0.4 -> leaf 2 (0.733 > 2/3)."""
    _, pol = bound("PHPCC", [[-1, -1, 0, 1]], weight=w)
    assert pol.decide(0) == want
    assert pol.perception_term(0).tolist() == [0.0, 0.0, 1.0, 1.0]


def test_confirmed_positive_has_no_perception_pull():
    """A positive belief the robot's own reading showed (it stood there with belief 1) no
    longer adds the term: leaf 3 scores 0 + 0, leaf 2 still 1/3 + w."""
    env, pol = bound("PHPCC", [[-1, -1, -1, 1]], weight=2.0)
    pol._seen[0, 3] = 1  # as recorded by a decision at leaf 3
    assert pol.perception_term(0).tolist() == [0.0, 0.0, 0.0, 0.0]
    assert pol.decide(0) == 1
    pol._seen[0, 3] = -1  # its own latest reading there was negative
    assert pol.perception_term(0).tolist() == [0.0, 0.0, 0.0, 1.0]
    assert pol.decide(0) == 3  # 0 + 2 > 2/3


def test_decide_records_the_own_reading_at_the_current_vertex():
    env, pol = bound("PHPCC", [[1, -1, 0, 0]])
    pol.decide(0)
    assert pol._seen[0, 0] == 1 and pol._seen[0, 1] == 2


def test_full_latent_inhibition_skips_anomaly_free_vertices():
    """li = 1: leaves 1 and 2 (free) are never candidates: the goal is leaf 3 (uncertain)."""
    _, pol = bound("LIH", [[-1, -1, -1, 0]], li=1.0)
    assert pol.decide(0) == 3
    assert pol.drawn == [0]  # li = 1 needs no draw


def test_latent_inhibition_falls_back_when_everything_is_free():
    """li = 1 and every other vertex free: no candidate left, so plain HPCC (leaf 1)."""
    _, pol = bound("LIH", [[-1, -1, -1, -1]], li=1.0)
    assert pol.decide(0) == 1


def test_team_li_heterogeneous():
    assert baselines.make("LIM").team_li(4) == [0.1, 0.9, 0.9, 0.9]
    assert baselines.make("LIH", li=[0.0, 0.5, 1.0]).team_li(3) == [0.0, 0.5, 1.0]
    with pytest.raises(ValueError, match="3 entries for a team of 2"):
        baselines.make("LIH", li=[0.0, 0.5, 1.0]).team_li(2)
    with pytest.raises(ValueError, match="li=1.5"):
        baselines.make("LIH", li=1.5)
    with pytest.raises(ValueError, match="weight"):
        baselines.make("PHPCC", weight=-1.0)


# ---- latent inhibition probabilities by seeded counts ----------------------------------------


@pytest.mark.parametrize("li", [0.1, 0.5, 0.9])
def test_li_candidate_probability(li):
    """Leaf 1 (free, nearest) is the goal exactly when its draw keeps it (probability 1 - li);
    otherwise leaf 2 (uncertain).  4000 seeded decisions fall within 4 sigma of 4000 (1 - li)."""
    _, pol = bound("LIH", [[-1, -1, 0, 0]], li=li)
    n = 4000
    hits = sum(pol.decide(0) == 1 for _ in range(n))
    mean, sd = n * (1 - li), (n * li * (1 - li)) ** 0.5
    assert abs(hits - mean) <= 4 * sd, (hits, mean)
    assert pol.drawn == [n]  # one draw per free vertex per decision (leaf 1 only)


def test_li_per_robot_probabilities():
    """LIM: robot 0 (li = 0.1) keeps a free vertex ~90 % of the time, robot 1 (li = 0.9) ~10 %."""
    _, pol = bound("LIM", [[-1, -1, 0, 0], [-1, -1, 0, 0]], n_robots=2)
    n = 3000
    kept = [sum(bool(pol.candidates(i, 0)[1]) for _ in range(n)) for i in (0, 1)]
    for k, li in zip(kept, (0.1, 0.9)):
        assert abs(k - n * (1 - li)) <= 4 * (n * li * (1 - li)) ** 0.5, kept


# ---- reductions to HPCC ----------------------------------------------------------------------


def trajectory(alg: str, seed: int = 3, **params):
    pol = baselines.make(alg, **params)
    env = patrol_env.make(
        "office",
        n_robots=6,
        noise=0.1,
        duration=1200.0,
        record_trajectories=True,
        action_mode=pol.action_mode,
    )
    s = patrol_env.rollout(env, pol, seed=seed)
    s.pop("wall_time")
    s.pop("algorithm")
    return list(env.unwrapped.sim.route_log), s


def test_weight_zero_is_hpcc_exactly():
    """PHPCC with weight 0 makes HPCC's decisions: identical trajectories and summaries."""
    assert trajectory("PHPCC", weight=0.0) == trajectory("HPCC")


def test_li_zero_is_hpcc_exactly():
    """Every LI variant with li = 0 (and no low-LI robot) is HPCC exactly."""
    ref = trajectory("HPCC", seed=1)
    assert trajectory("LIH", seed=1, li=0.0) == ref
    assert trajectory("LIM", seed=1, li=0.0, low_li=0.0) == ref


def test_perception_and_inhibition_change_trajectories():
    """The reductions above are not vacuous: the default PHPCC and LIH move differently."""
    ref = trajectory("HPCC")[0]
    assert trajectory("PHPCC")[0] != ref
    assert trajectory("LIH")[0] != ref


# ---- fingerprints (as tests/test_fingerprints.py for the classic ten) --------------------------
# (avg_idleness, exchanges, interference, f_score, decisions, algebraic connectivity) of one
# office episode (8 robots, 3600 s, noise 0.1, seed 3).  Re-pin only for an intended change.
FINGERPRINTS = {
    "PHPCC": (70.361198472, 772, 595, 0.998430141, 3088, 166.682496),
    "LIH": (72.735041306, 605, 433, 0.984763432, 3193, 144.591581),
    "LIL": (57.695753224, 583, 444, 0.999216915, 3063, 126.174194),
    "LIM": (71.431275543, 630, 457, 0.986475736, 3161, 142.127623),
}


def test_every_perceptive_policy_is_pinned():
    assert set(FINGERPRINTS) == set(baselines.PERCEPTIVE)


@pytest.mark.parametrize("alg", list(baselines.PERCEPTIVE))
def test_perceptive_fingerprint(alg):
    pol = baselines.make(alg)
    env = patrol_env.make("office", n_robots=8, noise=0.1, action_mode=pol.action_mode)
    s = patrol_env.rollout(env, pol, seed=3)
    got = (
        s["avg_idleness"],
        s["exchanges"],
        s["interference"],
        s["f_score"],
        s["decisions"],
        s["algebraic_connectivity"],
    )
    want = FINGERPRINTS[alg]
    assert got[1:3] == want[1:3] and got[4] == want[4], (alg, got)
    assert got[0] == pytest.approx(want[0], abs=1e-8)
    assert got[3] == pytest.approx(want[3], abs=1e-8)
    assert got[5] == pytest.approx(want[5], abs=1e-5)
