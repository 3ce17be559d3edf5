"""The headline allowable drift D*: the largest drift rate at which a run exceeds the region's
quasi-static limit with probability at most ``probability`` (1 %), at ``confidence`` (95 %).

Method (one compensation mode of one campaign at a time):

1. **Calibrate the twin to the campaign's own recordings.** Two parameters of the baseline plant
   are fitted by Gauss–Newton least squares to the steady-state forces of the mode's valid
   runs: the Coulomb friction torque τ_c (N·m; it sets the current headroom to the stop
   threshold, hence the force level) and the torque constant k_t (N·m/A; it sets how many
   newtons a drifted ampere hides, hence the slope of force against drift). Each run is
   predicted by the mean of ``fit_streams`` noisy twin runs of its conditions. Their covariance
   is s²·(JᵀJ)⁻¹ with s² the larger of the runs' residual variance and the condition means'
   lack-of-fit variance (C − 2 degrees of freedom for C conditions).
2. **Run-to-run spread.** The twin's own spread (current noise; the stop latches on 10 ms
   cycles, so forces come in steps) is simulated; the spread the repetitions show (pooled
   within-condition SD; the fit's residual SD where no condition was repeated) beyond it is
   added as a normal term s_x.
3. **Monte Carlo.** ``n_runs // 20`` draws of (τ_c, k_t) from the fit's multivariate t
   (ν = C − 2), kept only where the twin reproduces the recorded condition means
   (:func:`consistent_draws`), each run through the batched twin on 20 noise streams at a
   drift rate D (common random numbers across D). Per draw j the probability that a run
   exceeds the limit is
   p_j = (not stopped)/20 + (stopped)/20 · (1 − Φ((limit − μ_j)/√(σ_j² + s_x²)))
   with μ_j, σ_j the mean and SD of its stopped runs' forces. A run whose stop rule never
   fires counts as exceeding (a compensator that halts the joint short of the surrogate
   without a stop is no evidence that the stop protects; a stop before contact is safe). A run
   not stopped when the others are is run on to the campaign's whole run duration and judged
   by the force it presses with at its end. The bound compared with ``probability`` is the
   ``confidence`` quantile of p_j over the draws: at 95 % confidence about the calibration,
   P ≤ 1 %. The search stops at 20× the largest tested drift rate (≥ 500 mA/s): a D* there is
   a lower bound (``at_search_cap``).
4. **D\\*** is the largest D below the first grid point (geometric grid, then bisection) whose
   bound exceeds ``probability``. A valid run of the campaign that fails below D\\* is a
   contradiction: it is listed and D\\* is lowered to the largest tested drift below it at
   which no valid run failed (0 if none).

D\\* is also given as the cumulative drift (A) over the run's duration, as the paper states its
allowable drift. Units: drift rates in mA/s, currents in A, forces in N, times in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..core.control import DriftObserver, PIDGains, VelocityPredictor
from ..core.params import PlantParams
from ..core.twin import Conditions, simulate
from ..core.units import deg_to_rad
from .uncertainty import pooled_repeatability
from .validity import CONTACT_THRESHOLD_N

DEFAULT_PROBABILITY = 0.01
DEFAULT_CONFIDENCE = 0.95
DEFAULT_MC_RUNS = 2000
#: Twin runs (noise streams) per parameter draw: the draw's mean and spread of the force.
RUNS_PER_DRAW = 20
#: Fitted parameters (plant field, step of the finite difference, lower bound).
FIT_PARAMETERS = (
    ("coulomb_friction_nm", 1.0, -50.0),
    ("torque_constant_nm_per_a", 0.5, 1.0),
)
#: After the braking a twin run's force is constant: the Monte Carlo stops this long after the
#: latest stop the campaign recorded (s); a run not stopped by then is run to the full duration.
SETTLE_AFTER_STOP_S = 1.5
#: The search ends at this multiple of the largest tested drift rate (at least
#: :data:`MIN_SEARCH_CAP_MA_S`): a twin is not evidence far beyond what the campaign tested, and
#: a D* at the cap is reported as a lower bound (``at_search_cap``).
SEARCH_CAP_FACTOR = 20.0
MIN_SEARCH_CAP_MA_S = 500.0


@dataclass(frozen=True)
class ObservedRun:
    """One valid run of the campaign: its conditions and steady-state force (N)."""

    speed_deg_s: float
    drift_ma_s: float
    force_n: float
    stop_time_s: float | None = None
    run_duration_s: float | None = None
    stop_threshold_a: float = 1.75
    stop_signal: str = "measured"
    median_window: int = 40
    failed: bool = False
    run_id: int | None = None


@dataclass(frozen=True)
class Compensator:
    """What the twin needs to compensate: the net and gains, or the drift observer."""

    predictor: VelocityPredictor | None = None
    gains: PIDGains | None = None
    observer: DriftObserver | None = None

    @property
    def available(self) -> bool:
        return self.observer is not None or self.predictor is not None


class _Twin:
    """The batched twin for one mode, with the fitted parameters as overrides."""

    def __init__(self, plant, runs, compensation, comp: Compensator, duration_s, full_s):
        self.plant = plant
        self.runs = runs
        self.compensation = compensation
        self.comp = comp
        self.duration_s = duration_s
        self.full_duration_s = full_s
        self.window = runs[0].median_window

    def forces(
        self,
        theta,
        speed,
        drift,
        thr,
        filt,
        seed,
        *,
        ids=None,
        duration_s=None,
        per_run_theta=False,
    ):
        """Final force (N) and stopped flag of runs with conditions (arrays) and parameters;
        run ``j`` uses noise stream ``ids[j]`` (default ``j``)."""
        over = {}
        for j, (name, _, lo) in enumerate(FIT_PARAMETERS):
            v = theta[:, j] if per_run_theta else theta[j]
            over[name] = np.maximum(v, lo)
        plant = replace(self.plant, **over)
        cond = Conditions(
            speed_rad_s=speed,
            drift_a_per_s=drift * 1e-3,
            compensation=np.full(len(speed), self.compensation),
            stop_threshold_a=thr,
            stop_on_filtered=filt,
            median_window=self.window,
            duration_s=duration_s or self.duration_s,
        )
        res = simulate(
            plant,
            cond,
            seed=seed,
            record=False,
            gains=self.comp.gains,
            predictor=self.comp.predictor,
            observer=self.comp.observer,
            stream_ids=range(len(speed)) if ids is None else ids,
        )
        return res.final_force_true_n, np.isfinite(res.stop_time_s)


def _conditions(runs: Sequence[ObservedRun], repeat: int = 1):
    speed = np.repeat([float(deg_to_rad(r.speed_deg_s)) for r in runs], repeat)
    drift = np.repeat([r.drift_ma_s for r in runs], repeat)
    thr = np.repeat([r.stop_threshold_a for r in runs], repeat)
    filt = np.repeat([r.stop_signal == "filtered" for r in runs], repeat)
    return speed, drift, thr, filt


def calibrate(twin: _Twin, *, seed: int, fit_streams: int = 64, iterations: int = 6) -> dict:
    """Gauss–Newton fit of :data:`FIT_PARAMETERS` to the observed forces (see module doc)."""
    runs = twin.runs
    keys = sorted({(r.speed_deg_s, r.drift_ma_s, r.stop_threshold_a, r.stop_signal) for r in runs})
    index = {k: i for i, k in enumerate(keys)}
    rows = [index[(r.speed_deg_s, r.drift_ma_s, r.stop_threshold_a, r.stop_signal)] for r in runs]
    reps = [ObservedRun(k[0], k[1], 0.0, stop_threshold_a=k[2], stop_signal=k[3]) for k in keys]
    cond = _conditions(reps, fit_streams)
    y = np.array([r.force_n for r in runs])

    def predict(theta):
        f, _ = twin.forces(np.asarray(theta, float), *cond, seed=seed)
        f = f.reshape(len(keys), fit_streams)
        return f.mean(axis=1)[rows], f

    theta = np.array([float(np.asarray(getattr(twin.plant, n))) for n, _, _ in FIT_PARAMETERS])
    steps = np.array([s for _, s, _ in FIT_PARAMETERS])
    p = len(theta)
    for _ in range(iterations):
        pred, _ = predict(theta)
        r = y - pred
        jac = np.empty((len(y), p))
        for j in range(p):
            e = np.zeros(p)
            e[j] = steps[j]
            jac[:, j] = (predict(theta + e)[0] - predict(theta - e)[0]) / (2 * steps[j])
        delta, *_ = np.linalg.lstsq(jac, r, rcond=None)
        theta_new = theta + delta
        for j, (_, _, lo) in enumerate(FIT_PARAMETERS):
            theta_new[j] = max(theta_new[j], lo)
        if np.sum((y - predict(theta_new)[0]) ** 2) > np.sum(r**2):
            theta_new = theta + 0.5 * (theta_new - theta)
        converged = np.all(np.abs(theta_new - theta) < 0.01 * steps)
        theta = theta_new
        if converged:
            break
    pred, per_stream = predict(theta)
    resid = y - pred
    dof = max(len(y) - p, 1)
    s2_runs = float(np.sum(resid**2) / dof)
    # The curve is pinned by the condition means: their lack of fit (n_c-weighted, C − p
    # degrees of freedom) is the variance the parameters carry when it exceeds the runs' own
    # (pure-error vs lack-of-fit decomposition); the parameter draws use ν = C − p.
    rows_arr = np.asarray(rows)
    n_c = np.bincount(rows_arr, minlength=len(keys))
    mean_resid = np.bincount(rows_arr, weights=resid, minlength=len(keys)) / np.maximum(n_c, 1)
    dof_c = max(len(keys) - p, 1)
    s2_lof = float(np.sum(n_c * mean_resid**2) / dof_c)
    s2 = max(s2_runs, s2_lof)
    jac = np.empty((len(y), p))
    for j in range(p):
        e = np.zeros(p)
        e[j] = steps[j]
        jac[:, j] = (predict(theta + e)[0] - predict(theta - e)[0]) / (2 * steps[j])
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    twin_sd = float(np.sqrt(np.mean(np.var(per_stream, axis=1, ddof=1))))
    return {
        "parameters": {n: float(v) for (n, _, _), v in zip(FIT_PARAMETERS, theta, strict=True)},
        "covariance": cov.tolist(),
        "standard_uncertainty": {
            n: float(math.sqrt(max(cov[j, j], 0.0))) for j, (n, _, _) in enumerate(FIT_PARAMETERS)
        },
        "residual_sd_n": math.sqrt(s2_runs),
        "lack_of_fit_sd_n": math.sqrt(s2_lof),
        "parameter_dof": dof_c,
        "twin_spread_sd_n": twin_sd,
        "n_runs": len(y),
        "n_conditions": len(keys),
        "_theta": theta,
        "_cov": cov,
        "_keys": reps,
        "_ybar": np.bincount(rows_arr, weights=y, minlength=len(keys)) / np.maximum(n_c, 1),
        "_n_c": n_c,
        "_s2_runs": s2_runs,
    }


#: Noise streams per condition and parameter draw in the consistency check.
CONSISTENCY_STREAMS = 8
#: A parameter draw is kept when its predicted condition means are consistent with the
#: recorded ones at this level (χ² with C degrees of freedom).
CONSISTENCY_LEVEL = 0.99


def consistent_draws(twin: _Twin, cal: dict, theta_draws: np.ndarray, *, seed: int) -> np.ndarray:
    """Mask of parameter draws whose twin reproduces the campaign's condition means: χ²_j =
    Σ_c (ȳ_c − μ_jc)² / (s²/n_c + σ_twin²/m) ≤ χ²_C(level). The linearised fit's t-distributed
    tails reach parameters the recordings rule out (e.g. 160 N without drift where the runs
    held 47 N); those are discarded rather than let them decide D*."""
    from scipy import stats  # ≈ 1 s to import: only where used

    reps = cal["_keys"]
    m = CONSISTENCY_STREAMS
    g, c = len(theta_draws), len(reps)
    speed, drift, thr, filt = _conditions(reps, m)
    tile = (np.tile(a, g) for a in (speed, drift, thr, filt))
    th = np.repeat(theta_draws, c * m, axis=0)
    f, _ = twin.forces(th, *tile, seed=seed, per_run_theta=True)
    mu = f.reshape(g, c, m).mean(axis=2)
    var = cal["_s2_runs"] / np.maximum(cal["_n_c"], 1) + cal["twin_spread_sd_n"] ** 2 / m
    chi2 = np.sum((cal["_ybar"][None, :] - mu) ** 2 / var[None, :], axis=1)
    return chi2 <= stats.chi2.ppf(CONSISTENCY_LEVEL, c)


def _repeat_sd(runs: Sequence[ObservedRun]) -> float | None:
    """Pooled within-condition SD of the runs' forces (N), ``None`` with no repeat."""
    groups: dict[tuple, list[tuple[float, None]]] = {}
    for r in runs:
        groups.setdefault((r.speed_deg_s, r.drift_ma_s), []).append((r.force_n, None))
    return pooled_repeatability(groups.values()).quasi_static_sd_n


