"""Stored series ↔ domain recordings and ``driftguard-run/1`` bundles.

Channel names follow the recording-bundle columns, ``<file>.<column>``, in the file's units, so
a simulated run, an uploaded recording and (later) a real run share one vocabulary:

=================================  =========  ===========  =====================================
channel                            units      time axis    source
=================================  =========  ===========  =====================================
``robot.actual_q_0``               rad        robot        joint 1 (base) position
``robot.actual_qd_0``              rad/s      robot        joint 1 velocity
``robot.actual_current_0``         A          robot        the robot's current (no drift)
``controller.current_meas_a``      A          robot        reading with drift injected
``controller.current_filtered_a``  A          robot        running median of the above
``controller.v_pred_deg_s``        deg/s      robot        net prediction (NaN when off)
``controller.v_cmd_deg_s``         deg/s      robot        speed command
``sensor.raw``                     counts     sensor       FDC2214 raw counts (int64)
=================================  =========  ===========  =====================================

Uploaded bundles also store every other column (``robot.actual_q_1`` …, extra RTDE columns,
``sensor.<extra>``) and keep ``run.json`` in the run's ``conditions["bundle"]``, so that a
download gives back every uploaded column and key with its values bit for bit (the CSV files
are rewritten in the canonical form: ``\n`` line ends, whole-number columns written as
integers — a ``record.py`` file's CRLF and ``0.0`` do not survive). Derived channels
(computed on read, not stored): ``derived.force_n`` and ``derived.deformation_mm`` from
``sensor.raw`` through the run's calibration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.bundles import RunBundle, bundle_from_arrays, meta_from_dict, meta_to_dict
from app.bundles.validate import TIMESTAMP, current_columns, q_columns, qd_columns
from app.core.calibration import DeviceCalibration, LinearFit
from app.core.conditions import RunConditions
from app.core.filters import causal_median
from app.core.geometry import PAPER_POSE_DEG
from app.core.recording import RunRecording
from app.core.units import deg_to_rad
from app.storage import repository as repo
from app.storage.records import Run, RunSpec
from app.storage.repository import ChannelData

ROBOT_Q = "robot.actual_q_0"
ROBOT_QD = "robot.actual_qd_0"
ROBOT_CURRENT = "robot.actual_current_0"
CTRL_MEAS = "controller.current_meas_a"
CTRL_FILT = "controller.current_filtered_a"
CTRL_VPRED = "controller.v_pred_deg_s"
CTRL_VCMD = "controller.v_cmd_deg_s"
SENSOR_RAW = "sensor.raw"
DERIVED_FORCE = "derived.force_n"
DERIVED_DEFORMATION = "derived.deformation_mm"
DERIVED_CHANNELS: dict[str, str] = {DERIVED_FORCE: "N", DERIVED_DEFORMATION: "mm"}

_DEG_PER_RAD = 180.0 / math.pi


#: run.json ``sensor`` key of the calibration's fitted force range ([low, high] N), written on
#: export where known and read on import (an unknown key to older readers, kept on round trip).
FORCE_RANGE_KEY = "force_fit_range_n"
#: run.json ``sensor`` key of the force fit's OLS covariance ([[var_slope, cov], [cov,
#: var_intercept]]), written on export where known (the measurement uncertainty uses it).
COVARIANCE_KEY = "force_fit_covariance"


def calibration_to_conditions(cal: DeviceCalibration) -> dict[str, Any]:
    """JSON form of a calibration as stored in ``run.conditions["calibration"]``."""
    out: dict[str, Any] = {
        "name": cal.name,
        "force_fit": [cal.force_fit.slope, cal.force_fit.intercept],
        "deformation_fit": [cal.deformation_fit.slope, cal.deformation_fit.intercept],
        "source": cal.source,
    }
    rng = cal.fit_force_range_n()
    if rng is not None:
        out["force_range_n"] = list(rng)
    if cal.force_fit.covariance is not None:
        out["force_fit_covariance"] = [list(r) for r in cal.force_fit.covariance]
    return out


def _covariance(value: Any):
    try:
        return LinearFit(1.0, 0.0, covariance=value).covariance if value is not None else None
    except (TypeError, ValueError):
        return None


def _force_range(value: Any) -> tuple[float, float] | None:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) and hi >= lo else None


def run_calibration(run: Run) -> DeviceCalibration:
    """The calibration a run's force/deformation are computed with (from its conditions)."""
    c = run.conditions.get("calibration")
    if not c:
        raise ValueError(f"run {run.id} has no calibration in its conditions")
    return DeviceCalibration(
        name=str(c.get("name", "")),
        force_fit=LinearFit(
            float(c["force_fit"][0]),
            float(c["force_fit"][1]),
            covariance=_covariance(c.get("force_fit_covariance")),
        ),
        deformation_fit=LinearFit(float(c["deformation_fit"][0]), float(c["deformation_fit"][1])),
        source=str(c.get("source", "")),
        force_range_n=_force_range(c.get("force_range_n")),
    )


