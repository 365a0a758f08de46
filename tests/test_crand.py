"""Tests for baselines.crand: glibc's rand() after srand(), against the C library's own output.

The known answers are the first eight ``rand()`` values (and the 10 000th) that glibc 2.36
(Debian 12) printed for each seed, from a C program compiled here with gcc::

    srand(seed); for (i = 0; i < 8; i++) printf(" %d", rand());
"""

from __future__ import annotations

import pytest

from baselines.crand import GlibcRand

GLIBC_2_36 = {
    1000: [
        766020790,
        1182770779,
        1333893513,
        173226398,
        1071903604,
        1702255141,
        2121871803,
        2124051570,
    ],
    1: [
        1804289383,
        846930886,
        1681692777,
        1714636915,
        1957747793,
        424238335,
        719885386,
        1649760492,
    ],
    2000: [
        513741347,
        282088632,
        1660162772,
        412488828,
        1146059994,
        262630928,
        1101257082,
        1117026444,
    ],
    42: [71876166, 708592740, 1483128881, 907283241, 442951012, 537146758, 1366999021, 1854614940],
    4294967295: [
        254925627,
        1205188300,
        366127624,
        1401405153,
        76053476,
        1604170158,
        1302235366,
        362229243,
    ],
}


@pytest.mark.parametrize("seed", sorted(GLIBC_2_36))
def test_first_values_match_glibc(seed):
    g = GlibcRand(seed)
    assert [g.rand() for _ in range(8)] == GLIBC_2_36[seed]


def test_seed_zero_acts_as_one_and_seeds_wrap_at_32_bits():
    """glibc's srandom_r replaces seed 0 by 1; srand takes an unsigned int (-1 = 2**32 - 1)."""
    a, b = GlibcRand(0), GlibcRand(1)
    assert [a.rand() for _ in range(40)] == [b.rand() for _ in range(40)]
    c = GlibcRand(-1)
    assert [c.rand() for _ in range(8)] == GLIBC_2_36[4294967295]


def test_ten_thousandth_value_and_reseeding():
    """The 10 000th value after srand(1000) (glibc: 1825680166), and srand restarts the stream."""
    g = GlibcRand(1000)
    vals = [g.rand() for _ in range(10_000)]
    assert vals[-1] == 1825680166
    assert all(0 <= v <= 2**31 - 1 for v in vals)
    g.srand(1000)
    assert g.rand() == GLIBC_2_36[1000][0]
