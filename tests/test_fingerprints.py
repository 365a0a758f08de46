"""Summary fingerprints of all ten baselines: a refactor or speed-up must not move a trajectory.

Each entry is (avg_idleness, exchanges, interference, f_score, decisions, algebraic
connectivity) of one episode on the built-in office map (8 robots, 3600 s, noise 0.1, seed 3),
under the "graph", "ros" and "fork" fidelity presets.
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
    "CGG": (58.224644418, 233, 121, 0.982229402, 2905, 1.118825),  # the reference's route
    "GBS": (58.622335692, 811, 928, 0.986518636, 2899, 168.931362),
    "SEBS": (56.740570886, 146, 0, 0.98481215, 2863, 24.693055),
    "CBLS": (55.078559362, 149, 9, 0.986475736, 2647, 15.919645),
    "DTAG": (91.555691516, 190, 64, 0.989657916, 1771, 6.010686),
    "DTAP": (69.472424627, 176, 49, 0.970873786, 2212, 4.641216),
}
#: the same episodes under ``fidelity="ros"`` (docs/model.md, Fidelity; a blocked robot's
#: resume is not postponed by a later pair search)
FINGERPRINTS_ROS = {
    "RAND": (71.977742214, 369, 308, 0.996059890, 2561, 57.420449),
    "CR": (64.769012308, 450, 316, 0.975060338, 2728, 82.652527),
    "HCR": (66.769830502, 451, 314, 0.960526316, 2773, 101.236243),
    "HPCC": (63.888592189, 507, 364, 0.973408541, 2704, 102.467309),
    "CGG": (63.731549952, 145, 75, 0.991178829, 2650, 1.117276),  # the reference's route
    "GBS": (66.561622164, 391, 395, 0.998430141, 2561, 88.165992),
    "SEBS": (61.602123176, 101, 12, 0.994440032, 2646, 14.748654),
    "CBLS": (58.577271305, 107, 8, 0.990384615, 2485, 12.840758),
    "DTAG": (97.123539070, 161, 83, 0.970684039, 1685, 3.508493),  # with the mid-travel re-target
    "DTAP": (73.088775809, 99, 17, 0.976092333, 2116, 2.300999),
}

#: the same episodes under ``fidelity="fork"`` (docs/model.md, The fork preset;
#: what differs from the ros table):
#: the ros motion and messaging (all ten keep their ros idleness, interference, decisions), many more exchanges (4 m / 5 s, every contact counted by both robots),
#: lower F-scores (a reading overwrites the belief, the other robot's value wins an exchange)
FINGERPRINTS_FORK = {
    "RAND": (71.977742214, 1928, 308, 0.931552588, 2561, 276.480140),
    "CR": (64.769012308, 1928, 316, 0.943894389, 2728, 346.667612),
    "HCR": (66.769830502, 1954, 314, 0.940397351, 2773, 398.151462),
    "HPCC": (63.888592189, 2274, 364, 0.922558923, 2704, 380.191616),
    "CGG": (63.731549952, 486, 75, 0.917089679, 2650, 0.000000),  # the reference's route
    "GBS": (66.561622164, 2460, 395, 0.950819672, 2561, 533.996157),
    "SEBS": (61.602123176, 76, 12, 0.935108153, 2646, 3.327497),
    "CBLS": (58.577271305, 70, 8, 0.858895706, 2485, 0.000000),
    "DTAG": (97.123539070, 426, 83, 0.968801314, 1685, 4.347429),  # with the mid-travel re-target
    "DTAP": (73.088775809, 122, 17, 0.915921288, 2116, 6.517958),
}
TABLES = {"graph": FINGERPRINTS, "ros": FINGERPRINTS_ROS, "fork": FINGERPRINTS_FORK}


def test_every_algorithm_is_pinned():
    """The fingerprint tables cover the ten classic algorithms exactly (the belief-aware ones
    are pinned in tests/test_perceptive.py)."""
    assert all(set(t) == set(baselines.CLASSIC) for t in TABLES.values())


@pytest.mark.parametrize("fidelity", list(TABLES))
@pytest.mark.parametrize("alg", list(baselines.CLASSIC))
def test_summary_fingerprint(alg, fidelity):
    """The algorithm's office episode gives exactly the pinned summary figures."""
    pol = baselines.make(alg)
    env = patrol_env.make(
        "office", n_robots=8, noise=0.1, action_mode=pol.action_mode, fidelity=fidelity
    )
    s = patrol_env.rollout(env, pol, seed=3)
    got = (
        s["avg_idleness"],
        s["exchanges"],
        s["interference"],
        s["f_score"],
        s["decisions"],
        s["algebraic_connectivity"],
    )
    want = TABLES[fidelity][alg]
    assert got[1:3] == want[1:3] and got[4] == want[4], (alg, got)
    assert got[0] == pytest.approx(want[0], abs=1e-8)
    assert got[3] == pytest.approx(want[3], abs=1e-8)
    assert got[5] == pytest.approx(want[5], abs=1e-5)
