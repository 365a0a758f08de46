"""Summary fingerprints of all ten baselines: a refactor or speed-up must not move a trajectory.

Each entry is (avg_idleness, exchanges, interference, f_score, decisions, algebraic
connectivity) of one episode on the built-in office map (8 robots, 3600 s, noise 0.1, seed 3),
under the "graph" and the "ros" fidelity presets.
Re-pin these only when a change of the model is intended, and name the mechanism in the commit.
"""

from __future__ import annotations

import pytest

import baselines
import patrol_env

FINGERPRINTS = {
    "RAND": (69.689470074, 475, 402, 0.998430141, 2825, 88.351432),
    "CR": (58.156702479, 445, 333, 0.975060338, 3058, 78.559899),
    "HCR": (60.390422265, 615, 431, 0.983186549, 3101, 96.790281),
    "HPCC": (55.915441184, 589, 470, 0.985691574, 3033, 109.465926),
    "CGG": (57.658329104, 240, 147, 0.99044586, 2917, 4.958117),
    "GBS": (58.622335692, 811, 928, 0.986518636, 2899, 168.931362),
    "SEBS": (56.740570886, 146, 0, 0.98481215, 2863, 24.693055),
    "CBLS": (54.909434711, 145, 8, 0.996047431, 2643, 16.620776),
    "DTAG": (91.555691516, 190, 64, 0.989657916, 1771, 6.010686),
    "DTAP": (71.473937145, 115, 6, 0.918347743, 2135, 1.432439),
}
#: the same episodes under ``fidelity="ros"``
FINGERPRINTS_ROS = {
    "RAND": (65.738988565, 461, 391, 0.984860558, 2595, 69.423572),
    "CR": (64.169099012, 485, 328, 0.996047431, 2783, 92.534528),
    "HCR": (65.021681328, 493, 306, 0.971287941, 2837, 92.865718),
    "HPCC": (61.442752219, 576, 411, 0.973493976, 2758, 132.711049),
    "CGG": (62.953654383, 173, 77, 0.991178829, 2676, 5.21644),
    "GBS": (64.14156776, 514, 614, 0.985645933, 2619, 99.260289),
    "SEBS": (61.593045804, 102, 6, 0.991262907, 2638, 13.370408),
    "CBLS": (58.420812122, 110, 14, 0.994440032, 2485, 8.338715),
    "DTAG": (96.189348165, 167, 92, 0.980645161, 1674, 3.483531),
    "DTAP": (75.878645184, 91, 9, 0.870864461, 1989, 0.442521),
}


def test_every_algorithm_is_pinned():
    """The fingerprint table covers the registry exactly."""
    assert set(FINGERPRINTS) == set(FINGERPRINTS_ROS) == set(baselines.ALGORITHMS)


@pytest.mark.parametrize("fidelity", ["graph", "ros"])
@pytest.mark.parametrize("alg", list(baselines.ALGORITHMS))
def test_summary_fingerprint(alg, fidelity):
    """The algorithm's office episode gives exactly the pinned summary figures."""
    pol = baselines.make(alg)
    env = patrol_env.make("office", n_robots=8, noise=0.1, action_mode=pol.action_mode,
                          fidelity=fidelity)
    s = patrol_env.rollout(env, pol, seed=3)
    got = (s["avg_idleness"], s["exchanges"], s["interference"], s["f_score"], s["decisions"],
           s["algebraic_connectivity"])
    want = (FINGERPRINTS if fidelity == "graph" else FINGERPRINTS_ROS)[alg]
    assert got[1:3] == want[1:3] and got[4] == want[4], (alg, got)
    assert got[0] == pytest.approx(want[0], abs=1e-8)
    assert got[3] == pytest.approx(want[3], abs=1e-8)
    assert got[5] == pytest.approx(want[5], abs=1e-5)
