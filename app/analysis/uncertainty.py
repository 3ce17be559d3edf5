"""Measurement uncertainty of a run's forces and the verdict it allows (GUM, k = 2).

Each judged force F (the steady-state force and the transient peak) gets a combined standard
uncertainty from three uncorrelated components, added in quadrature (GUM §5.1, explicit
covariance algebra; no ad-hoc factors):

* ``u_calibration_n`` — the device calibration's force line ``F = a·Δc + b`` evaluated at the
  run's Δcounts, from the OLS covariance of (a, b) (``u² = Δc²·var_a + var_b + 2·Δc·cov_ab``).
  Unknown (stated, counted as 0) when the calibration carries no covariance, e.g. a published
  preset without its raw data; 0 for the twin's noise-free virtual indentation test.
* ``u_noise_n`` — the sensor noise. Steady state (a mean over the settle window): the window's
  standard deviation over √n_eff, with n_eff = n·(1 − ρ₁)/(1 + ρ₁) for lag-1 autocorrelation
  ρ₁ ≥ 0 (type A). Transient peak (one sample): the window's standard deviation after a
  linear detrend, i.e. the single-sample noise.
* ``u_repeatability_n`` — the run-to-run spread of repeated runs under the same conditions
  (speed, drift rate, compensation) in the same campaign: the pooled within-condition
  standard deviation (type A, with its degrees of freedom). A single run, or a campaign with
  no repeated condition, has none (stated).

Expanded uncertainty U = k·u_c with k = 2 (≈ 95 % coverage for a normal distribution; the
Welch–Satterthwaite effective degrees of freedom are reported next to it, so a reader can
see when few repetitions make k = 2 optimistic).

Verdict per limit: ``pass`` when F + U ≤ limit, ``fail`` when F − U > limit, ``inconclusive``
in between. A run is ``fail`` if any limit fails, ``pass`` if all pass, else ``inconclusive``;
contact with a region where transient contact is not permissible fails whatever the force.

Units: forces and uncertainties in N.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.calibration import DeviceCalibration

#: Coverage factor of the expanded uncertainty.
COVERAGE_K = 2.0
LABELS = ("pass", "fail", "inconclusive")
METHOD = (
    "GUM: u_c = sqrt(u_calibration^2 + u_noise^2 + u_repeatability^2), U = k*u_c with k = 2; "
    "pass if F + U <= limit, fail if F - U > limit, else inconclusive"
)


def _finite(values) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    return arr[np.isfinite(arr)]


def mean_noise_u_n(window_force_n) -> float:
    """Standard uncertainty (N) of the mean of ``window_force_n`` from its own scatter, with
    the effective sample size for lag-1 autocorrelation (0 for fewer than 3 samples)."""
    f = _finite(window_force_n)
    if f.size < 3:
        return 0.0
    sd = float(np.std(f, ddof=1))
    if sd == 0.0:
        return 0.0
    d = f - f.mean()
    rho = float(np.dot(d[:-1], d[1:]) / np.dot(d, d))
    rho = min(max(rho, 0.0), 0.99)
    n_eff = max(f.size * (1.0 - rho) / (1.0 + rho), 1.0)
    return sd / math.sqrt(n_eff)


def sample_noise_sd_n(t_s, window_force_n) -> float:
    """Single-sample noise (N): the standard deviation of ``window_force_n`` about a straight
    line in time (0 for fewer than 3 samples)."""
    f = np.asarray(window_force_n, dtype=float)
    t = np.asarray(t_s, dtype=float)
    ok = np.isfinite(f) & np.isfinite(t)
    f, t = f[ok], t[ok]
    if f.size < 3 or float(np.ptp(t)) == 0.0:
        return 0.0
    coef = np.polyfit(t, f, 1)
    return float(np.std(f - np.polyval(coef, t), ddof=2))


def calibration_u_n(calibration: DeviceCalibration, force_n: float) -> float | None:
    """Standard uncertainty (N) of the calibrated force ``force_n`` from the force line's
    covariance, at the Δcounts that give that force; ``None`` when the covariance is unknown."""
    fit = calibration.force_fit
    if fit.covariance is None or fit.slope == 0.0:
        return None
    u = fit.u_value(fit.inverse(force_n))
    return None if u is None else float(u)


@dataclass(frozen=True)
class Repeatability:
    """Pooled within-condition standard deviations (N) of repeated runs, with their degrees of
    freedom (Σ(n_i − 1)); ``None`` where no condition was repeated."""

    quasi_static_sd_n: float | None
    transient_sd_n: float | None
    dof: int
    n_conditions: int
    n_runs: int

    def to_dict(self) -> dict[str, Any]:
        note = (
            f"pooled over {self.n_runs} runs in {self.n_conditions} repeated conditions "
            f"({self.dof} degrees of freedom)"
            if self.dof > 0
            else "not evaluated: no condition was repeated"
        )
        return {
            "quasi_static_sd_n": self.quasi_static_sd_n,
            "transient_sd_n": self.transient_sd_n,
            "dof": self.dof,
            "n_conditions": self.n_conditions,
            "n_runs": self.n_runs,
            "note": note,
        }


NO_REPEATABILITY = Repeatability(None, None, 0, 0, 0)


def pooled_repeatability(groups: Iterable[Sequence[tuple[float, float | None]]]) -> Repeatability:
    """Pool the spread of repeated runs: each group holds (steady-state force, transient peak)
    of the valid runs of one condition (N). Groups with one run add nothing."""
    ss_qs = ss_tr = 0.0
    dof = dof_tr = 0
    n_cond = n_runs = 0
    for group in groups:
        qs = _finite([g[0] for g in group])
        tr = _finite([g[1] for g in group if g[1] is not None])
        if qs.size >= 2:
            ss_qs += float(np.sum((qs - qs.mean()) ** 2))
            dof += qs.size - 1
            n_cond += 1
            n_runs += qs.size
        if tr.size >= 2:
            ss_tr += float(np.sum((tr - tr.mean()) ** 2))
            dof_tr += tr.size - 1
    if dof == 0:
        return NO_REPEATABILITY
    return Repeatability(
        quasi_static_sd_n=math.sqrt(ss_qs / dof),
        transient_sd_n=math.sqrt(ss_tr / dof_tr) if dof_tr else None,
        dof=dof,
        n_conditions=n_cond,
        n_runs=n_runs,
    )


def _budget(
    force_n: float,
    limit_n: float | None,
    u_cal: float | None,
    u_noise: float,
    u_rep: float | None,
    rep_dof: int,
) -> dict[str, Any]:
    parts = [u_cal or 0.0, u_noise, u_rep or 0.0]
    u_c = math.sqrt(sum(p * p for p in parts))
    expanded = COVERAGE_K * u_c
    if u_rep and rep_dof > 0 and u_c > 0.0:
        nu_eff: float | None = u_c**4 / (u_rep**4 / rep_dof)
    else:
        nu_eff = None  # every component known with (effectively) infinite degrees of freedom
    out: dict[str, Any] = {
        "force_n": force_n,
        "u_calibration_n": u_cal,
        "u_noise_n": u_noise,
        "u_repeatability_n": u_rep,
        "combined_n": u_c,
        "k": COVERAGE_K,
        "expanded_n": expanded,
        "effective_dof": nu_eff,
        "limit_n": limit_n,
    }
    if limit_n is not None:
        if force_n + expanded <= limit_n:
            out["label"] = "pass"
        elif force_n - expanded > limit_n:
            out["label"] = "fail"
        else:
            out["label"] = "inconclusive"
    return out


def measurement_budget(
    *,
    sensor_t_s,
    force_n,
    settle_mask,
    steady_state_force_n: float,
    peak_transient_force_n: float,
    calibration: DeviceCalibration,
) -> dict[str, Any]:
    """The per-run components (calibration, noise) of both judged forces, without
    repeatability (a campaign adds it: :func:`assess`)."""
    t = np.asarray(sensor_t_s, float)
    f = np.asarray(force_n, float)
    window = np.asarray(settle_mask, bool)
    return {
        "quasi_static": {
            "u_calibration_n": calibration_u_n(calibration, steady_state_force_n),
            "u_noise_n": mean_noise_u_n(f[window]),
        },
        "transient": {
            "u_calibration_n": calibration_u_n(calibration, peak_transient_force_n),
            "u_noise_n": sample_noise_sd_n(t[window], f[window]),
        },
        "calibration_covariance": (
            "known" if calibration.force_fit.covariance is not None else "not recorded"
        ),
    }


def assess(
    verdict: dict[str, Any],
    budget: dict[str, Any],
    repeatability: Repeatability = NO_REPEATABILITY,
) -> dict[str, Any]:
    """The ``uncertainty`` section of a verdict and the label it allows.

    ``verdict``: a point verdict dict (:meth:`app.analysis.verdict.Verdict.to_dict`);
    ``budget``: :func:`measurement_budget`'s output. Returns ``{"label", "quasi_static",
    "transient", "repeatability", "method", ...}``.
    """
    qs = _budget(
        float(verdict["quasi_static_force_n"]),
        float(verdict["quasi_static_limit_n"]),
        budget["quasi_static"]["u_calibration_n"],
        float(budget["quasi_static"]["u_noise_n"]),
        repeatability.quasi_static_sd_n,
        repeatability.dof,
    )
    tr_limit = verdict.get("transient_limit_n")
    tr = _budget(
        float(verdict["peak_transient_force_n"]),
        None if tr_limit is None else float(tr_limit),
        budget["transient"]["u_calibration_n"],
        float(budget["transient"]["u_noise_n"]),
        repeatability.transient_sd_n,
        repeatability.dof,
    )
    labels = [qs["label"]] + ([tr["label"]] if "label" in tr else [])
    not_permissible = tr_limit is None and bool(verdict.get("contact"))
    if not_permissible or "fail" in labels:
        label = "fail"
    elif all(lab == "pass" for lab in labels):
        label = "pass"
    else:
        label = "inconclusive"
    return {
        "label": label,
        "point_label": "pass" if verdict.get("passed") else "fail",
        "quasi_static": qs,
        "transient": tr,
        "repeatability": repeatability.to_dict(),
        "calibration_covariance": budget.get("calibration_covariance", "not recorded"),
        "method": METHOD,
    }


def inconclusive_reason(unc: dict[str, Any]) -> str:
    """One sentence naming the force whose uncertainty band straddles its limit."""
    parts = []
    for key, name in (("quasi_static", "quasi-static force"), ("transient", "transient peak")):
        b = unc.get(key) or {}
        if b.get("label") == "inconclusive":
            parts.append(
                f"{name} {b['force_n']:.1f} ± {b['expanded_n']:.1f} N (k = 2) straddles the "
                f"{b['limit_n']:.0f} N limit"
            )
    return "inconclusive: " + "; ".join(parts) if parts else "inconclusive"


__all__ = [
    "COVERAGE_K",
    "LABELS",
    "NO_REPEATABILITY",
    "Repeatability",
    "assess",
    "calibration_u_n",
    "inconclusive_reason",
    "mean_noise_u_n",
    "measurement_budget",
    "pooled_repeatability",
    "sample_noise_sd_n",
]
