"""Student-t quantiles and mean ± 95% intervals, against printed tables and hand computation."""

from __future__ import annotations

import math

import pytest
from scipy import stats

from srl.report.stats import mean_ci, student_t_cdf, student_t_quantile
from srl.report.table import format_interval

# t_{0.975, df} from the standard two-sided 95% table (e.g. NIST/SEMATECH e-Handbook 1.4.2.7).
T_975 = {
    1: 12.706,
    2: 4.303,
    3: 3.182,
    4: 2.776,
    5: 2.571,
    6: 2.447,
    9: 2.262,
    10: 2.228,
    19: 2.093,
    29: 2.045,
    30: 2.042,
    100: 1.984,
}


@pytest.mark.parametrize("df", sorted(T_975))
def test_quantile_matches_the_printed_table(df):
    assert student_t_quantile(0.975, df) == pytest.approx(T_975[df], abs=6e-4)


def test_quantile_matches_scipy_to_1e9():
    for df in (*range(1, 31), 75, 200):
        for q in (0.6, 0.9, 0.975, 0.995):
            assert student_t_quantile(q, df) == pytest.approx(stats.t.ppf(q, df), rel=1e-9)


def test_quantile_and_cdf_are_scipys_for_any_positive_df():
    # Welch's interval has a fractional df, which the hand-derived closed form did not take
    for df in (0.5, 2.5, 7.3, 1e4):
        assert student_t_quantile(0.975, df) == stats.t.ppf(0.975, df)
        assert student_t_cdf(1.7, df) == stats.t.cdf(1.7, df)
    with pytest.raises(ValueError, match="df must be a number > 0"):
        student_t_cdf(1.0, -2)


def test_quantile_is_symmetric_and_inverts_the_cdf():
    assert student_t_quantile(0.025, 4) == pytest.approx(-student_t_quantile(0.975, 4))
    assert student_t_cdf(student_t_quantile(0.9, 7), 7) == pytest.approx(0.9, abs=1e-12)
    assert student_t_cdf(0.0, 3) == 0.5


def test_quantile_rejects_bad_arguments():
    with pytest.raises(ValueError, match="df"):
        student_t_quantile(0.975, 0)
    with pytest.raises(ValueError, match="q"):
        student_t_quantile(1.0, 3)


def test_mean_ci_by_hand():
    ci = mean_ci([0.2, 0.4, 0.6])
    # mean 0.4, sample sd 0.2, half-width t_{0.975,2} * 0.2 / sqrt(3)
    half = 4.302652729911275 * 0.2 / math.sqrt(3)
    assert ci.mean == pytest.approx(0.4)
    assert ci.n == 3
    assert ci.half_width == pytest.approx(half)
    assert (ci.low, ci.high) == pytest.approx((0.4 - half, 0.4 + half))
    assert format_interval(ci) == f"0.400 ± {half:.3f}"


def test_one_seed_has_no_interval():
    ci = mean_ci([0.7])
    assert (ci.mean, ci.n, ci.low, ci.high, ci.half_width) == (0.7, 1, None, None, None)
    assert format_interval(ci) == "0.700 (n=1)"


def test_equal_values_give_a_zero_width_interval():
    ci = mean_ci([3.0, 3.0])
    assert (ci.low, ci.high) == (3.0, 3.0)


@pytest.mark.parametrize("values", [[], [1.0, math.nan]])
def test_mean_ci_rejects_empty_and_nan(values):
    with pytest.raises(ValueError, match="mean_ci"):
        mean_ci(values)