def recording_channels(rec: RunRecording) -> dict[str, ChannelData]:
    """The channels stored for a simulated (or live) run."""
    t, st = rec.t_s, rec.sensor_t_s
    return {
        ROBOT_Q: (t, rec.q_rad, "rad"),
        ROBOT_QD: (t, rec.qd_rad_s, "rad/s"),
        ROBOT_CURRENT: (t, rec.current_raw_a, "A"),
        CTRL_MEAS: (t, rec.current_meas_a, "A"),
        CTRL_FILT: (t, rec.current_filt_a, "A"),
        CTRL_VPRED: (t, rec.v_pred_rad_s * _DEG_PER_RAD, "deg/s"),
        CTRL_VCMD: (t, rec.v_cmd_rad_s * _DEG_PER_RAD, "deg/s"),
        SENSOR_RAW: (st, np.asarray(rec.sensor_raw, dtype=np.int64), "counts"),
    }


def _load(session: Session, run_id: int, channel: str) -> tuple[np.ndarray, np.ndarray]:
    loaded = repo.load_series(session, run_id, channel)
    if loaded.t_s is None:
        raise ValueError(f"run {run_id} channel {channel!r} has no time axis")
    return loaded.t_s, loaded.values


def _stored_names(session: Session, run_id: int) -> set[str]:
    return {s.channel for s in repo.list_series(session, run_id)}


