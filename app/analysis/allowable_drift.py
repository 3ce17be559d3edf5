"""Allowable electrical-current drift before a contact force breaches an ISO/TS 15066 limit.

The paper (§4, allowable-drift paragraph) fits the steady-state *measured* current I_ss of joint
θ₁ against the steady-state contact force F from the no-compensation runs at several drift rates
(``I = −0.0296·F + 2.604``, R² 0.95), evaluates the fit at the forearm limit (160 N → −2.13 A) and
calls the difference to the zero-drift current (1.21 A) the cumulative drift that breaches the
limit (3.34 A). :func:`paper_style` reproduces exactly that arithmetic from given coefficients;
:func:`compute_allowable_drift` does it from raw points and adds a 95 % prediction bound, so the
answer carries the scatter of the runs; :func:`breach_search` finds the breaching drift rate of
any force predictor (e.g. the digital twin) by bisection.

Units: forces in N, currents in A, durations in s, drift rates in mA/s (as in the paper).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

DEFAULT_CONFIDENCE = 0.95
_MA_PER_A = 1000.0


# ---------------------------------------------------------------------------------------------
# Paper-style point estimate
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PaperStyleDrift:
    """The paper's arithmetic: current at the limit from a given fit, and the cumulative drift.

    ``current_at_limit_a = slope_a_per_n · limit_n + intercept_a`` (A);
    ``cumulative_drift_a = i_ss0_a − current_at_limit_a`` (A);
    ``allowable_drift_rate_ma_s = cumulative / run_duration_s`` in mA/s, ``None`` without a
    duration.
    """

    slope_a_per_n: float
    intercept_a: float
    limit_n: float
    i_ss0_a: float
    current_at_limit_a: float
    cumulative_drift_a: float
    run_duration_s: float | None
    allowable_drift_rate_ma_s: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def _finite(value: float, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out!r}")
    return out


def _duration(run_duration_s: float | None) -> float | None:
    if run_duration_s is None:
        return None
    duration = _finite(run_duration_s, "run_duration_s")
    if duration <= 0.0:
        raise ValueError(f"run_duration_s must be > 0 s, got {duration:g}")
    return duration


def drift_rate_ma_s(cumulative_drift_a: float, run_duration_s: float | None) -> float | None:
    """Cumulative drift in A spread evenly over ``run_duration_s`` s, as a rate in mA/s."""
    duration = _duration(run_duration_s)
    if duration is None:
        return None
    return cumulative_drift_a / duration * _MA_PER_A


def paper_style(
    slope: float,
    intercept: float,
    limit_n: float,
    i_ss0_a: float,
    run_duration_s: float | None = None,
) -> PaperStyleDrift:
    """Reproduce the paper's allowable-drift arithmetic from a given current-vs-force fit.

    Args:
        slope: fit slope in A/N (paper: −0.0296).
        intercept: fit intercept in A (paper: 2.604).
        limit_n: force limit in N (paper: 160 N, forearm quasi-static).
        i_ss0_a: steady-state current at zero drift in A (paper: 1.21 A).
        run_duration_s: optional run duration in s for a drift rate in mA/s.
    """
    slope = _finite(slope, "slope")
    intercept = _finite(intercept, "intercept")
    limit = _finite(limit_n, "limit_n")
    i_ss0 = _finite(i_ss0_a, "i_ss0_a")
    current = slope * limit + intercept
    cumulative = i_ss0 - current
    return PaperStyleDrift(
        slope_a_per_n=slope,
        intercept_a=intercept,
        limit_n=limit,
        i_ss0_a=i_ss0,
        current_at_limit_a=current,
        cumulative_drift_a=cumulative,
        run_duration_s=_duration(run_duration_s),
        allowable_drift_rate_ma_s=drift_rate_ma_s(cumulative, run_duration_s),
    )


# ---------------------------------------------------------------------------------------------
# From raw points, with a prediction bound
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AllowableDrift:
    """Allowable drift from an OLS fit of steady-state current (A) on steady-state force (N).

    Point estimate: ``current_at_limit_a = slope·limit + intercept``, ``cumulative_drift_a =
    i_ss0_a − current_at_limit_a``.

    Conservative estimate: the two-sided ``confidence`` (default 95 %) *prediction* interval of a
    single new run's current at the limit force, ``current_at_limit_a ± prediction_half_width_a``.
    Of its two ends we take the one nearer to ``i_ss0_a`` (for the paper's negative slope: the
    *upper* bound), because that end is reached with the least drift: a single run whose current
    has drifted only that far may already sit at the limit force. The conservative cumulative
    drift is therefore the smaller-magnitude one and never changes sign; if the interval contains
    ``i_ss0_a`` (``interval_contains_i_ss0``) it is 0 — the data cannot rule out a breach without
    any drift. ``conservative_current_at_limit_a`` is the unclipped bound.

    Drift rates are the cumulative drifts spread over ``run_duration_s``, in mA/s (``None``
    without a duration). ``extrapolated`` is True when ``limit_n`` lies outside the range of
    measured forces (the linear fit is then used beyond the data).
    """

    slope_a_per_n: float
    intercept_a: float
    r2: float
    n_points: int
    limit_n: float
    i_ss0_a: float
    confidence: float
    current_at_limit_a: float
    cumulative_drift_a: float
    prediction_half_width_a: float
    conservative_current_at_limit_a: float
    conservative_cumulative_drift_a: float
    interval_contains_i_ss0: bool
    extrapolated: bool
    run_duration_s: float | None
    allowable_drift_rate_ma_s: float | None
    conservative_allowable_drift_rate_ma_s: float | None
    #: (lowest, highest) steady-state force the line was fitted on (N)
    fitted_force_range_n: tuple[float, float] = (float("nan"), float("nan"))

    def to_dict(self) -> dict:
        out = asdict(self)
        out["fitted_force_range_n"] = list(self.fitted_force_range_n)
        out["role"] = "secondary: the paper's linear method (headline: D*, Monte Carlo)"
        if self.extrapolated:
            lo, hi = self.fitted_force_range_n
            out["label"] = (
                f"paper's linear method, fitted on {lo:.0f}-{hi:.0f} N and extrapolated to "
                f"{self.limit_n:.0f} N"
            )
        else:
            out["label"] = "paper's linear method"
        return out


@dataclass(frozen=True)
class _OlsFit:
    slope: float
    intercept: float
    r2: float
    n: int
    x_mean: float
    sxx: float
    residual_std: float


def _finite_1d(values, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return arr


def _ols(x: np.ndarray, y: np.ndarray) -> _OlsFit:
    """Ordinary least squares y = slope·x + intercept, with R² and the residual std."""
    n = x.size
    x_mean = float(np.mean(x))
    y_mean = float(np.mean(y))
    sxx = float(np.sum((x - x_mean) ** 2))
    slope = float(np.sum((x - x_mean) * (y - y_mean)) / sxx)
    intercept = y_mean - slope * x_mean
    residuals = y - (slope * x + intercept)
    sse = float(np.sum(residuals**2))
    sst = float(np.sum((y - y_mean) ** 2))
    r2 = 1.0 - sse / sst if sst > 0.0 else float("nan")
    residual_std = math.sqrt(sse / (n - 2)) if n > 2 else float("nan")
    return _OlsFit(slope, intercept, r2, n, x_mean, sxx, residual_std)


def _prediction_half_width(fit: _OlsFit, x0, confidence: float):
    """Half-width of the two-sided prediction interval of one new observation at ``x0``
    (a force, N, or an array of them)."""
    from scipy import stats  # ≈ 1 s to import: only where used

    t_crit = float(stats.t.ppf(0.5 + confidence / 2.0, df=fit.n - 2))
    leverage = 1.0 + 1.0 / fit.n + (np.asarray(x0, float) - fit.x_mean) ** 2 / fit.sxx
    half = t_crit * fit.residual_std * np.sqrt(leverage)
    return float(half) if np.ndim(half) == 0 else half


def prediction_band(
    force_n, current_a, limit_n: float, confidence: float, n_points: int = 120
) -> dict[str, list[float]]:
    """The fit line of I_ss (A) on F (N) and its two-sided prediction band, the same OLS and
    interval as :func:`compute_allowable_drift`, sampled at ``n_points`` forces from the lowest
    (or 0) to 8 % past the larger of ``limit_n`` and the highest force: ``x`` (N), ``y``,
    ``lo``, ``hi`` (A). What the allowable-drift chart draws."""
    force, current = _validate_points(force_n, current_a)
    fit = _ols(force, current)
    lo = min(0.0, float(force.min()))
    x = np.linspace(lo, max(float(limit_n), float(force.max())) * 1.08, n_points)
    y = fit.slope * x + fit.intercept
    half = _prediction_half_width(fit, x, confidence)
    return {"x": x.tolist(), "y": y.tolist(), "lo": (y - half).tolist(), "hi": (y + half).tolist()}


def _validate_points(force_n, current_a) -> tuple[np.ndarray, np.ndarray]:
    force = _finite_1d(force_n, "force_n")
    current = _finite_1d(current_a, "current_a")
    if force.size != current.size:
        raise ValueError(
            f"force_n and current_a must have the same length, got {force.size} and {current.size}"
        )
    if force.size < 3:
        raise ValueError(
            f"need at least 3 (force, current) points for a fit with a prediction bound, "
            f"got {force.size}"
        )
    if float(np.ptp(force)) == 0.0:
        raise ValueError(
            f"force_n has zero variance (all values {force[0]:g} N): the current-vs-force "
            "slope is undefined"
        )
    return force, current


def _conservative(cumulative_a: float, half_width_a: float) -> tuple[float, float, bool]:
    """Move the current at the limit toward I_ss(0) by the half-width.

    Returns (signed shift of the current in A, conservative cumulative drift in A, whether the
    interval contains I_ss(0)).
    """
    direction = 1.0 if cumulative_a >= 0.0 else -1.0
    shrunk = abs(cumulative_a) - half_width_a
    contains = shrunk <= 0.0
    return direction * half_width_a, direction * max(shrunk, 0.0), contains


def compute_allowable_drift(
    force_n,
    current_a,
    limit_n: float,
    i_ss0_a: float,
    run_duration_s: float | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
) -> AllowableDrift:
    """Allowable drift from no-compensation runs at several drift rates.

    Args:
        force_n: steady-state contact force of each run in N.
        current_a: steady-state *measured* current of each run in A (same length).
        limit_n: force limit in N (e.g. 160 N for the forearm).
        i_ss0_a: steady-state current at zero drift in A.
        run_duration_s: optional run duration in s; gives the drift rates in mA/s.
        confidence: two-sided prediction-interval level in (0, 1), default 0.95.

    Raises:
        ValueError: fewer than 3 points, unequal lengths, non-finite values, zero variance in
            force, or a bad scalar argument.
    """
    force, current = _validate_points(force_n, current_a)
    limit = _finite(limit_n, "limit_n")
    i_ss0 = _finite(i_ss0_a, "i_ss0_a")
    confidence = _finite(confidence, "confidence")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence:g}")
    duration = _duration(run_duration_s)

    fit = _ols(force, current)
    current_at_limit = fit.slope * limit + fit.intercept
    cumulative = i_ss0 - current_at_limit
    half_width = _prediction_half_width(fit, limit, confidence)
    shift, conservative_cumulative, contains = _conservative(cumulative, half_width)
    return AllowableDrift(
        slope_a_per_n=fit.slope,
        intercept_a=fit.intercept,
        r2=fit.r2,
        n_points=fit.n,
        limit_n=limit,
        i_ss0_a=i_ss0,
        confidence=confidence,
        current_at_limit_a=current_at_limit,
        cumulative_drift_a=cumulative,
        prediction_half_width_a=half_width,
        conservative_current_at_limit_a=current_at_limit + shift,
        conservative_cumulative_drift_a=conservative_cumulative,
        interval_contains_i_ss0=contains,
        extrapolated=not float(np.min(force)) <= limit <= float(np.max(force)),
        run_duration_s=duration,
        allowable_drift_rate_ma_s=drift_rate_ma_s(cumulative, duration),
        conservative_allowable_drift_rate_ma_s=drift_rate_ma_s(conservative_cumulative, duration),
        fitted_force_range_n=(float(np.min(force)), float(np.max(force))),
    )


# ---------------------------------------------------------------------------------------------
# Generic breach search (for the twin's force predictor)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BreachSearchResult:
    """Result of :func:`breach_search`.

    ``breach_drift_ma_s``: the lowest drift rate (mA/s) found whose predicted force exceeds the
    limit — the upper end of the final bracket, so it is known to breach and lies within
    ``tol_ma_s`` of the threshold — or ``None`` if even ``max_hi_ma_s`` does not breach.
    ``bracket_lo_ma_s``/``bracket_hi_ma_s``: last rate known not to breach / the highest rate
    tried or the breaching rate (equal when ``lo`` already breaches). ``force_at_breach_n``: the
    predicted force in N at ``breach_drift_ma_s``. ``n_evaluations``: calls of the predictor.
    """

    breach_drift_ma_s: float | None
    bracket_lo_ma_s: float
    bracket_hi_ma_s: float
    force_at_breach_n: float | None
    limit_n: float
    n_evaluations: int

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class _CountingPredictor:
    """Wraps the predictor: counts calls and rejects non-finite forces (local to one search)."""

    predict_force: Callable[[float], float]
    calls: int = 0

    def __call__(self, drift_ma_s: float) -> float:
        self.calls += 1
        force = float(self.predict_force(drift_ma_s))
        if not math.isfinite(force):
            raise ValueError(f"predict_force({drift_ma_s:g} mA/s) returned non-finite {force!r}")
        return force


def _validate_search_args(lo: float, hi: float, tol: float, max_hi: float, growth: float) -> None:
    if not hi > lo:
        raise ValueError(f"hi_ma_s ({hi:g}) must be greater than lo_ma_s ({lo:g})")
    if hi <= 0.0:
        raise ValueError(f"hi_ma_s must be > 0 mA/s for geometric expansion, got {hi:g}")
    if tol <= 0.0:
        raise ValueError(f"tol_ma_s must be > 0 mA/s, got {tol:g}")
    if max_hi < hi:
        raise ValueError(f"max_hi_ma_s ({max_hi:g}) must be >= hi_ma_s ({hi:g})")
    if growth <= 1.0:
        raise ValueError(f"growth must be > 1, got {growth:g}")


def breach_search(
    predict_force: Callable[[float], float],
    limit_n: float,
    lo_ma_s: float = 0.0,
    hi_ma_s: float = 10.0,
    tol_ma_s: float = 0.01,
    *,
    max_hi_ma_s: float | None = None,
    growth: float = 2.0,
) -> BreachSearchResult:
    """Lowest drift rate (mA/s) whose predicted steady-state force exceeds ``limit_n`` (N).

    ``predict_force(drift_ma_s) -> force_n`` must be non-decreasing in the drift rate over the
    searched range (not checked). "Exceeds" is strict: a force equal to the limit does not breach,
    matching :func:`app.analysis.verdict.verdict`.

    If ``hi_ma_s`` does not breach, the bracket is expanded geometrically (``hi ← hi·growth``, the
    old ``hi`` becoming ``lo``) up to ``max_hi_ma_s`` (default ``1024 · hi_ma_s``); if that does
    not breach either the result has ``breach_drift_ma_s=None``. Then bisection narrows the bracket
    to ``tol_ma_s``. If ``lo_ma_s`` already breaches, it is returned as the breach rate.
    """
    limit = _finite(limit_n, "limit_n")
    lo = _finite(lo_ma_s, "lo_ma_s")
    hi = _finite(hi_ma_s, "hi_ma_s")
    tol = _finite(tol_ma_s, "tol_ma_s")
    max_hi = 1024.0 * hi if max_hi_ma_s is None else _finite(max_hi_ma_s, "max_hi_ma_s")
    growth = _finite(growth, "growth")
    _validate_search_args(lo, hi, tol, max_hi, growth)
    predict = _CountingPredictor(predict_force)

    def result(breach: float | None, b_lo: float, b_hi: float, force: float | None):
        return BreachSearchResult(breach, b_lo, b_hi, force, limit, predict.calls)

    force_lo = predict(lo)
    if force_lo > limit:
        return result(lo, lo, lo, force_lo)

    force_hi = predict(hi)
    while not force_hi > limit:
        if hi >= max_hi:
            return result(None, lo, hi, None)
        lo, hi = hi, min(hi * growth, max_hi)
        force_hi = predict(hi)

    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:  # float resolution reached
            break
        force_mid = predict(mid)
        if force_mid > limit:
            hi, force_hi = mid, force_mid
        else:
            lo = mid
    return result(hi, lo, hi, force_hi)