def _exceedances(
    twin, draws, extra_sd, speed, d_ma_s, thr, filt, limit_n, seed, groups, confidence
):
    """Exceedance probability at drift ``d_ma_s``, per parameter draw and at ``confidence``.

    ``draws`` holds ``groups`` parameter draws, each repeated over the same number of noise
    streams (one twin run each). A run that has not stopped by the end of the short simulation
    is run again (same parameters and noise) for the whole recorded run duration: its force at
    the end of the run is what it presses with. Per draw j: p_j = (not stopped)/K + (stopped)/K ·
    (1 − Φ((limit − μ_j)/√(σ_j² + s_x²))), μ_j and σ_j the mean and SD of its stopped runs'
    forces, s_x the spread the repetitions show beyond the twin's; a run the stop rule never
    stops counts as exceeding (a compensator that halts the joint short of the surrogate has
    not shown that its stop protects). ``p_upper`` is the ``confidence`` quantile of p_j over
    the draws; ``above_limit``, ``not_stopped``, ``no_contact`` count runs (a stop before
    contact is safe and does not count)."""
    from scipy import stats  # ≈ 1 s to import: only where used

    n = len(speed)
    drift = np.full(n, d_ma_s)
    f, stopped = twin.forces(draws, speed, drift, thr, filt, seed=seed, per_run_theta=True)
    late = np.flatnonzero(~stopped)
    if late.size and twin.full_duration_s > twin.duration_s:
        f_late, s_late = twin.forces(
            draws[late],
            speed[late],
            drift[late],
            thr[late],
            filt[late],
            seed=seed,
            ids=late,
            duration_s=twin.full_duration_s,
            per_run_theta=True,
        )
        f, stopped = f.copy(), stopped.copy()
        f[late], stopped[late] = f_late, s_late
    fg = f.reshape(groups, -1)
    sg = stopped.reshape(groups, -1)
    k = fg.shape[1]
    p = np.empty(groups)
    for j in range(groups):
        fs = fg[j][sg[j]]
        frac_stopped = fs.size / k
        if fs.size == 0:
            p[j] = 1.0
            continue
        mu = float(fs.mean())
        sd = math.sqrt((float(fs.var(ddof=1)) if fs.size > 1 else 0.0) + extra_sd**2)
        tail = float(stats.norm.sf((limit_n - mu) / sd)) if sd > 0 else float(mu > limit_n)
        p[j] = (1.0 - frac_stopped) + frac_stopped * tail
    return {
        "p_upper": float(np.quantile(p, confidence, method="higher")),
        "p_mean": float(p.mean()),
        "exceedances": int(np.sum((f > limit_n) | ~stopped)),
        "above_limit": int(np.sum(f > limit_n)),
        "not_stopped": int(np.sum(~stopped)),
        "no_contact": int(np.sum(f <= CONTACT_THRESHOLD_N)),
    }