def derived_channel(session: Session, run: Run, channel: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, values) of ``derived.force_n`` (N) or ``derived.deformation_mm`` (mm)."""
    t, raw = _load(session, run.id, SENSOR_RAW)
    cal = run_calibration(run)
    delta = (raw - raw[0]).astype(float)
    values = cal.force_n(delta) if channel == DERIVED_FORCE else cal.deformation_mm(delta)
    return t, np.asarray(values, dtype=float)


def load_recording(session: Session, run: Run) -> RunRecording:
    """Rebuild a :class:`RunRecording` from a run's stored channels (times from run start).

    Controller channels missing from an upload are recomputed from the robot current: measured
    = raw − drift·t, filtered = causal running median; the prediction is NaN and the command is
    the measured speed.
    """
    names = _stored_names(session, run.id)
    t_abs, q = _load(session, run.id, ROBOT_Q)
    t0 = float(t_abs[0])
    t = t_abs - t0
    _, qd = _load(session, run.id, ROBOT_QD)
    _, current = _load(session, run.id, ROBOT_CURRENT)
    window = RunConditions.from_json(run.conditions).median_window
    if CTRL_MEAS in names:
        meas = _load(session, run.id, CTRL_MEAS)[1]
    else:
        meas = current - run.drift_ma_s * 1e-3 * t
    filt = (
        _load(session, run.id, CTRL_FILT)[1] if CTRL_FILT in names else causal_median(meas, window)
    )
    vpred = (
        _load(session, run.id, CTRL_VPRED)[1] / _DEG_PER_RAD
        if CTRL_VPRED in names
        else np.full_like(t, np.nan)
    )
    vcmd = _load(session, run.id, CTRL_VCMD)[1] / _DEG_PER_RAD if CTRL_VCMD in names else qd
    st_abs, raw = _load(session, run.id, SENSOR_RAW)
    return RunRecording(
        t_s=t,
        q_rad=q,
        qd_rad_s=qd,
        current_raw_a=current,
        current_meas_a=meas,
        current_filt_a=filt,
        v_pred_rad_s=vpred,
        v_cmd_rad_s=vcmd,
        sensor_t_s=st_abs - t0,
        sensor_raw=np.asarray(raw, dtype=np.int64),
        stop_time_s=float("nan") if run.stop_time_s is None else float(run.stop_time_s),
        calibration=run_calibration(run),
        conditions=dict(run.conditions),
    )


# --- bundles ---------------------------------------------------------------------------------


def bundle_name(run: Run) -> str:
    """Folder name of a run inside a bundle zip."""
    stored = run.conditions.get("bundle", {}).get("name")
    return str(stored) if stored else f"run-{run.id:05d}"


def run_to_bundle(session: Session, run: Run, *, body_region: str = "") -> RunBundle:
    """A stored run as a :class:`RunBundle` (an uploaded run comes back as it was uploaded)."""
    stored = run.conditions.get("bundle")
    if stored:
        return _stored_bundle(session, run, stored)
    t, q = _load(session, run.id, ROBOT_Q)
    n = t.size
    pose_deg = list(run.conditions.get("pose_deg", PAPER_POSE_DEG))
    q_all = np.tile(np.asarray(deg_to_rad(np.asarray(pose_deg, float))), (n, 1))
    q_all[:, 0] = q
    n_joints = len(pose_deg)  # the arm's joints (6 for a UR)
    qd_all = np.zeros((n, n_joints))
    qd_all[:, 0] = _load(session, run.id, ROBOT_QD)[1]
    i_all = np.zeros((n, n_joints))
    i_all[:, 0] = _load(session, run.id, ROBOT_CURRENT)[1]
    st, raw = _load(session, run.id, SENSOR_RAW)
    cal = run_calibration(run)
    controller = {
        TIMESTAMP: t,
        "current_meas_a": _load(session, run.id, CTRL_MEAS)[1],
        "current_filtered_a": _load(session, run.id, CTRL_FILT)[1],
        "v_pred_deg_s": _load(session, run.id, CTRL_VPRED)[1],
        "v_cmd_deg_s": _load(session, run.id, CTRL_VCMD)[1],
    }
    stop = run.stop_time_s
    conds = RunConditions.from_json(run.conditions)
    return bundle_from_arrays(
        t_s=t,
        q=q_all,
        qd=qd_all,
        current=i_all,
        sensor_t_s=st,
        sensor_raw=raw,
        speed_deg_s=run.speed_deg_s,
        drift_ma_s=run.drift_ma_s,
        compensation=run.compensation,
        stop_current_a=conds.stop_current_a,
        stop_signal=conds.stop_signal,
        median_window=conds.median_window,
        cycle_s=conds.cycle_s,
        pose_deg=pose_deg,
        rate_hz=conds.sensor_rate_hz,
        force_fit=[cal.force_fit.slope, cal.force_fit.intercept],
        deformation_fit=[cal.deformation_fit.slope, cal.deformation_fit.intercept],
        stop_time_s=None if stop is None or not math.isfinite(stop) else stop,
        body_region=body_region,
        source=f"driftguard {run.conditions.get('backend', 'sim')} run {run.id}",
        notes=f"campaign {run.campaign_id}, index {run.index_in_campaign}",
        controller=controller,
        name=bundle_name(run),
        sensor_extra=(
            {}
            if cal.fit_force_range_n() is None
            else {FORCE_RANGE_KEY: list(cal.fit_force_range_n())}
        ),
    )


def _stored_bundle(session: Session, run: Run, stored: Mapping[str, Any]) -> RunBundle:
    robot_cols = list(stored["robot_columns"])
    robot: dict[str, np.ndarray] = {}
    t_robot = None
    for col in robot_cols:
        if col == TIMESTAMP:
            continue
        t_robot, robot[col] = _load(session, run.id, f"robot.{col}")
    assert t_robot is not None
    robot = {TIMESTAMP: t_robot, **robot}
    st, raw = _load(session, run.id, SENSOR_RAW)
    sensor_extra = {
        col: _load(session, run.id, f"sensor.{col}")[1] for col in stored.get("sensor_extra", [])
    }
    controller = None
    ctrl_cols = stored.get("controller_columns")
    if ctrl_cols:
        controller = {}
        t_ctrl = None
        for col in ctrl_cols:
            if col != TIMESTAMP:
                t_ctrl, controller[col] = _load(session, run.id, f"controller.{col}")
        controller = {TIMESTAMP: t_ctrl, **controller}
        controller = {c: controller[c] for c in ctrl_cols}
    return RunBundle(
        meta=meta_from_dict(stored["meta"]),
        robot={c: robot[c] for c in robot_cols},
        robot_columns=robot_cols,
        sensor_t_s=st,
        sensor_raw=np.asarray(raw, dtype=np.int64),
        controller=controller,
        name=str(stored.get("name", "")),
        sensor_extra=sensor_extra,
    )


def bundle_channels(bundle: RunBundle) -> dict[str, ChannelData]:
    """Every column of a bundle as a channel (``<file>.<column>``, see the module docstring)."""
    t = np.asarray(bundle.t_s, dtype=np.float64)
    j = bundle.meta.n_joints
    units = {**dict.fromkeys(q_columns(j), "rad"), **dict.fromkeys(qd_columns(j), "rad/s")}
    units.update(dict.fromkeys(current_columns(j), "A"))
    out: dict[str, ChannelData] = {}
    for col in bundle.robot_columns:
        if col != TIMESTAMP:
            out[f"robot.{col}"] = (t, np.asarray(bundle.robot[col]), units.get(col, ""))
    st = np.asarray(bundle.sensor_t_s, dtype=np.float64)
    out[SENSOR_RAW] = (st, np.asarray(bundle.sensor_raw, dtype=np.int64), "counts")
    for col, values in bundle.sensor_extra.items():
        out[f"sensor.{col}"] = (st, np.asarray(values), "")
    if bundle.controller is not None:
        ct = np.asarray(bundle.controller[TIMESTAMP], dtype=np.float64)
        ctrl_units = {
            "current_meas_a": "A",
            "current_filtered_a": "A",
            "v_pred_deg_s": "deg/s",
            "v_cmd_deg_s": "deg/s",
        }
        for col, values in bundle.controller.items():
            if col != TIMESTAMP:
                out[f"controller.{col}"] = (ct, np.asarray(values), ctrl_units.get(col, ""))
    return out


def bundle_spec(bundle: RunBundle, *, source_file: str) -> RunSpec:
    """The run specification of an uploaded bundle (keeps ``run.json`` for the round trip)."""
    m = bundle.meta
    stored = {
        "meta": meta_to_dict(m),
        "robot_columns": list(bundle.robot_columns),
        "sensor_extra": list(bundle.sensor_extra),
        "controller_columns": None if bundle.controller is None else list(bundle.controller),
        "name": bundle.name,
        "file": source_file,
    }
    conditions = {
        "phase": "main",
        "backend": "upload",
        "stop_signal": m.stop_signal,
        "stop_current_a": m.stop_current_a,
        "median_window": m.median_window,
        "cycle_s": m.cycle_s,
        "pose_deg": list(m.pose_deg),
        "sensor_rate_hz": m.rate_hz,
        "calibration": {
            "name": "bundle",
            "force_fit": list(m.force_fit),
            "deformation_fit": list(m.deformation_fit),
            "source": f"run.json of {source_file}",
            **(
                {"force_range_n": list(rng)}
                if (rng := _force_range(m.sensor_extra.get(FORCE_RANGE_KEY)))
                else {}
            ),
        },
        "bundle": stored,
    }
    return RunSpec(
        speed_deg_s=m.speed_deg_s,
        drift_ma_s=m.drift_ma_s,
        compensation=m.compensation,
        conditions=conditions,
    )


def bundle_recording(bundle: RunBundle, run_like: RunSpec) -> RunRecording:
    """A :class:`RunRecording` of an uploaded bundle (for its metrics and verdict)."""
    t_abs = np.asarray(bundle.t_s, dtype=float)
    t0 = float(t_abs[0])
    t = t_abs - t0
    current = bundle.current_a(0)
    ctrl = bundle.controller
    if ctrl is not None and len(ctrl[TIMESTAMP]) == len(t):
        meas = np.asarray(ctrl["current_meas_a"], float)
        filt = np.asarray(ctrl["current_filtered_a"], float)
        vpred = np.asarray(ctrl["v_pred_deg_s"], float) / _DEG_PER_RAD
        vcmd = np.asarray(ctrl["v_cmd_deg_s"], float) / _DEG_PER_RAD
    else:
        meas = current - bundle.meta.drift_ma_s * 1e-3 * t
        filt = causal_median(meas, bundle.meta.median_window)
        vpred = np.full_like(t, np.nan)
        vcmd = bundle.qd_rad_s(0)
    stop = bundle.meta.stop_time_s
    cal = DeviceCalibration(
        name="bundle",
        force_fit=LinearFit(
            *bundle.meta.force_fit,
            covariance=_covariance(bundle.meta.sensor_extra.get(COVARIANCE_KEY)),
        ),
        deformation_fit=LinearFit(*bundle.meta.deformation_fit),
        force_range_n=_force_range(bundle.meta.sensor_extra.get(FORCE_RANGE_KEY)),
    )
    return RunRecording(
        t_s=t,
        q_rad=bundle.q_rad(0),
        qd_rad_s=bundle.qd_rad_s(0),
        current_raw_a=current,
        current_meas_a=meas,
        current_filt_a=filt,
        v_pred_rad_s=vpred,
        v_cmd_rad_s=vcmd,
        sensor_t_s=np.asarray(bundle.sensor_t_s, float) - t0,
        sensor_raw=np.asarray(bundle.sensor_raw, dtype=np.int64),
        stop_time_s=float("nan") if stop is None else float(stop) - t0,
        calibration=cal,
        conditions=dict(run_like.conditions),
    )
