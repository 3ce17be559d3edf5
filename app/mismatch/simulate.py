"""Simulating a case (several runs) with the twin and exporting it as recording bundles."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..bundles import RunBundle, bundle_from_arrays
from ..core.control import PIDGains, VelocityPredictor
from ..core.effects import Effect
from ..core.geometry import PAPER_POSE_DEG
from ..core.params import PlantParams, twin_device_calibration
from ..core.twin import Conditions, simulate
from ..core.units import deg_to_rad, rad_to_deg

#: Joint-1 travel before contact in the generated runs (°): a few seconds at 2 °/s.
APPROACH_DEG = 5.0
HOLD_S = 4.0


def case_duration_s(speeds_deg_s: Sequence[float], hold_s: float = HOLD_S) -> float:
    """Approach at the slowest speed + loading margin + hold, rounded up to 10 ms."""
    approach = APPROACH_DEG / min(speeds_deg_s)
    return float(np.ceil((approach + 1.5 + hold_s) * 100) / 100)


def simulate_case(
    plant: PlantParams,
    speeds_deg_s: Sequence[float],
    drifts_ma_s: Sequence[float],
    *,
    seed: int,
    effects: Sequence[Effect] = (),
    stop_current_a: float = 1.75,
    hold_s: float = HOLD_S,
    name_prefix: str = "run",
    compensation: Sequence[bool] | None = None,
    predictor: VelocityPredictor | None = None,
    gains: PIDGains | None = None,
    sensor_clock_offset_s: float = 0.0,
    sensor_jitter_s: float = 0.0,
    position_noise_rad: float = 0.0,
) -> list[RunBundle]:
    """Run the twin (stop on the measured current; no compensation unless ``compensation``
    says so per run, with ``predictor`` and ``gains``) and export each run.

    ``plant`` holds scalars (one plant for the case); runs start ``APPROACH_DEG`` before the
    contact angle. Effects are applied in the given order (contact effects: joint compliance
    first). The bundles carry no trace of the effects (source/notes say only "twin").

    What a lab's recording adds and does not state: ``sensor_clock_offset_s`` (the sensor's
    timestamps run this far ahead of the robot clock: the sample taken at robot time t is
    stamped t + offset), ``sensor_jitter_s`` (1 σ white jitter of those stamps) and
    ``position_noise_rad`` (1 σ white encoder noise on joint 1's q), drawn from the run's own
    substream of ``seed``.
    """
    n = len(speeds_deg_s)
    qc = float(np.asarray(plant.contact_angle_rad))
    q0 = qc - float(deg_to_rad(APPROACH_DEG))
    cond = Conditions.paper_units(
        np.asarray(speeds_deg_s, float),
        np.asarray(drifts_ma_s, float),
        compensation=np.zeros(n, bool) if compensation is None else np.asarray(compensation, bool),
        stop_threshold_a=stop_current_a,
        duration_s=case_duration_s(speeds_deg_s, hold_s),
        q0_rad=q0,
    )
    batch = simulate(
        plant, cond, seed=seed, effects=list(effects), predictor=predictor, gains=gains
    )
    cal = twin_device_calibration(plant)
    pose = (float(rad_to_deg(q0)), *PAPER_POSE_DEG[1:])
    other_q = deg_to_rad(np.asarray(PAPER_POSE_DEG[1:], float))
    bundles = []
    for i in range(n):
        run = batch.run(i)
        m = run.t_s.size
        g = np.random.default_rng([seed, 7919, i])
        q1 = run.q_rad + position_noise_rad * g.standard_normal(m)
        sensor_t = run.sensor_t_s + sensor_clock_offset_s
        if sensor_jitter_s > 0:
            sensor_t = sensor_t + sensor_jitter_s * g.standard_normal(sensor_t.size)
        q = np.column_stack([q1, np.tile(other_q, (m, 1))])
        zeros = np.zeros((m, 5))
        stop = None if np.isnan(run.stop_time_s) else float(run.stop_time_s)
        bundles.append(
            bundle_from_arrays(
                t_s=run.t_s,
                q=q,
                qd=np.column_stack([run.qd_rad_s, zeros]),
                current=np.column_stack([run.current_raw_a, zeros]),
                sensor_t_s=sensor_t,
                sensor_raw=run.sensor_raw,
                speed_deg_s=float(speeds_deg_s[i]),
                drift_ma_s=float(drifts_ma_s[i]),
                compensation=bool(cond.compensation[i]),
                stop_current_a=stop_current_a,
                stop_signal="measured",
                median_window=40,
                cycle_s=0.01,
                pose_deg=pose,
                rate_hz=250.0,
                force_fit=cal.force_fit.as_list(),
                deformation_fit=cal.deformation_fit.as_list(),
                stop_time_s=stop,
                source="twin",
                controller={
                    "timestamp": run.t_s,
                    "current_meas_a": run.current_meas_a,
                    "current_filtered_a": run.current_filt_a,
                    "v_pred_deg_s": np.nan_to_num(rad_to_deg(run.v_pred_rad_s)),
                    "v_cmd_deg_s": rad_to_deg(run.v_cmd_rad_s),
                },
                name=f"{name_prefix}{i:02d}",
            )
        )
    return bundles
