"""Velocity-net training from stored runs, PID gain tuning and cross-validation.

Training data come from the store (the runs' recorded channels), never from the simulator's
memory, so real recordings train the same way: inputs (t s from run start, q rad, filtered
current A) → measured velocity rad/s, as in :func:`app.compensator.training_data`.

The campaign's training stage fits the final network, stores it in ``velocity_models`` (the
safetensors bytes), sets the PID gains by :func:`campaign_gains` (the replication's rule,
:func:`app.compensator.compensator_gains`: the grid on the noise seed ``seed + 1``), records
model and gains on the campaign and advances it. The K-fold
cross-validation (paper Fig. 8) only scores the model, so it runs as its own task afterwards
and fills ``cv_mse_deg2`` / ``cv_r2`` and ``metadata["cv"]``; the evaluation does not wait for it.
"""

from __future__ import annotations

import tempfile
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy.orm import Session

from app.compensator import GAIN_GRID_KI, GAIN_GRID_KP, NET_KWARGS, compensator_gains
from app.core.control import PIDGains
from app.core.params import PlantParams
from app.jobs import campaigns as campaign_jobs
from app.jobs.recordings import load_recording
from app.nn.artefact import data_sha256, load_model, save_model
from app.nn.cv import cross_validate
from app.nn.velocity_net import NumpyMLP, VelocityNet
from app.storage import repository as repo
from app.storage.records import Run

if TYPE_CHECKING:
    from app.jobs.system import JobSystem


def load_predictor(session: Session, model_id: int) -> NumpyMLP:
    """A stored model's network (artefact checked by SHA-256 and by the artefact loader)."""
    blob = repo.load_velocity_model_artefact(session, model_id)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.safetensors"
        path.write_bytes(blob)
        mlp, _doc = load_model(path)
    return mlp


def training_runs(session: Session, campaign_id: int, phase: str | None) -> list[Run]:
    """Done runs usable as training data: the given phase, or every drift-free, uncompensated
    done run of the campaign when ``phase`` is None."""
    latest = campaign_jobs.latest_attempts(campaign_jobs.all_runs(session, campaign_id))
    done = [r for r in latest if r.status == "done"]
    if phase is not None:
        return [r for r in done if r.conditions.get("phase") == phase]
    return [r for r in done if not r.compensation and r.drift_ma_s == 0.0]


def training_arrays(session: Session, runs: list[Run]) -> tuple[np.ndarray, np.ndarray]:
    """X (n, 3) = [t s, q rad, filtered current A], y (n,) = measured velocity rad/s."""
    xs, ys = [], []
    for run in runs:
        rec = load_recording(session, run)
        xs.append(np.column_stack([rec.t_s, rec.q_rad, rec.current_filt_a]))
        ys.append(rec.qd_rad_s)
    if not xs:
        raise ValueError("no done training runs")
    return np.vstack(xs), np.concatenate(ys)


def _net_kwargs(options: dict[str, Any]) -> dict[str, Any]:
    """Net options of a request; what it leaves out is ``driftguard replicate``'s."""
    return {
        "hidden_units": int(options.get("hidden_units", NET_KWARGS["hidden_units"])),
        "l2": float(options.get("l2", NET_KWARGS["l2"])),
        "max_iter": int(options.get("max_iter", NET_KWARGS["max_iter"])),
    }


def fit_and_store(
    session: Session,
    *,
    campaign_id: int,
    runs: list[Run],
    name: str,
    options: dict[str, Any],
    seed: int,
) -> tuple[int, NumpyMLP]:
    """Fit the final network on ``runs`` and store it; returns (model id, network)."""
    X, y = training_arrays(session, runs)
    kwargs = _net_kwargs(options)
    net = VelocityNet(seed=seed, **kwargs).fit(X, y)
    meta = {
        "training_data_sha256": data_sha256(X, y),
        "n_samples": int(X.shape[0]),
        "n_runs": len(runs),
        "training_run_ids": [r.id for r in runs],
        "training_campaign_id": campaign_id,
        "net_kwargs": kwargs,
        "seed": seed,
        "cv_folds": int(options.get("cv_folds", 5)),
        "speeds_deg_s": sorted({r.speed_deg_s for r in runs}),
    }
    with tempfile.TemporaryDirectory() as tmp:
        path = save_model(net, Path(tmp) / "velocity_net.safetensors", meta)
        blob = path.read_bytes()
    model = repo.create_velocity_model(
        session, name=name, artefact=blob, metadata=meta, training_campaign_id=campaign_id
    )
    return model.id, net.to_numpy()


