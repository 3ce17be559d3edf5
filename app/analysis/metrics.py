"""Per-run metrics of a collision test, computed from what a lab records.

Inputs are the robot stream (q, current) and the biofidelic sensor's counts converted through
the device calibration — never the twin's hidden truth — so the same code scores a simulated run
and a real recording.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..core.recording import RunRecording
from .validity import CONTACT_THRESHOLD_N


@dataclass(frozen=True)
class MetricSettings:
    """Settings that every report states.

    ``contact_force_n``: sensor force (N) that marks first contact. ``settle_window_s``: the
    steady state is the mean over the last this many seconds of the run, once the joint is at
    rest. ``rest_speed_rad_s``: |q̇| below this counts as at rest.
    """

    contact_force_n: float = 2.0
    settle_window_s: float = 1.0
    rest_speed_rad_s: float = 1e-4


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run (SI unless the name says mm).

    Times in s from run start; ``travel_after_stop_rad``/``_mm`` is the joint travel from the
    stop command to rest (mm of arc at the contact lever arm when known, else NaN);
    ``force_overshoot_n`` is the peak sensor force after the stop command minus the force at the
    stop command. ``steady_state_deformation_mm`` is the deformation from contact (see
    :meth:`app.core.calibration.DeviceCalibration.deformation_mm`): 0 mm for a run whose force
    never exceeds the contact threshold (:data:`app.analysis.validity.CONTACT_THRESHOLD_N`).
    """

    contact_time_s: float
    stop_time_s: float
    stopped: bool
    at_rest: bool
    travel_after_stop_rad: float
    travel_after_stop_mm: float
    force_at_stop_n: float
    force_overshoot_n: float
    peak_force_n: float
    steady_state_force_n: float
    steady_state_deformation_mm: float
    steady_state_current_a: float
    steady_state_current_filtered_a: float

    def to_dict(self) -> dict:
        return {
            k: (None if isinstance(v, float) and np.isnan(v) else v)
            for k, v in asdict(self).items()
        }


def run_metrics(
    rec: RunRecording, settings: MetricSettings | None = None, lever_arm_m: float = float("nan")
) -> RunMetrics:
    """Compute :class:`RunMetrics` for one recording."""
    s = settings or MetricSettings()
    force = rec.force_n
    deformation = rec.deformation_mm
    st = rec.sensor_t_s
    contact_idx = np.flatnonzero(force > s.contact_force_n)
    contact_time = float(st[contact_idx[0]]) if contact_idx.size else float("nan")

    stop_time = float(rec.stop_time_s)
    stopped = bool(np.isfinite(stop_time))
    t_end = float(rec.t_s[-1])
    window_robot = rec.t_s >= t_end - s.settle_window_s
    window_sensor = st >= st[-1] - s.settle_window_s
    at_rest = bool(np.all(np.abs(rec.qd_rad_s[window_robot]) < s.rest_speed_rad_s))

    if stopped:
        k_stop = int(np.searchsorted(rec.t_s, stop_time))
        travel = float(rec.q_rad[-1] - rec.q_rad[min(k_stop, len(rec.q_rad) - 1)])
        force_at_stop = float(np.interp(stop_time, st, force))
        after = st >= stop_time
        overshoot = float(force[after].max() - force_at_stop) if after.any() else float("nan")
    else:
        travel = force_at_stop = overshoot = float("nan")
    in_contact = bool(force.size) and float(force.max()) > CONTACT_THRESHOLD_N
    ss_deformation = float(deformation[window_sensor].mean()) if in_contact else 0.0

    return RunMetrics(
        contact_time_s=contact_time,
        stop_time_s=stop_time,
        stopped=stopped,
        at_rest=at_rest,
        travel_after_stop_rad=travel,
        travel_after_stop_mm=travel * lever_arm_m * 1e3,
        force_at_stop_n=force_at_stop,
        force_overshoot_n=overshoot,
        peak_force_n=float(force.max()),
        steady_state_force_n=float(force[window_sensor].mean()),
        steady_state_deformation_mm=ss_deformation,
        steady_state_current_a=float(rec.current_meas_a[window_robot].mean()),
        steady_state_current_filtered_a=float(rec.current_filt_a[window_robot].mean()),
    )
