"""The confidence intervals of study reports and ``patrol-env evaluate``: the Student-t
interval of a mean and the Wilson interval of a proportion (95 % by default).  Below the study
and agents layers, so both report the same intervals."""

from __future__ import annotations

import math
from typing import Any


def t_interval(values: Any, level: float = 0.95) -> tuple[float | None, float | None, int]:
    """(mean, half-width of the ``level`` Student-t confidence interval, n) of the finite
    values; the half-width is None with fewer than 2 values, the mean None with none."""
    from scipy.stats import t as student

    x = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(x)
    if n == 0:
        return None, None, 0
    mean = math.fsum(x) / n
    if n < 2:
        return mean, None, 1
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in x) / (n - 1))
    return mean, float(student.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n), n


def paired_verdict(
    a: Any, b: Any, lower_is_better: bool = True, level: float = 0.95
) -> tuple[float | None, float | None, int, str]:
    """(mean, half-width, n, verdict) of ``a - b`` paired by position (per seed), pairs with a
    non-finite side left out.  The verdict is "ahead" or "behind" when the ``level`` Student-t
    interval of the mean difference excludes 0 (ahead: ``a`` better), "level" when it contains
    0, and "n/a" with fewer than 2 pairs, where there is no interval to decide by."""
    diff = [
        float(x) - float(y)
        for x, y in zip(a, b)
        if x is not None and y is not None and math.isfinite(float(x)) and math.isfinite(float(y))
    ]
    mu, hw, n = t_interval(diff, level)
    if mu is None or hw is None:
        return mu, hw, n, "n/a"
    if abs(mu) <= hw:
        return mu, hw, n, "level"
    return mu, hw, n, "ahead" if (mu < 0) == lower_is_better else "behind"


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float] | None:
    """The Wilson score interval of a proportion k/n (95 % by default); None when n = 0."""
    if n <= 0:
        return None
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # the bounds are exactly 0 at k = 0 and 1 at k = n; rounding alone would miss them
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))
