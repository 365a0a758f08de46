"""Summary fingerprints of all ten baselines: a refactor or speed-up must not move a trajectory.

Each entry is (avg_idleness, exchanges, interference, f_score, decisions, algebraic
connectivity) of one episode on the built-in office map (8 robots, 3600 s, noise 0.1, seed 3).
Re-pin these only when a change of the model is intended, and name the mechanism in the commit.
"""

from __future__ import annotations

import pytest

import baselines
import patrol_env

FINGERPRINTS = {
    "RAND": (64.909663365, 411, 344, 0.996845426, 2766, 69.568965),
    "CR": (59.387224864, 479, 336, 0.971659919, 2993, 94.507389),
    "HCR": (60.96614406, 539, 411, 0.958162428, 3041, 91.222218),
    "HPCC": (58.492265405, 562, 416, 0.974817222, 3003, 127.526985),
    "CGG": (59.267810341, 230, 123, 0.989524577, 2854, 1.112921),
    "GBS": (58.417682463, 885, 1009, 1.0, 2910, 204.957531),
    "SEBS": (56.715113307, 153, 1, 0.996845426, 2857, 21.808052),
    "CBLS": (55.651601479, 123, 13, 0.994440032, 2651, 10.781542),
    "DTAG": (91.446240662, 180, 78, 0.946843854, 1767, 6.666336),
    "DTAP": (72.075208568, 168, 37, 0.975767367, 2179, 5.392176),
}


def test_every_algorithm_is_pinned():
    """The fingerprint table covers the registry exactly."""
    assert set(FINGERPRINTS) == set(baselines.ALGORITHMS)


@pytest.mark.parametrize("alg", list(baselines.ALGORITHMS))
def test_summary_fingerprint(alg):
    """The algorithm's office episode gives exactly the pinned summary figures."""
    pol = baselines.make(alg)
    env = patrol_env.make("office", n_robots=8, noise=0.1, action_mode=pol.action_mode)
    s = patrol_env.rollout(env, pol, seed=3)
    got = (s["avg_idleness"], s["exchanges"], s["interference"], s["f_score"], s["decisions"],
           s["algebraic_connectivity"])
    want = FINGERPRINTS[alg]
    assert got[1:3] == want[1:3] and got[4] == want[4], (alg, got)
    assert got[0] == pytest.approx(want[0], abs=1e-8)
    assert got[3] == pytest.approx(want[3], abs=1e-8)
    assert got[5] == pytest.approx(want[5], abs=1e-5)
