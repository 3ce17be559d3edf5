"""Tests for the allowable-drift analysis and the breach search."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from app.analysis.allowable_drift import (
    breach_search,
    compute_allowable_drift,
    paper_style,
)

PAPER_SLOPE = -0.0296  # A/N
PAPER_INTERCEPT = 2.604  # A
FOREARM_LIMIT_N = 160.0
PAPER_I_SS0_A = 1.21


def noisy_points(n=12, slope=-0.03, intercept=2.6, sd=0.02, seed=0):
    rng = np.random.default_rng(seed)
    force = np.linspace(40.0, 70.0, n)
    current = slope * force + intercept + rng.normal(0.0, sd, n)
    return force, current


def test_paper_numbers():
    result = paper_style(PAPER_SLOPE, PAPER_INTERCEPT, FOREARM_LIMIT_N, PAPER_I_SS0_A)
    assert result.current_at_limit_a == pytest.approx(-2.132, abs=1e-9)
    assert round(result.current_at_limit_a, 2) == -2.13
    assert result.cumulative_drift_a == pytest.approx(3.342, abs=1e-9)
    assert round(result.cumulative_drift_a, 2) == 3.34
    assert result.allowable_drift_rate_ma_s is None


def test_paper_style_drift_rate():
    result = paper_style(PAPER_SLOPE, PAPER_INTERCEPT, FOREARM_LIMIT_N, PAPER_I_SS0_A, 20.0)
    assert result.allowable_drift_rate_ma_s == pytest.approx(3342.0 / 20.0)
    with pytest.raises(ValueError, match="run_duration_s"):
        paper_style(PAPER_SLOPE, PAPER_INTERCEPT, FOREARM_LIMIT_N, PAPER_I_SS0_A, 0.0)


def test_points_on_the_paper_line_reproduce_the_paper():
    force = np.array([45.0, 50.0, 55.0, 60.0, 65.0])
    result = compute_allowable_drift(
        force, PAPER_SLOPE * force + PAPER_INTERCEPT, FOREARM_LIMIT_N, PAPER_I_SS0_A
    )
    assert result.slope_a_per_n == pytest.approx(PAPER_SLOPE)
    assert result.intercept_a == pytest.approx(PAPER_INTERCEPT)
    assert result.r2 == pytest.approx(1.0)
    assert result.current_at_limit_a == pytest.approx(-2.132)
    assert result.cumulative_drift_a == pytest.approx(3.342)
    # Exact data: no scatter, so the bound coincides with the point estimate.
    assert result.prediction_half_width_a == pytest.approx(0.0, abs=1e-9)
    assert result.conservative_cumulative_drift_a == pytest.approx(3.342)
    assert result.extrapolated  # 160 N is beyond the measured 45–65 N


def test_recovers_known_slope_and_intercept_from_noisy_data():
    force, current = noisy_points(n=40, sd=0.01, seed=1)
    result = compute_allowable_drift(force, current, FOREARM_LIMIT_N, PAPER_I_SS0_A)
    assert result.slope_a_per_n == pytest.approx(-0.03, abs=0.001)
    assert result.intercept_a == pytest.approx(2.6, abs=0.05)
    assert 0.95 < result.r2 <= 1.0
    assert result.n_points == 40
    ref = stats.linregress(force, current)
    assert result.slope_a_per_n == pytest.approx(ref.slope)
    assert result.intercept_a == pytest.approx(ref.intercept)
    assert result.r2 == pytest.approx(ref.rvalue**2)


def test_prediction_bound_is_more_conservative_than_point_estimate():
    force, current = noisy_points(seed=2)
    result = compute_allowable_drift(force, current, FOREARM_LIMIT_N, PAPER_I_SS0_A, 10.0)
    assert result.prediction_half_width_a > 0
    # Negative slope, current falls with force: the conservative side is the upper bound.
    assert result.conservative_current_at_limit_a == pytest.approx(
        result.current_at_limit_a + result.prediction_half_width_a
    )
    assert 0 < result.conservative_cumulative_drift_a < result.cumulative_drift_a
    assert result.conservative_cumulative_drift_a == pytest.approx(
        result.i_ss0_a - result.conservative_current_at_limit_a
    )
    assert 0 < result.conservative_allowable_drift_rate_ma_s < result.allowable_drift_rate_ma_s
    assert result.allowable_drift_rate_ma_s == pytest.approx(
        result.cumulative_drift_a / 10.0 * 1000.0
    )
    assert not result.interval_contains_i_ss0


def test_prediction_half_width_matches_textbook_formula():
    force, current = noisy_points(n=8, seed=3)
    result = compute_allowable_drift(force, current, 160.0, 1.21, confidence=0.9)
    n = force.size
    fit = stats.linregress(force, current)
    resid = current - (fit.slope * force + fit.intercept)
    s = math.sqrt(np.sum(resid**2) / (n - 2))
    sxx = np.sum((force - force.mean()) ** 2)
    expected = stats.t.ppf(0.95, n - 2) * s * math.sqrt(1 + 1 / n + (160 - force.mean()) ** 2 / sxx)
    assert result.prediction_half_width_a == pytest.approx(expected)
    assert result.confidence == 0.9


def test_prediction_interval_covers_new_runs_about_95_percent():
    rng = np.random.default_rng(4)
    force = np.linspace(40.0, 70.0, 6)
    hits = 0
    reps = 600
    for _ in range(reps):
        current = -0.03 * force + 2.6 + rng.normal(0.0, 0.05, force.size)
        result = compute_allowable_drift(force, current, 100.0, 1.21)
        new_run = -0.03 * 100.0 + 2.6 + rng.normal(0.0, 0.05)
        hits += abs(new_run - result.current_at_limit_a) <= result.prediction_half_width_a
    assert 0.92 <= hits / reps <= 0.98


def test_wide_interval_containing_i_ss0_gives_zero_conservative_drift():
    force = np.array([40.0, 50.0, 60.0])
    current = np.array([1.5, 0.2, 1.0])  # huge scatter
    result = compute_allowable_drift(force, current, 160.0, 1.21)
    assert result.interval_contains_i_ss0
    assert result.conservative_cumulative_drift_a == 0.0


def test_positive_slope_uses_the_lower_bound():
    force, current = noisy_points(slope=0.02, intercept=0.0, seed=5)
    result = compute_allowable_drift(force, current, 160.0, 0.5)
    assert result.cumulative_drift_a < 0
    assert result.conservative_current_at_limit_a == pytest.approx(
        result.current_at_limit_a - result.prediction_half_width_a
    )
    assert result.cumulative_drift_a < result.conservative_cumulative_drift_a < 0


def test_to_dict_is_json_serialisable():
    force, current = noisy_points(seed=6)
    data = json.loads(json.dumps(compute_allowable_drift(force, current, 160.0, 1.21).to_dict()))
    assert data["n_points"] == 12
    assert data["allowable_drift_rate_ma_s"] is None


@pytest.mark.parametrize(
    ("force", "current", "match"),
    [
        ([50.0, 60.0], [1.0, 0.7], "at least 3"),
        ([50.0, 60.0, np.nan], [1.0, 0.7, 0.5], "force_n"),
        ([50.0, 60.0, 70.0], [1.0, np.inf, 0.5], "current_a"),
        ([50.0, 50.0, 50.0], [1.0, 0.7, 0.5], "zero variance"),
        ([50.0, 60.0, 70.0], [1.0, 0.7], "same length"),
    ],
)
def test_invalid_points(force, current, match):
    with pytest.raises(ValueError, match=match):
        compute_allowable_drift(force, current, 160.0, 1.21)


def test_invalid_scalars():
    force, current = noisy_points()
    with pytest.raises(ValueError, match="limit_n"):
        compute_allowable_drift(force, current, float("nan"), 1.21)
    with pytest.raises(ValueError, match="confidence"):
        compute_allowable_drift(force, current, 160.0, 1.21, confidence=1.0)


# --- breach search ------------------------------------------------------------------------


def linear_force(drift_ma_s: float) -> float:
    """Synthetic monotone predictor: 50 N + 2 N per mA/s → breaches 160 N above 55 mA/s."""
    return 50.0 + 2.0 * drift_ma_s


def test_breach_search_expands_and_bisects():
    result = breach_search(linear_force, 160.0, 0.0, 10.0, 0.01)
    assert result.breach_drift_ma_s == pytest.approx(55.0, abs=0.01)
    assert result.breach_drift_ma_s > 55.0  # known to breach
    assert linear_force(result.breach_drift_ma_s) > 160.0
    assert result.force_at_breach_n == pytest.approx(linear_force(result.breach_drift_ma_s))
    assert linear_force(result.bracket_lo_ma_s) <= 160.0
    assert result.bracket_hi_ma_s - result.bracket_lo_ma_s <= 0.01
    assert result.bracket_hi_ma_s == result.breach_drift_ma_s
    # 1 (lo) + 4 (10, 20, 40, 80) + ceil(log2(40 / 0.01)) = 12 bisections.
    assert result.n_evaluations == 17


def test_breach_search_counts_every_call():
    calls = []

    def predictor(d):
        calls.append(d)
        return linear_force(d)

    result = breach_search(predictor, 160.0, 0.0, 100.0, 0.5)
    assert result.n_evaluations == len(calls)
    assert all(c <= 100.0 for c in calls)


def test_breach_search_gives_up_at_max_hi():
    result = breach_search(lambda d: 100.0, 160.0, 0.0, 1.0, 0.01, max_hi_ma_s=50.0)
    assert result.breach_drift_ma_s is None
    assert result.force_at_breach_n is None
    assert result.bracket_hi_ma_s == 50.0
    # 0, 1, 2, 4, 8, 16, 32, 50
    assert result.n_evaluations == 8


def test_breach_search_lo_already_breaches():
    result = breach_search(linear_force, 40.0, 0.0, 10.0, 0.01)
    assert result.breach_drift_ma_s == 0.0
    assert result.n_evaluations == 1


def test_breach_search_equal_to_limit_is_not_a_breach():
    # Step at 30 mA/s: force is exactly the limit below it.
    result = breach_search(lambda d: 160.0 if d < 30.0 else 161.0, 160.0, 0.0, 64.0, 0.001)
    assert 30.0 <= result.breach_drift_ma_s <= 30.001


def test_breach_search_invalid_arguments():
    with pytest.raises(ValueError, match="hi_ma_s"):
        breach_search(linear_force, 160.0, 10.0, 5.0, 0.01)
    with pytest.raises(ValueError, match="tol_ma_s"):
        breach_search(linear_force, 160.0, 0.0, 5.0, 0.0)
    with pytest.raises(ValueError, match="max_hi_ma_s"):
        breach_search(linear_force, 160.0, 0.0, 5.0, 0.1, max_hi_ma_s=1.0)
    with pytest.raises(ValueError, match="non-finite"):
        breach_search(lambda d: float("nan"), 160.0, 0.0, 5.0, 0.1)


def test_the_charts_prediction_band_is_the_allowable_drift_fits_interval():
    """The web chart's band comes from the same OLS and interval as the numbers beside it."""
    from app.analysis.allowable_drift import prediction_band

    force = np.array([40.0, 55.0, 61.0, 80.0, 97.0, 120.0])
    current = np.array([1.22, 1.05, 1.01, 0.74, 0.55, 0.30])
    limit = 160.0
    fit = compute_allowable_drift(force, current, limit, 1.21)
    band = prediction_band(force, current, limit, fit.confidence, n_points=5)
    x = np.array(band["x"])
    assert x[0] == 0.0 and x[-1] == pytest.approx(1.08 * limit)
    slope, intercept = np.polyfit(force, current, 1)
    np.testing.assert_allclose(band["y"], slope * x + intercept, rtol=1e-12)
    assert fit.slope_a_per_n == pytest.approx(slope, rel=1e-12)
    # the band's half-width at the limit force is the fit's prediction half-width
    at_limit = prediction_band(force, current, limit, fit.confidence, n_points=2)
    # n_points=2 samples 0 and 1.08·limit; the half-width there, by the textbook formula:
    n, xm = force.size, force.mean()
    s = np.sqrt(np.sum((current - (slope * force + intercept)) ** 2) / (n - 2))
    t = stats.t.ppf(0.5 + fit.confidence / 2, n - 2)
    for xi, lo, hi in zip(at_limit["x"], at_limit["lo"], at_limit["hi"], strict=True):
        half = t * s * np.sqrt(1 + 1 / n + (xi - xm) ** 2 / np.sum((force - xm) ** 2))
        assert (hi - lo) / 2 == pytest.approx(half, rel=1e-9)
    half_at_limit = t * s * np.sqrt(1 + 1 / n + (limit - xm) ** 2 / np.sum((force - xm) ** 2))
    assert fit.prediction_half_width_a == pytest.approx(half_at_limit, rel=1e-12)
    with pytest.raises(ValueError, match="at least 3"):
        prediction_band(force[:2], current[:2], limit, 0.95)
