"""The paired comparison the learned-vs-classic tables use (``patrol_env.intervals``)."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from patrol_env.intervals import paired_verdict


def test_known_answer_by_hand():
    # differences -1, -2, -3: mean -2, sample sd 1, t(0.975, 2) = 4.302653, hw = 4.302653/sqrt(3)
    mu, hw, n, v = paired_verdict([9, 8, 7], [10, 10, 10])
    assert n == 3 and mu == pytest.approx(-2.0)
    assert hw == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)
    assert v == "level"  # 2.484 > 2
    mu, hw, n, v = paired_verdict([7, 7.1, 6.9, 7, 7], [10, 10, 10, 10, 10])
    assert v == "ahead"  # lower is better and the whole interval is below 0
    assert paired_verdict([7, 7.1, 6.9, 7, 7], [10] * 5, lower_is_better=False)[3] == "behind"


def test_one_pair_has_no_interval_and_no_verdict():
    mu, hw, n, v = paired_verdict([1.0], [2.0])
    assert (mu, hw, n, v) == (-1.0, None, 1, "n/a")
    assert paired_verdict([], [])[3] == "n/a"


def test_pairs_with_a_missing_side_are_left_out():
    mu, hw, n, v = paired_verdict([1.0, None, float("nan"), 3.0], [2.0, 5.0, 1.0, 4.0])
    assert n == 2 and mu == pytest.approx(-1.0) and hw == pytest.approx(0.0)


@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), min_size=2, max_size=30))
def test_swapping_the_sides_flips_the_verdict(pairs):
    a = [x for x, _ in pairs]
    b = [y for _, y in pairs]
    mu, hw, n, v = paired_verdict(a, b)
    mu2, hw2, n2, v2 = paired_verdict(b, a)
    assert n == n2 == len(pairs)
    assert mu2 == pytest.approx(-mu, abs=1e-9) and hw2 == pytest.approx(hw, abs=1e-9)
    flip = {"ahead": "behind", "behind": "ahead", "level": "level"}
    if abs(abs(mu) - hw) > 1e-9:  # away from the boundary, where rounding may decide
        assert v2 == flip[v]
