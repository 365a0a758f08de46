"""glibc's ``rand()`` / ``srand()``: the additive feedback generator of ``random_r`` (TYPE_3).

The reference's CGG route search (``algorithms.cpp``, docs/baselines.md "CGG's route") draws
with ``rand() % k`` after ``srand(seed)``; on glibc that is ``random_r`` with its default state
of 31 words.  Its documented algorithm, written out here:

* seeding with s (an unsigned 32-bit value; 0 counts as 1): ``r[0] = s`` read as a signed
  32-bit integer, ``r[i] = 16807 r[i-1] mod (2**31 - 1)`` for i = 1..30 (Park-Miller,
  computed with Schrage's method on signed 32-bit words, a negative result plus 2**31 - 1),
  ``r[i] = r[i-31]`` for i = 31..33;
* ``r[i] = r[i-3] + r[i-31] mod 2**32`` for i >= 34;
* the k-th ``rand()`` after seeding (k = 0, 1, ...) is ``r[k + 344] >> 1`` (the first 310
  values of the recurrence are discarded by the seeding), a number in [0, 2**31 - 1].

Plain Python integers; no global state: every :class:`GlibcRand` is its own generator.
"""

from __future__ import annotations

__all__ = ["GlibcRand"]

_M31 = 2**31 - 1
_MASK = 2**32 - 1
_DEG, _SEP = 31, 3


def _park_miller(word: int) -> int:
    """``16807 word mod (2**31 - 1)`` as glibc computes it on a signed 32-bit word (Schrage's
    method, C division truncating toward zero, a negative result plus 2**31 - 1)."""
    hi = abs(word) // 127773 * (1 if word >= 0 else -1)
    lo = word - hi * 127773
    word = 16807 * lo - 2836 * hi
    return word + _M31 if word < 0 else word


class GlibcRand:
    """``srand(seed)`` then :meth:`rand` gives glibc's ``rand()`` sequence for that seed."""

    def __init__(self, seed: int = 1) -> None:
        self.srand(seed)

    def srand(self, seed: int) -> None:
        """Re-seed (``seed`` taken modulo 2**32, as C's ``unsigned int``; 0 acts as 1)."""
        s = int(seed) & _MASK
        if s == 0:
            s = 1
        word = s - 2**32 if s >= 2**31 else s  # the state word is a signed 32-bit int
        r = [word]
        for _ in range(1, _DEG):
            word = _park_miller(word)
            r.append(word)
        r = [x & _MASK for x in r]
        r += r[:_SEP]  # r[31..33] = r[0..2]
        for i in range(_DEG + _SEP, 344):
            r.append((r[i - _SEP] + r[i - _DEG]) & _MASK)
        self._ring = r[-_DEG:]  # the last 31 words: r[i-31] is _ring[pos]
        self._pos = 0

    def rand(self) -> int:
        """The next ``rand()`` value, in [0, 2**31 - 1]."""
        ring, p = self._ring, self._pos
        new = (ring[(p + _DEG - _SEP) % _DEG] + ring[p]) & _MASK
        ring[p] = new
        self._pos = (p + 1) % _DEG
        return new >> 1
