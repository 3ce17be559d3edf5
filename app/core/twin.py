"""The batched collision twin: N closed-loop runs of the paper's experiment in one call.

One call advances every run together at the physics step (≤ 1 ms) with per-run parameters
(arrays over runs). Each robot cycle (10 ms) the robot stream is sampled (q, q̇, raw current with
white noise), and the shared :class:`~app.core.control.BatchedController` injects drift, median-
filters, applies the stop rule and, where enabled, the NN + PID compensator. The biofidelic sensor
is sampled at 250 Hz. Deterministic given ``seed``: run ``i`` draws its noise from its own
generator ``default_rng([seed, i])``, so a run's result does not depend on its batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import physics
from .calibration import DeviceCalibration
from .control import BatchedController, DriftObserver, PIDGains, VelocityPredictor
from .effects import Effect, EffectStack
from .params import PlantParams, twin_device_calibration
from .recording import BatchResult
from .units import deg_to_rad, ma_per_s_to_a_per_s


@dataclass(frozen=True)
class Conditions:
    """Test conditions of a batch. Per-run fields are arrays (or scalars broadcast to all runs).

    Per run: ``speed_rad_s`` (set speed), ``drift_a_per_s`` (injected drift rate, readings drift
    low), ``compensation``, ``stop_threshold_a``, ``stop_on_filtered`` (False: the measured
    reading). Batch-wide: ``median_window`` (samples), ``cycle_s``, ``duration_s``,
    ``physics_dt_s``, ``sensor_rate_hz``, ``q0_rad`` (joint-1 start angle).
    """

    speed_rad_s: float | np.ndarray
    drift_a_per_s: float | np.ndarray = 0.0
    compensation: bool | np.ndarray = False
    stop_threshold_a: float | np.ndarray = 1.75
    stop_on_filtered: bool | np.ndarray = False
    median_window: int = 40
    cycle_s: float = 0.01
    duration_s: float = 12.0
    physics_dt_s: float = 0.001
    sensor_rate_hz: float = 250.0
    q0_rad: float = 0.0

    @classmethod
    def paper_units(
        cls, speed_deg_s, drift_ma_s=0.0, compensation=False, stop_signal: str = "measured", **kw
    ) -> Conditions:
        """Build from the paper's units: speed in °/s, drift in mA/s."""
        if stop_signal not in ("measured", "filtered"):
            raise ValueError(f"stop_signal must be 'measured' or 'filtered', got {stop_signal!r}")
        return cls(
            speed_rad_s=deg_to_rad(np.asarray(speed_deg_s, float)),
            drift_a_per_s=ma_per_s_to_a_per_s(np.asarray(drift_ma_s, float)),
            compensation=np.asarray(compensation, bool),
            stop_on_filtered=stop_signal == "filtered",
            **kw,
        )

    def n_runs(self) -> int:
        sizes = {
            np.size(v)
            for v in (
                self.speed_rad_s,
                self.drift_a_per_s,
                self.compensation,
                self.stop_threshold_a,
                self.stop_on_filtered,
            )
        }
        sizes.discard(1)
        if len(sizes) > 1:
            raise ValueError(f"per-run condition arrays have different lengths: {sorted(sizes)}")
        return sizes.pop() if sizes else 1

    def steps(self) -> tuple[int, int, int]:
        """(physics steps, physics steps per robot cycle, physics steps per sensor sample)."""
        per_cycle = self.cycle_s / self.physics_dt_s
        per_sensor = 1.0 / (self.sensor_rate_hz * self.physics_dt_s)
        for name, value in (("cycle_s", per_cycle), ("sensor period", per_sensor)):
            if abs(value - round(value)) > 1e-9 or round(value) < 1:
                raise ValueError(f"{name} must be a whole number of physics steps, got {value}")
        if self.physics_dt_s > 1e-3:
            raise ValueError(f"physics_dt_s must be ≤ 1 ms, got {self.physics_dt_s}")
        n_cycles = round(self.duration_s / self.cycle_s)
        return n_cycles * round(per_cycle), round(per_cycle), round(per_sensor)