def campaign_gains(
    request: dict[str, Any], mlp: NumpyMLP, *, seed: int
) -> tuple[PIDGains, list[dict]]:
    """PID gains for a campaign request by the rule ``driftguard replicate`` uses
    (:func:`app.compensator.compensator_gains`: the grid on the noise seed ``seed + 1``); a
    request may name its own grid."""
    kp_grid = tuple(float(v) for v in request.get("gain_grid_kp") or ()) or GAIN_GRID_KP
    ki_grid = tuple(float(v) for v in request.get("gain_grid_ki") or ()) or GAIN_GRID_KI
    return compensator_gains(mlp, PlantParams(), seed=seed, kp_grid=kp_grid, ki_grid=ki_grid)


def train_campaign_model(system: JobSystem, campaign_id: int) -> None:
    """The training stage of a paper-replication campaign (see the module docstring)."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
    if campaign.status != "training":
        return
    try:
        cfg = campaign.config
        req = cfg.get("request", {})
        seed = int(req.get("seed", 0))
        options = dict(cfg.get("training", {}))
        with system.session_factory() as s:
            runs = training_runs(s, campaign_id, "calibration")
            model_id, mlp = fit_and_store(
                s,
                campaign_id=campaign_id,
                runs=runs,
                name=f"{campaign.name} — velocity net",
                options=options,
                seed=seed,
            )
        gains, table = campaign_gains(req, mlp, seed=seed)
        updates = {
            "gains": {"kp": float(gains.kp), "ki": float(gains.ki), "kd": float(gains.kd)},
            "gain_tuning": table,
        }
        with system.session_factory() as s:
            repo.update_campaign(s, campaign_id, model_id=model_id, config_updates=updates)
    except Exception as exc:
        campaign_jobs.fail_campaign(
            system, campaign_id, "training", "training failed:\n" + traceback.format_exc()[-4000:]
        )
        del exc
        return
    if int(options.get("cv_folds", 5)) >= 2:
        system.enqueue_cross_validation(model_id)
    campaign_jobs.advance_campaign(system, campaign_id)


def train_model_from_campaign(system: JobSystem, campaign_id: int, *, name: str) -> int:
    """Stand-alone training (Models page): a new model from a campaign's done, drift-free,
    uncompensated runs (its calibration phase if it has one). Returns the model id."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        has_phase = any(
            st.get("phase") == "calibration" for st in campaign.config.get("stages", [])
        )
        runs = training_runs(s, campaign_id, "calibration" if has_phase else None)
        options = dict(campaign.config.get("training", {}))
        seed = int(campaign.config.get("request", {}).get("seed", 0))
        model_id, _ = fit_and_store(
            s, campaign_id=campaign_id, runs=runs, name=name, options=options, seed=seed
        )
    if int(options.get("cv_folds", 5)) >= 2:
        system.enqueue_cross_validation(model_id)
    return model_id


def cross_validate_model(system: JobSystem, model_id: int) -> None:
    """K-fold CV of a stored model on its own training runs; stores the scores."""
    with system.session_factory() as s:
        model = repo.get_velocity_model(s, model_id)
        meta = model.metadata
        runs = [repo.get_run(s, rid) for rid in meta.get("training_run_ids", [])]
        X, y = training_arrays(s, runs)
    if data_sha256(X, y) != meta.get("training_data_sha256"):
        raise ValueError(f"model {model_id}: training data changed since the model was trained")
    kwargs = dict(meta.get("net_kwargs", {}))
    cv = cross_validate(
        X, y, n_splits=int(meta.get("cv_folds", 5)), seed=int(meta.get("seed", 0)), **kwargs
    )
    with system.session_factory() as s:
        repo.update_velocity_model_scores(
            s, model_id, cv_mse_deg2=cv.mse_deg2, cv_r2=cv.r2, metadata_updates={"cv": cv.to_dict()}
        )