def _search(count, probability, *, start_ma_s, tolerance_ma_s, cap_ma_s) -> dict:
    """Largest drift rate whose exceedance bound is ≤ ``probability``: doubling from
    ``start_ma_s``, then bisection to max(``tolerance_ma_s``, 1 % of the rate)."""
    evaluated: dict[float, dict[str, Any]] = {}

    def bound(d: float) -> float:
        if d not in evaluated:
            evaluated[d] = count(d)
        return evaluated[d]["p_upper"]

    if bound(0.0) > probability:
        d_star, note = 0.0, "the bound exceeds the probability already without drift"
    else:
        lo, hi = 0.0, start_ma_s
        hi = min(hi, cap_ma_s)
        while bound(hi) <= probability and hi < cap_ma_s:
            lo, hi = hi, min(hi * 2.0, cap_ma_s)
        if bound(hi) <= probability:
            d_star = hi
            note = f"the bound stays below the probability up to the search cap {cap_ma_s:g} mA/s"
        else:
            while hi - lo > max(tolerance_ma_s, 0.01 * hi):
                mid = 0.5 * (lo + hi)
                if bound(mid) <= probability:
                    lo = mid
                else:
                    hi = mid
            d_star, note = lo, "doubling, then bisection to 1 % of the rate"
    at = evaluated.get(d_star, {})
    return {
        "d_star_ma_s": float(d_star),
        "at_search_cap": bool(d_star >= cap_ma_s),
        "exceedances": at.get("exceedances"),
        "p_upper": at.get("p_upper"),
        "p_mean": at.get("p_mean"),
        "not_stopped": at.get("not_stopped"),
        "above_limit": at.get("above_limit"),
        "no_contact": at.get("no_contact"),
        "search": note,
        "evaluations": [{"drift_ma_s": d, **e} for d, e in sorted(evaluated.items())],
    }


