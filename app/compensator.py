"""The paper's compensator recipe, shared by the CLI's ``replicate`` and the job system.

The velocity net's training data and settings (:data:`NET_KWARGS`, :func:`training_data`,
:func:`train_velocity_net`: 5-fold CV then a final fit), the PID gain rule
(:func:`compensator_gains` → :func:`tune_gains` over :data:`GAIN_GRID_KP` × :data:`GAIN_GRID_KI`
on a noise seed the evaluation never sees), the ``drift-observer`` variant's free-motion fit
(:func:`fit_drift_observer`) and the twin's breach search (:func:`breach_search`). Domain code:
numpy and the twin, nothing of HTTP, SQL or queues.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .analysis.allowable_drift import breach_search as _breach_search
from .analysis.iso15066 import DEFAULT_REGION, get_region
from .campaigns import (
    EVALUATION_DRIFTS_MA_S,
    EVALUATION_SPEED_DEG_S,
    CampaignResult,
    run_duration_s,
)
from .core.control import DriftObserver, PIDGains
from .core.params import PlantParams
from .core.twin import Conditions, simulate
from .nn.artefact import data_sha256
from .nn.cv import CVResult, cross_validate
from .nn.velocity_net import NumpyMLP, VelocityNet

#: Network training settings (fitrnet defaults: L-BFGS, Lambda = 0; iteration limit 2000).
NET_KWARGS: dict[str, Any] = {"hidden_units": 10, "l2": 0.0, "max_iter": 2000}

#: The gain grid searched on the tuning seed (kp dimensionless, ki 1/s).
GAIN_GRID_KP = (0.0, 0.02, 0.05, 0.1, 0.2, 0.3)
GAIN_GRID_KI = (0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0)
#: Repetitions per (gain set, drift rate) on the tuning seed.
TUNING_REPETITIONS = 3


def training_data(calib: CampaignResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples (t s, q rad, filtered current A) → measured velocity rad/s, with run ids."""
    xs, ys, gs = [], [], []
    for i, rec in enumerate(calib.recordings):
        xs.append(np.column_stack([rec.t_s, rec.q_rad, rec.current_filt_a]))
        ys.append(rec.qd_rad_s)
        gs.append(np.full(rec.t_s.shape, i))
    return np.vstack(xs), np.concatenate(ys), np.concatenate(gs)


def train_velocity_net(
    calib: CampaignResult, *, seed: int, net_kwargs: dict | None = None
) -> tuple[VelocityNet, CVResult, dict]:
    """5-fold CV (80/20 over samples, as the paper) then a final fit on all the data."""
    kw = dict(NET_KWARGS | (net_kwargs or {}))
    X, y, groups = training_data(calib)
    cv = cross_validate(X, y, n_splits=5, seed=seed, **kw)
    net = VelocityNet(seed=seed, **kw).fit(X, y)
    meta = {
        "training_data_sha256": data_sha256(X, y),
        "n_samples": int(X.shape[0]),
        "n_runs": int(groups.max() + 1),
        "campaign": "calibration: 1, 3, 5, 7 deg/s x 3, no drift, stop at 1.75 A",
        "cv": cv.to_dict(),
    }
    return net, cv, meta


def fit_drift_observer(calib: CampaignResult, *, margin_s: float = 0.2) -> DriftObserver:
    """The ``drift-observer`` variant's free-motion current model from drift-free runs.

    Least squares ``I_meas = c0 + c1·v_meas`` over each run's free motion: from the observer's
    window start (1 s, after the start ramp) to ``margin_s`` before the sensor's first contact.
    """
    obs_after = DriftObserver(0.0, 0.0).observe_after_s
    vs, cs = [], []
    for rec, m in zip(calib.recordings, calib.metrics, strict=True):
        end = m.contact_time_s if np.isfinite(m.contact_time_s) else m.stop_time_s
        if not np.isfinite(end):
            continue
        w = (rec.t_s >= obs_after) & (rec.t_s <= end - margin_s)
        vs.append(rec.qd_rad_s[w])
        cs.append(rec.current_meas_a[w])
    v, c = np.concatenate(vs), np.concatenate(cs)
    if v.size < 2 or np.ptp(v) <= 0:
        raise ValueError("free-motion fit needs runs at two or more speeds")
    c1, c0 = np.polyfit(v, c, 1)
    return DriftObserver(free_current_a=float(c0), free_current_a_s_per_rad=float(c1))


