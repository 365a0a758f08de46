"""Ternary beliefs, fusion and the noisy sensor (docs/model.md, Perception)."""

from __future__ import annotations

import itertools

import numpy as np

from patrol_env.sim.perception import (
    Sensor,
    code_to_value,
    effective_flip,
    fuse,
    fuse_vectors,
    value_to_code,
)

# the fusion of docs/model.md, Perception, in belief values: equal stay; 1/2 with x gives x; 0 with 1 gives 1/2.
TABLE = {
    (0.0, 0.0): 0.0,
    (0.0, 0.5): 0.0,
    (0.0, 1.0): 0.5,
    (0.5, 0.0): 0.0,
    (0.5, 0.5): 0.5,
    (0.5, 1.0): 1.0,
    (1.0, 0.0): 0.5,
    (1.0, 0.5): 1.0,
    (1.0, 1.0): 1.0,
}


def test_fusion_table_exhaustive():
    """Every pair of belief values fuses as docs/model.md, Perception, says."""
    for (x, y), want in TABLE.items():
        cx, cy = (int(c) for c in value_to_code(np.array([x, y])))
        assert code_to_value(np.array([fuse(cx, cy)]))[0] == want, (x, y)


def test_fusion_commutative_and_vectorised():
    """Scalar fusion is commutative and the vector form agrees with it element-wise."""
    codes = [-1, 0, 1]
    for x, y in itertools.product(codes, codes):
        assert fuse(x, y) == fuse(y, x)
    a = np.array([c for c, _ in itertools.product(codes, codes)], dtype=np.int8)
    b = np.array([c for _, c in itertools.product(codes, codes)], dtype=np.int8)
    out = fuse_vectors(a, b)
    assert out.dtype == np.int8
    assert out.tolist() == [fuse(int(x), int(y)) for x, y in zip(a, b)]


def test_conflicting_measurement_makes_uncertain_then_next_decides():
    """A belief 1 measured 0 becomes 1/2, and the next reading decides it."""
    b = fuse(0, 1)  # first reading 1 -> belief 1
    b = fuse(b, -1)  # conflicting reading 0 -> 1/2
    assert b == 0
    assert fuse(b, -1) == -1


def test_effective_flip():
    """Two independent flips combine to p_w + p_r - 2 p_w p_r."""
    assert abs(effective_flip(0.1, 0.2) - 0.26) < 1e-15
    assert effective_flip(0.0, 0.3) == 0.3


def test_sensor_flip_rate_and_seed():
    """The sensor flips at the configured rate and its stream is a function of the seed."""
    s1 = Sensor([0.2], np.random.default_rng(5))
    s2 = Sensor([0.2], np.random.default_rng(5))
    r1 = [s1.read(0, 1) for _ in range(5000)]
    r2 = [s2.read(0, 1) for _ in range(5000)]
    assert r1 == r2
    rate = 1 - np.mean(r1)
    assert 0.18 < rate < 0.22


def test_noiseless_sensor_is_exact():
    """With p = 0 every reading equals the ground truth."""
    s = Sensor([0.0, 0.0], np.random.default_rng(0))
    assert all(s.read(i % 2, i % 2) == i % 2 for i in range(100))