def _limited_by(found: dict[str, Any]) -> str:
    """What ended the search: the cap, runs above the limit, or runs that never stopped (at
    the first evaluated drift rate above D*)."""
    if found["at_search_cap"]:
        return "search_cap"
    above = [e for e in found["evaluations"] if e["drift_ma_s"] > found["d_star_ma_s"]]
    if not above and found["d_star_ma_s"] > 0.0:
        return "exceedance"
    first = above[0] if above else found["evaluations"][0]
    return "not_stopped" if first["not_stopped"] > first["above_limit"] else "exceedance"


def apply_contradictions(
    runs: Sequence[ObservedRun], d_star_ma_s: float
) -> tuple[float, list[dict[str, Any]]]:
    """(D*, contradictions): a valid run that failed at a drift rate ≤ the Monte-Carlo D* is a
    contradiction; D* is then lowered to the largest tested drift rate below the lowest such
    run at which no valid run failed (0 if none)."""
    contradictions = sorted(
        (
            {"run_id": r.run_id, "drift_ma_s": r.drift_ma_s, "force_n": r.force_n}
            for r in runs
            if r.failed and r.drift_ma_s <= d_star_ma_s
        ),
        key=lambda c: c["drift_ma_s"],
    )
    if not contradictions:
        return float(d_star_ma_s), []
    lowest = contradictions[0]["drift_ma_s"]
    failed_at = {r.drift_ma_s for r in runs if r.failed}
    ok = [r.drift_ma_s for r in runs if r.drift_ma_s < lowest and r.drift_ma_s not in failed_at]
    return (max(ok) if ok else 0.0), contradictions


