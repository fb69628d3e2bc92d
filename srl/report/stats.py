"""Mean and Student-t 95% interval over seeds (the t distribution is ``scipy.stats.t``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats

__all__ = ["Interval", "mean_ci", "student_t_cdf", "student_t_quantile"]


def _check_df(df: float) -> None:
    if isinstance(df, bool) or not isinstance(df, int | float) or not df > 0:
        raise ValueError(f"df must be a number > 0, got {df!r}.")


def student_t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` > 0 degrees of freedom (``scipy.stats.t.cdf``).

    Examples:
        >>> round(student_t_cdf(12.706204736, 1), 6)
        0.975
    """
    _check_df(df)
    return float(stats.t.cdf(t, df))


def student_t_quantile(q: float, df: float) -> float:
    """The ``q`` quantile of Student's t with ``df`` > 0 degrees of freedom, e.g. 0.975 for
    a 95% CI (``scipy.stats.t.ppf``); ``df`` need not be an integer (Welch's).

    Examples:
        >>> round(student_t_quantile(0.975, 2), 3)
        4.303
    """
    if not 0.0 < q < 1.0:
        raise ValueError(f"q must be in (0, 1), got {q!r}.")
    _check_df(df)
    return float(stats.t.ppf(q, df))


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