def simulate(
    plant: PlantParams,
    conditions: Conditions,
    *,
    seed: int,
    gains: PIDGains | None = None,
    predictor: VelocityPredictor | None = None,
    observer: DriftObserver | None = None,
    effects: Sequence[Effect] = (),
    calibration: DeviceCalibration | None = None,
    record: bool = True,
    stream_ids: Sequence[int] | None = None,
) -> BatchResult:
    """Simulate every run of ``conditions`` with ``plant`` (broadcast over runs).

    ``record=False`` keeps only per-run summaries (stop time, final state, forces) for
    large sweeps; otherwise the full robot and sensor streams are returned. ``stream_ids``
    names each run's noise stream (default ``0..n−1``): run ``j`` draws from
    ``default_rng([seed, stream_ids[j]])``. ``observer``: compensated runs use the
    ``drift-observer`` variant instead of the NN + PID (see :mod:`app.core.control`).
    """
    n = conditions.n_runs()
    p = plant.broadcast(n)
    n_steps, per_cycle, per_sensor = conditions.steps()
    dt = conditions.physics_dt_s
    n_cycles = n_steps // per_cycle
    n_sensor = (n_steps + per_sensor - 1) // per_sensor
    stack = EffectStack(list(effects))
    stack.bind(n)

    ids = list(range(n)) if stream_ids is None else [int(i) for i in stream_ids]
    if len(ids) != n:
        raise ValueError(f"stream_ids has {len(ids)} entries for {n} runs")
    rngs = [np.random.default_rng([seed, i]) for i in ids]
    z_current = np.stack([g.standard_normal(n_cycles) for g in rngs])
    i_noise = p.current_noise_a[:, None] * z_current
    # the sensor's noise comes after the current's in each run's stream; an unrecorded batch
    # keeps no sensor counts, so it draws none
    c_noise = None
    if record:
        z_sensor = np.stack([g.standard_normal(n_sensor) for g in rngs])
        c_noise = p.sensor_noise_counts[:, None] * z_sensor

    speed = np.broadcast_to(np.asarray(conditions.speed_rad_s, float), (n,))
    ctrl = BatchedController(
        n,
        cycle_s=conditions.cycle_s,
        speed_set_rad_s=speed,
        drift_a_per_s=conditions.drift_a_per_s,
        compensation=conditions.compensation,
        stop_threshold_a=conditions.stop_threshold_a,
        stop_on_filtered=conditions.stop_on_filtered,
        median_window=conditions.median_window,
        gains=gains or PIDGains(),
        predictor=predictor,
        observer=observer,
        filter_all=record,
    )
    stop_delay = np.broadcast_to(np.asarray(stack.stop_delay_s(), float), (n,))

    rec = _Recorder(n, n_cycles, n_sensor, record)
    q = np.full(n, float(conditions.q0_rad))
    qd = np.zeros(n)
    qdd = np.zeros(n)
    x_prev = np.zeros(n)
    v_cmd = speed.copy()
    has_effects = bool(stack)
    no_force = np.zeros(n)
    no_force.flags.writeable = False  # shared between steps: never written

    for k in range(n_steps):
        t = k * dt
        x = physics.indentation_m(q, p.contact_angle_rad, p.lever_arm_m)
        # before any run touches the surrogate every force is exactly 0: skip the exponential
        force = (
            physics.surrogate_force_n(x, p.stiffness_a_n, p.stiffness_b_per_m)
            if x.any()
            else no_force
        )
        if has_effects:
            force = stack.contact_force_n(force, x, (x - x_prev) / dt, dt)
        x_prev = x
        if k % per_cycle == 0:
            c = k // per_cycle
            torque_f = physics.friction_torque_nm(
                qd,
                p.coulomb_friction_nm,
                p.viscous_friction_nm_s_per_rad,
                p.identified_friction_scale,
            )
            if has_effects:
                torque_f = torque_f + stack.joint_torque_nm(q, qd)
            current = physics.motor_current_a(
                p.inertia_kg_m2, qdd, torque_f, p.lever_arm_m, force, p.torque_constant_nm_per_a
            )
            if has_effects:
                current = current + stack.current_offset_a(t)
            current_raw = current + i_noise[:, c]
            out = ctrl.step(t, q, qd, current_raw)
            # a stop acts through braking: until braking starts (a stop latency) the joint
            # follows the last command it had
            v_cmd = np.where(ctrl.stopped, v_cmd, out["v_cmd_rad_s"])
            rec.robot(c, t, q, qd, current_raw, out)
        braking = ctrl.stopped & (t >= ctrl.stop_time_s + stop_delay - 1e-12)
        if k % per_sensor == 0:
            f_sensor = stack.sensor_force_n(force, dt * per_sensor) if has_effects else force
            raw = None
            if c_noise is not None:
                counts = physics.sensor_counts(
                    f_sensor, p.sensor_baseline_counts, p.sensor_gain_counts_per_n
                )
                raw = physics.quantise_counts(counts + c_noise[:, k // per_sensor])
            rec.sensor(k // per_sensor, t, raw, force)
        qdd = physics.servo_acceleration_rad_s2(
            qd, v_cmd, p.servo_time_constant_s, p.servo_accel_limit_rad_s2
        )
        if braking.any():
            qdd = np.where(
                braking, physics.braking_acceleration_rad_s2(qd, p.stop_decel_rad_s2, dt), qdd
            )
        qd = qd + qdd * dt
        q = q + qd * dt

    return rec.result(
        conditions=conditions,
        plant=p,
        stop_time_s=ctrl.stop_time_s.copy(),
        calibration=calibration or twin_device_calibration(p.run(0)),
        final_q_rad=q,
        effects=[e.effect_id for e in stack.effects],
        seed=seed,
    )


class _Recorder:
    """Preallocated per-channel arrays (runs × samples)."""

    ROBOT = (
        "q_rad",
        "qd_rad_s",
        "current_raw_a",
        "current_meas_a",
        "current_filt_a",
        "v_pred_rad_s",
        "v_cmd_rad_s",
    )

    def __init__(self, n: int, n_cycles: int, n_sensor: int, record: bool):
        self.record = record
        self.t_s = np.zeros(n_cycles)
        self.sensor_t_s = np.zeros(n_sensor)
        self.peak_force_n = np.zeros(n)
        self.last_force_n = np.zeros(n)
        self.channels: dict[str, np.ndarray] = {}
        if record:
            self.channels = {name: np.zeros((n, n_cycles)) for name in self.ROBOT}
            self.sensor_raw = np.zeros((n, n_sensor), np.int64)
            self.force_true_n = np.zeros((n, n_sensor))

    def robot(self, c, t, q, qd, current_raw, out):
        self.t_s[c] = t
        if not self.record:
            return
        ch = self.channels
        ch["q_rad"][:, c] = q
        ch["qd_rad_s"][:, c] = qd
        ch["current_raw_a"][:, c] = current_raw
        ch["current_meas_a"][:, c] = out["current_meas_a"]
        ch["current_filt_a"][:, c] = out["current_filt_a"]
        ch["v_pred_rad_s"][:, c] = out["v_pred_rad_s"]
        ch["v_cmd_rad_s"][:, c] = out["v_cmd_rad_s"]

    def sensor(self, s, t, raw, force):
        self.sensor_t_s[s] = t
        np.maximum(self.peak_force_n, force, out=self.peak_force_n)
        self.last_force_n = force
        if self.record:
            self.sensor_raw[:, s] = raw
            self.force_true_n[:, s] = force

    def result(self, **kw) -> BatchResult:
        return BatchResult(
            t_s=self.t_s,
            sensor_t_s=self.sensor_t_s,
            channels=self.channels,
            sensor_raw=self.sensor_raw if self.record else None,
            force_true_n=self.force_true_n if self.record else None,
            peak_force_true_n=self.peak_force_n,
            final_force_true_n=np.array(self.last_force_n),  # may be the shared zeros
            **kw,
        )
