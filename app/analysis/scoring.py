"""Metrics and verdict of one recording (pure: recording in, JSON-ready dicts out), and the
:class:`RunResult` that carries them with the run's spec and recording — what the CLI's
campaigns (:mod:`app.assessment`), the job system's runs (:mod:`app.jobs.runner`) and uploaded
recordings (:mod:`app.services.imports`) all make with :func:`judge_run`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.analysis.iso15066 import DEFAULT_REGION, LIMIT_TABLE, get_region
from app.analysis.metrics import MetricSettings, run_metrics
from app.analysis.uncertainty import assess, measurement_budget
from app.analysis.validity import check_validity, judged_verdict
from app.analysis.verdict import verdict
from app.core.params import PlantParams
from app.core.recording import RunRecording


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


#: What a force-only device (the capacitive surrogate; no pressure film) lets a verdict assess.
FORCE_ONLY = {
    "force": True,
    "pressure": False,
    "note": "pressure not assessed: force-only measuring device (no pressure film)",
}
PRESSURE_TOO = {"force": True, "pressure": True, "note": "force and pressure measured"}

#: The scorer's stop reasons for a run without an executor's own (sim, upload).
STOPPED_BY_RULE = "current above stop threshold"
NOT_STOPPED = "no stop before run end"


def score_recording(
    rec: RunRecording,
    *,
    body_region: str | None,
    lever_arm_m: float | None = None,
    stop_reason: str | None = None,
    drift_a_per_s: float | None = None,
    measures_pressure: bool = False,
) -> dict[str, Any]:
    """``{"metrics", "verdict", "validity", "stop_time_s", "stop_reason"}`` of one run (NaN →
    null).

    The verdict is routed through the run's validity (:mod:`app.analysis.validity`): an invalid
    run's verdict is ``invalid`` with its reasons, never pass or fail. A valid run's label
    carries its measurement uncertainty (:mod:`app.analysis.uncertainty`: calibration and
    sensor noise here; a campaign adds the repeatability of its repeated runs when it is
    done): ``pass``, ``fail`` or ``inconclusive``. ``stop_reason``: the
    recorded one (an executor's id), else the stop rule if the run stopped. ``drift_a_per_s``:
    the commanded drift (default ``rec.conditions["drift_a_per_s"]``). The verdict names the
    limit table and what was assessed (force only unless ``measures_pressure``).
    """
    lever = float(np.asarray(PlantParams().lever_arm_m)) if lever_arm_m is None else lever_arm_m
    m = run_metrics(rec, lever_arm_m=lever)
    region = get_region(body_region or DEFAULT_REGION)
    contact = None if math.isnan(m.contact_time_s) else m.contact_time_s
    v = verdict(rec.sensor_t_s, rec.force_n, contact, m.steady_state_force_n, region)
    stopped = bool(np.isfinite(rec.stop_time_s))
    if drift_a_per_s is None and "drift_a_per_s" in rec.conditions:
        drift_a_per_s = float(rec.conditions["drift_a_per_s"])
    validity = check_validity(
        t_s=rec.t_s,
        sensor_t_s=rec.sensor_t_s,
        sensor_raw=rec.sensor_raw,
        force_n=rec.force_n,
        stop_time_s=rec.stop_time_s,
        stop_reason=stop_reason,
        current_raw_a=rec.current_raw_a,
        current_meas_a=rec.current_meas_a,
        drift_a_per_s=drift_a_per_s,
        force_range_n=rec.calibration.fit_force_range_n(),
    ).to_dict()
    metrics = {**m.to_dict(), "run_duration_s": float(rec.t_s[-1])}
    judged = {
        **v.to_dict(),
        "limit_table": dict(LIMIT_TABLE),
        "assessed": dict(PRESSURE_TOO if measures_pressure else FORCE_ONLY),
    }
    st = np.asarray(rec.sensor_t_s, float)
    budget = measurement_budget(
        sensor_t_s=st,
        force_n=rec.force_n,
        settle_mask=st >= st[-1] - MetricSettings().settle_window_s,
        steady_state_force_n=v.quasi_static_force_n,
        peak_transient_force_n=v.peak_transient_force_n,
        calibration=rec.calibration,
    )
    judged["uncertainty_budget"] = budget
    judged["uncertainty"] = assess(judged, budget)
    judged = judged_verdict(judged, validity)
    if stop_reason is None:
        stop_reason = STOPPED_BY_RULE if stopped else NOT_STOPPED
    return {
        "metrics": _json_safe(metrics),
        "verdict": _json_safe(judged),
        "validity": _json_safe(validity),
        "stop_time_s": float(rec.stop_time_s) if stopped else None,
        "stop_reason": stop_reason,
    }


@dataclass(frozen=True)
class RunResult:
    """One run judged (pure): ``spec`` what was asked (an :class:`app.campaigns.RunSpec`, a
    stored run's spec, an uploaded bundle's), ``recording`` what was recorded, ``metrics`` /
    ``validity`` / ``verdict`` what it means (JSON-ready, NaN → null), and how it stopped."""

    spec: Any
    recording: RunRecording
    metrics: dict[str, Any]
    validity: dict[str, Any]
    verdict: dict[str, Any]
    stop_time_s: float | None
    stop_reason: str

    @property
    def label(self) -> str:
        """The verdict's label (pass, fail, inconclusive, invalid)."""
        return str(self.verdict.get("label"))

    def scored(self) -> dict[str, Any]:
        """The :func:`score_recording` dict (what the store and the CLI's tables take)."""
        return {
            "metrics": self.metrics,
            "verdict": self.verdict,
            "validity": self.validity,
            "stop_time_s": self.stop_time_s,
            "stop_reason": self.stop_reason,
        }


def judge_run(spec: Any, rec: RunRecording, **scoring: Any) -> RunResult:
    """:func:`score_recording` of ``rec`` (its keyword arguments in ``scoring``) as a
    :class:`RunResult` with ``spec``."""
    return RunResult(spec=spec, recording=rec, **score_recording(rec, **scoring))