def headline_drift(
    runs: Sequence[ObservedRun],
    *,
    plant: PlantParams,
    limit_n: float,
    compensation: bool,
    compensator: Compensator | None = None,
    probability: float = DEFAULT_PROBABILITY,
    confidence: float = DEFAULT_CONFIDENCE,
    n_runs: int = DEFAULT_MC_RUNS,
    seed: int = 0,
    tolerance_ma_s: float = 1.0,
) -> dict[str, Any]:
    """D\\* of one compensation mode (see the module docstring). Returns a JSON-ready dict with
    ``d_star_ma_s``, ``cumulative_a``, ``confidence``, ``probability`` and how it was found; or,
    where it cannot be computed, ``d_star_ma_s`` ``None`` and ``reason``."""
    base: dict[str, Any] = {
        "compensation": bool(compensation),
        "confidence": confidence,
        "probability": probability,
        "limit_n": float(limit_n),
        "definition": (
            f"largest drift rate at which P(steady-state force > {limit_n:g} N, or no stop) "
            f"<= {probability:g} for a {confidence:g} share of the calibration's parameter "
            "draws (Monte-Carlo sweep of the twin calibrated to this campaign's runs)"
        ),
    }
    comp = compensator or Compensator()
    if not runs:
        return {**base, "d_star_ma_s": None, "cumulative_a": None, "reason": "no valid run"}
    if compensation and not comp.available:
        return {
            **base,
            "d_star_ma_s": None,
            "cumulative_a": None,
            "reason": "no compensator model to simulate (the campaign's net/gains are not known)",
        }
    if len({(r.speed_deg_s, r.drift_ma_s) for r in runs}) < 2:
        return {
            **base,
            "d_star_ma_s": None,
            "cumulative_a": None,
            "reason": "needs runs at two or more drift rates to calibrate the twin",
        }
    stops = [r.stop_time_s for r in runs if r.stop_time_s is not None]
    durations = [r.run_duration_s for r in runs if r.run_duration_s]
    run_duration = float(np.mean(durations)) if durations else None
    sim_duration = (max(stops) if stops else 10.0) + SETTLE_AFTER_STOP_S
    if run_duration:
        sim_duration = min(sim_duration, run_duration)
    sim_duration = math.ceil(sim_duration * 100) / 100
    full = math.ceil((run_duration or 3.0 * sim_duration) * 100) / 100
    twin = _Twin(plant, list(runs), compensation, comp, sim_duration, full)
    search_cap = max(SEARCH_CAP_FACTOR * max(r.drift_ma_s for r in runs), MIN_SEARCH_CAP_MA_S)
    cal = calibrate(twin, seed=seed + 1)
    theta, cov = cal["_theta"], cal["_cov"]
    rep_sd = _repeat_sd(runs)
    observed_sd = rep_sd if rep_sd is not None else cal["residual_sd_n"]
    extra_sd = math.sqrt(max(observed_sd**2 - cal["twin_spread_sd_n"] ** 2, 0.0))

    rng = np.random.default_rng([seed, 15066])
    groups = max(n_runs // RUNS_PER_DRAW, 1)
    n_runs = groups * RUNS_PER_DRAW
    # multivariate t with the condition-level degrees of freedom (C − 2: the few condition
    # means pin the curve, so the tails are heavy)
    nu = max(cal["parameter_dof"], 1)
    # draw twice as many, keep those the recordings allow (consistent_draws), up to ``groups``
    z = rng.multivariate_normal(np.zeros(len(theta)), cov, size=2 * groups, method="eigh")
    theta_draws = theta + z / np.sqrt(rng.chisquare(nu, size=2 * groups) / nu)[:, None]
    keep = consistent_draws(twin, cal, theta_draws, seed=seed + 3)
    n_drawn = len(theta_draws)
    theta_draws = theta_draws[keep][:groups] if keep.sum() >= 10 else theta_draws[:groups]
    groups = len(theta_draws)
    n_runs = groups * RUNS_PER_DRAW
    draws = np.repeat(theta_draws, RUNS_PER_DRAW, axis=0)
    for key in [k for k in cal if k.startswith("_")]:
        cal.pop(key)
    cal["parameter_draws"] = {
        "drawn": n_drawn,
        "consistent": int(keep.sum()),
        "used": groups,
        "rule": f"chi2 of the condition means <= chi2_C({CONSISTENCY_LEVEL:g})",
    }
    ref = runs[0]
    thr = np.full(n_runs, ref.stop_threshold_a)
    filt = np.full(n_runs, ref.stop_signal == "filtered")
    tested_max = max(r.drift_ma_s for r in runs)
    by_speed = []
    for speed_deg_s in sorted({r.speed_deg_s for r in runs}):
        speed = np.full(n_runs, float(deg_to_rad(speed_deg_s)))
        found = _search(
            lambda d, speed=speed: _exceedances(
                twin, draws, extra_sd, speed, d, thr, filt, limit_n, seed + 2, groups, confidence
            ),
            probability,
            start_ma_s=max(tested_max, 50.0),
            tolerance_ma_s=tolerance_ma_s,
            cap_ma_s=search_cap,
        )
        by_speed.append({"speed_deg_s": speed_deg_s, **found})
    worst = min(by_speed, key=lambda b: b["d_star_ma_s"])
    mc_d_star = worst["d_star_ma_s"]
    d_star, contradictions = apply_contradictions(runs, mc_d_star)
    note = worst["search"]
    return {
        **base,
        "d_star_ma_s": float(d_star),
        "cumulative_a": None if run_duration is None else float(d_star * 1e-3 * run_duration),
        "run_duration_s": run_duration,
        "monte_carlo_d_star_ma_s": float(mc_d_star),
        "exceedances_at_d_star": worst["exceedances"],
        "p_upper_at_d_star": worst["p_upper"],
        "p_mean_at_d_star": worst["p_mean"],
        "n_parameter_draws": groups,
        "runs_per_draw": RUNS_PER_DRAW,
        "not_stopped_at_d_star": worst["not_stopped"],
        "above_limit_at_d_star": worst["above_limit"],
        "limited_by": _limited_by(worst),
        "no_contact_at_d_star": worst["no_contact"],
        "n_monte_carlo": n_runs,
        "tested_drift_max_ma_s": float(tested_max),
        "extrapolated": bool(d_star > tested_max),
        "at_search_cap": bool(worst["at_search_cap"] and not contradictions),
        "search_cap_ma_s": float(search_cap),
        "contradictions": contradictions,
        "lowered_by_contradiction": bool(contradictions),
        "search": note,
        "speed_deg_s": worst["speed_deg_s"],
        "by_speed": by_speed,
        "calibration": {
            **cal,
            "repeatability_sd_n": rep_sd,
            "extra_spread_sd_n": extra_sd,
            "simulated_duration_s": sim_duration,
            "full_duration_s": full,
            "fitted": [n for n, _, _ in FIT_PARAMETERS],
        },
    }


__all__ = [
    "DEFAULT_CONFIDENCE",
    "DEFAULT_PROBABILITY",
    "Compensator",
    "ObservedRun",
    "apply_contradictions",
    "headline_drift",
]