def compensator_gains(
    mlp: NumpyMLP,
    plant: PlantParams | None = None,
    *,
    seed: int,
    kp_grid=GAIN_GRID_KP,
    ki_grid=GAIN_GRID_KI,
) -> tuple[PIDGains, list[dict]]:
    """The gain rule of the paper's compensator, shared by ``replicate`` and the web service.

    :func:`tune_gains` on the net with the noise seed ``seed + 1`` (``seed``: the campaign's,
    whose evaluation runs on ``seed + 2``), so the evaluation noise is never seen. Same net and
    seed → same gains.
    """
    return tune_gains(mlp, plant or PlantParams(), seed=seed + 1, kp_grid=kp_grid, ki_grid=ki_grid)


def tune_gains(
    mlp: NumpyMLP,
    plant: PlantParams,
    *,
    seed: int,
    kp_grid=GAIN_GRID_KP,
    ki_grid=GAIN_GRID_KI,
    repetitions: int = TUNING_REPETITIONS,
) -> tuple[PIDGains, list[dict]]:
    """Grid-search kp × ki on the tuning seed at 4 °/s, 0–90 mA/s, compensation on.

    Objective: spread of the mean steady-state force across drift rates, (max − min)/mean,
    among gain sets whose runs all reach contact (> 10 N) and stop; ties broken by the lower
    mean force. All candidates × drift rates × repetitions run as one batch (the PID accepts
    per-run gain arrays).
    """
    drifts = np.asarray(EVALUATION_DRIFTS_MA_S)
    combos = [(kp, ki) for kp in kp_grid for ki in ki_grid]
    per_combo = len(drifts) * repetitions
    kp = np.repeat([c[0] for c in combos], per_combo)
    ki = np.repeat([c[1] for c in combos], per_combo)
    cond = Conditions.paper_units(
        np.full(kp.size, EVALUATION_SPEED_DEG_S),
        np.tile(np.repeat(drifts, repetitions), len(combos)),
        compensation=True,
        duration_s=run_duration_s(EVALUATION_SPEED_DEG_S, plant),
    )
    base = PIDGains()
    gains = PIDGains(
        kp=kp,
        ki=ki,
        kd=base.kd,
        v_max_rad_s=base.v_max_rad_s,
        engage_after_s=base.engage_after_s,
        integral_limit_rad=base.integral_limit_rad,
    )
    res = simulate(plant, cond, seed=seed, predictor=mlp, gains=gains, record=False)
    force = res.final_force_true_n.reshape(len(combos), len(drifts), repetitions)
    stopped = np.isfinite(res.stop_time_s).reshape(len(combos), len(drifts), repetitions)
    table = []
    for j, (p, i) in enumerate(combos):
        f = force[j].mean(axis=1)
        ok = bool(np.all(force[j] > 10.0) and np.all(stopped[j]))
        spread = float(np.ptp(f) / f.mean()) if f.mean() > 0 else float("inf")
        table.append(
            {"kp": p, "ki": i, "feasible": ok, "spread": spread, "force_n": [float(v) for v in f]}
        )
    feasible = [t for t in table if t["feasible"]]
    if not feasible:
        return base, table
    best = min(feasible, key=lambda t: (round(t["spread"], 3), float(np.mean(t["force_n"]))))
    return PIDGains(kp=best["kp"], ki=best["ki"]), table


def breach_search(plant: PlantParams, region_id: str = DEFAULT_REGION, *, seed: int) -> dict:
    """Drift rate (mA/s) at which the twin's steady-state force first exceeds the limit."""
    limit = get_region(region_id).force_quasi_static_n
    duration = run_duration_s(EVALUATION_SPEED_DEG_S, plant)

    def force_at(drift_ma_s: float) -> float:
        cond = Conditions.paper_units(EVALUATION_SPEED_DEG_S, drift_ma_s, duration_s=duration)
        return float(simulate(plant, cond, seed=seed, record=False).final_force_true_n[0])

    res = _breach_search(force_at, limit, lo_ma_s=0.0, hi_ma_s=100.0, tol_ma_s=1.0)
    out = res.to_dict()
    out["run_duration_s"] = duration
    out["note"] = "twin, 4 deg/s, no compensation, true contact force at the end of the run"
    return out
