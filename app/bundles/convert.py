"""A twin :class:`~app.core.recording.RunRecording` as a ``driftguard-run/1`` bundle.

The twin simulates joint 1 only: joints 2–6 are written at the pose's fixed angles with zero
speed and current, as a recording of the paper's test would show them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.geometry import PAPER_POSE_DEG
from ..core.recording import RunRecording
from ..core.units import deg_to_rad, rad_to_deg
from .format import RunBundle, bundle_from_arrays


def recording_to_bundle(
    rec: RunRecording,
    *,
    q0_deg: float = 0.0,
    pose_deg: Sequence[float] = PAPER_POSE_DEG,
    sensor_rate_hz: float = 250.0,
    body_region: str = "",
    source: str = "twin",
    notes: str = "",
    name: str = "",
) -> RunBundle:
    """Export one twin run; ``rec.conditions`` supplies the run.json test conditions.

    ``q0_deg``: joint-1 angle at the start (°); ``pose_deg``: joints 2–6 are taken from it.
    ``v_pred_deg_s`` is NaN where compensation is off (no prediction was made).
    """
    c = rec.conditions
    n = rec.t_s.size
    others = np.asarray(deg_to_rad(np.asarray(pose_deg[1:], float)))
    zeros = np.zeros((n, 5))
    stop = None if np.isnan(rec.stop_time_s) else float(rec.stop_time_s)
    cal = rec.calibration
    return bundle_from_arrays(
        t_s=rec.t_s,
        q=np.column_stack([rec.q_rad, np.tile(others, (n, 1))]),
        qd=np.column_stack([rec.qd_rad_s, zeros]),
        current=np.column_stack([rec.current_raw_a, zeros]),
        sensor_t_s=rec.sensor_t_s,
        sensor_raw=rec.sensor_raw,
        speed_deg_s=float(rad_to_deg(c["speed_rad_s"])),
        drift_ma_s=1e3 * float(c["drift_a_per_s"]),
        compensation=bool(c["compensation"]),
        stop_current_a=float(c["stop_threshold_a"]),
        stop_signal=str(c["stop_signal"]),
        median_window=int(c["median_window"]),
        cycle_s=float(c["cycle_s"]),
        pose_deg=(float(q0_deg), *(float(v) for v in pose_deg[1:])),
        rate_hz=sensor_rate_hz,
        force_fit=cal.force_fit.as_list(),
        deformation_fit=cal.deformation_fit.as_list(),
        stop_time_s=stop,
        body_region=body_region,
        source=source,
        notes=notes,
        controller={
            "timestamp": rec.t_s,
            "current_meas_a": rec.current_meas_a,
            "current_filtered_a": rec.current_filt_a,
            "v_pred_deg_s": rad_to_deg(rec.v_pred_rad_s),
            "v_cmd_deg_s": rad_to_deg(rec.v_cmd_rad_s),
        },
        name=name,
        sensor_extra={
            **(
                {} if (rng := cal.fit_force_range_n()) is None else {"force_fit_range_n": list(rng)}
            ),
            **(
                {}
                if cal.force_fit.covariance is None
                else {"force_fit_covariance": [list(r) for r in cal.force_fit.covariance]}
            ),
        },
    )
