"""Mean and Student-t 95% interval over seeds, without scipy.

The t quantile comes from the exact closed form of the t CDF for integer degrees of
freedom (Abramowitz & Stegun 26.7.3-4), inverted by bisection.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Interval", "mean_ci", "student_t_cdf", "student_t_quantile"]


def _t_central(t: float, df: int) -> float:
    """P(|T| <= t) for T ~ Student t with integer ``df`` >= 1 and t >= 0 (A&S 26.7.3-4)."""
    theta = math.atan(t / math.sqrt(df))
    s, c = math.sin(theta), math.cos(theta)
    if df % 2 == 1:
        # odd: 2/pi (theta + sin(theta) (cos + 2/3 cos^3 + 2*4/(3*5) cos^5 + ...)), df - 2 terms
        total, term = 0.0, c
        for k in range(1, (df - 1) // 2 + 1):
            total += term
            term *= c * c * (2 * k) / (2 * k + 1)
        return 2.0 / math.pi * (theta + s * total)
    # even: sin(theta) (1 + 1/2 cos^2 + 1*3/(2*4) cos^4 + ...), df / 2 terms
    total, term = 0.0, 1.0
    for k in range(1, df // 2 + 1):
        total += term
        term *= c * c * (2 * k - 1) / (2 * k)
    return s * total


def student_t_cdf(t: float, df: int) -> float:
    """P(T <= t) for Student's t with integer ``df`` >= 1 degrees of freedom.

    Examples:
        >>> round(student_t_cdf(12.706204736, 1), 6)
        0.975
    """
    if not (isinstance(df, int) and df >= 1):
        raise ValueError(f"df must be an integer >= 1, got {df!r}.")
    half = 0.5 * _t_central(abs(t), df)
    return 0.5 + half if t >= 0 else 0.5 - half


def student_t_quantile(q: float, df: int) -> float:
    """The ``q`` quantile of Student's t with integer ``df`` >= 1, e.g. 0.975 for a 95% CI.

    Examples:
        >>> round(student_t_quantile(0.975, 2), 3)
        4.303
    """
    if not 0.0 < q < 1.0:
        raise ValueError(f"q must be in (0, 1), got {q!r}.")
    if q < 0.5:
        return -student_t_quantile(1.0 - q, df)
    lo, hi = 0.0, 1.0
    while student_t_cdf(hi, df) < q:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if student_t_cdf(mid, df) < q:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Interval:
    """A mean over ``n`` values with its two-sided Student-t interval.

    ``low``/``high``/``half_width`` are None when ``n == 1``: one seed has no spread to
    estimate, and the report shows the value with "n=1" rather than a made-up interval.
    """

    mean: float
    n: int
    low: float | None
    high: float | None
    level: float = 0.95

    @property
    def half_width(self) -> float | None:
        return None if self.high is None else self.high - self.mean


def mean_ci(values: Sequence[float], level: float = 0.95) -> Interval:
    """Mean of ``values`` and its Student-t interval: mean ± t_{(1+level)/2, n-1} s / sqrt(n).

    ``s`` is the sample standard deviation (n - 1 in the denominator).

    Examples:
        >>> ci = mean_ci([1.0, 2.0, 3.0])
        >>> ci.mean, round(ci.half_width, 4)
        (2.0, 2.4841)
    """
    xs = [float(v) for v in values]
    if not xs:
        raise ValueError("mean_ci needs at least one value.")
    if not all(math.isfinite(v) for v in xs):
        raise ValueError(f"mean_ci needs finite values, got {xs}.")
    n = len(xs)
    mean = math.fsum(xs) / n
    if n == 1:
        return Interval(mean=mean, n=1, low=None, high=None, level=level)
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in xs) / (n - 1))
    half = student_t_quantile(0.5 + level / 2.0, n - 1) * sd / math.sqrt(n)
    return Interval(mean=mean, n=n, low=mean - half, high=mean + half, level=level)
