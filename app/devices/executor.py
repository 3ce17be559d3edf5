"""The run executor: one collision test run against a robot + sensor pair, in real time.

Each robot cycle (paced by the robot's state stream) the executor

1. reads the state (``timeout`` = 3 cycles after the previous one arrived);
2. runs the fail-safe checks: robot/safety mode normal, q inside the window, operator STOP,
   sensor stream alive;
3. steps :class:`app.core.control.BatchedController` with ``n_runs = 1`` — the same code the
   batched twin uses: drift injection, median filter, stop rule, NN + PID compensator;
4. sends the speed command (``speedj`` with ``t`` = 3 cycles; the driver clamps it and reports
   what it sent) or, once stopped, ``stopj``;
5. records the cycle (timestamps, q, q̇, raw current, measured, filtered, v_pred, v_cmd, what
   was sent, processing time) and drains the sensor stream.

After the current-threshold stop it keeps recording the hold for ``hold_s`` while commanding
``stopj``, then ends. A fail-safe stop (``stop_reason`` ``state_timeout``, ``connection_lost``,
``protective_stop``, ``q_window``, ``bad_command``, ``sensor_stalled``, ``operator_stop``,
``max_duration``, ``clock_jump``) commands ``stopj`` at ``fault_decel_rad_s2`` at once and
records on for ``after_fault_record_s`` (when state still arrives); every run keeps all its
data.

Timing: a *deadline miss* is a cycle whose processing (state arrival → command sent) took longer
than the cycle, or a robot state that never reached the loop (a gap in the robot's timestamps).
Jitter is the deviation of the state inter-arrival time (host clock) from the cycle.

Clock: the run's time is the robot's timestamp (the controller's integrator and the velocity
net's time input run on it). A timestamp that does not advance, or advances more than
:data:`CLOCK_JUMP_TOLERANCE_S` beyond the host time that passed between the two states, is a
``clock_jump``: the time inputs can no longer be trusted, so the run stops. (Late or bunched
packages move the host gap, not the robot's: they never trip it.)
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.bundles import RunBundle, bundle_from_arrays
from app.campaigns import RunSpec
from app.core.calibration import DeviceCalibration
from app.core.conditions import RunConditions
from app.core.control import BatchedController, PIDGains, VelocityPredictor
from app.core.params import PlantParams, twin_device_calibration
from app.core.recording import RunRecording
from app.core.units import deg_to_rad, ma_per_s_to_a_per_s, rad_to_deg

from .base import (
    BadCommandError,
    DeviceError,
    ForceSensor,
    Robot,
    StateTimeoutError,
)
from .realtime import realtime_loop

log = logging.getLogger(__name__)

STOP_REASONS = (
    "current_threshold",
    "state_timeout",
    "connection_lost",
    "protective_stop",
    "q_window",
    "bad_command",
    "sensor_stalled",
    "operator_stop",
    "max_duration",
    "clock_jump",
)
"""Values of :attr:`ExecutorResult.stop_reason` (None: the run ended without a stop)."""

#: How far (s) the robot's timestamps may run ahead of the host time that passed between two
#: states before the run stops as ``clock_jump`` (6 CB3 cycles; packages a slow host reads in a
#: bunch run ahead by at most a cycle each).
CLOCK_JUMP_TOLERANCE_S = 0.05

ControllerFactory = Callable[
    [RunSpec, float, VelocityPredictor | None, PIDGains | None], BatchedController
]
StopSignal = threading.Event | Callable[[], bool]


def default_controller_factory(
    spec: RunSpec, cycle_s: float, predictor: VelocityPredictor | None, gains: PIDGains | None
) -> BatchedController:
    """The twin's controller for one run of ``spec`` at ``cycle_s`` (s)."""
    return BatchedController(
        1,
        cycle_s=cycle_s,
        speed_set_rad_s=np.array([float(deg_to_rad(spec.speed_deg_s))]),
        drift_a_per_s=np.array([float(ma_per_s_to_a_per_s(spec.drift_ma_s))]),
        compensation=np.array([spec.compensation]),
        stop_threshold_a=np.array([spec.stop_current_a]),
        stop_on_filtered=np.array([spec.stop_signal == "filtered"]),
        median_window=spec.median_window,
        gains=gains or PIDGains(),
        predictor=predictor,
    )


def _twin_default(name: str) -> float:
    return float(np.asarray(getattr(PlantParams(), name)))


@dataclass(frozen=True)
class ExecutorSettings:
    """How the executor runs (SI).

    ``hold_s``: recording after the current-threshold stop; ``max_duration_s``: a run that has
    not stopped by then is stopped (``max_duration``); ``accel_rad_s2``: speedj ``a`` while
    moving (the twin's servo limit); ``stop_decel_rad_s2``: stopj ``a`` after the current
    threshold (the twin's a_stop); ``fault_decel_rad_s2``: stopj ``a`` after a fail-safe stop;
    ``state_timeout_cycles``: no state for this many cycles stops the run; ``speedj_t_cycles``:
    speedj's ``t`` (the driver clamps it to ≤ 3 cycles); ``first_state_timeout_s``: wait for the
    first state and the first sensor sample; ``after_fault_record_s``: recording after a
    fail-safe stop; ``settle_cycles``: states read (not recorded, nothing commanded) before
    the run starts, so that a stream that has just been opened has settled; ``calibration``:
    the device calibration stored with the run (default: the twin's device); ``realtime``: run
    the loop with ``SCHED_FIFO`` (where permitted), a short GIL switch interval and a frozen
    heap (:func:`app.devices.realtime.realtime_loop`) — what the status achieved is in
    :attr:`ExecutorResult.realtime`.
    """

    hold_s: float = 7.0
    max_duration_s: float = 60.0
    accel_rad_s2: float = field(default_factory=lambda: _twin_default("servo_accel_limit_rad_s2"))
    stop_decel_rad_s2: float = field(default_factory=lambda: _twin_default("stop_decel_rad_s2"))
    fault_decel_rad_s2: float = 4.0
    state_timeout_cycles: float = 3.0
    speedj_t_cycles: float = 3.0
    first_state_timeout_s: float = 2.0
    after_fault_record_s: float = 0.3
    settle_cycles: int = 10
    calibration: DeviceCalibration | None = None
    realtime: bool = False


@dataclass
class ExecutorResult:
    """One executed run.

    ``recording``: joint-1 streams as a :class:`RunRecording` (times in s from the first state;
    ``stop_time_s`` the controller's stop command, NaN if none). ``stop_time_s``: time of the
    first stop command of any kind (s from run start; None if none) and ``stop_reason`` why.
    Full arrays: ``timestamp_s`` (robot clock), ``host_time_s`` (state arrival,
    ``time.monotonic``), ``q_rad``/``qd_rad_s``/``current_a`` (n × 6), ``robot_mode``,
    ``safety_mode``, ``v_sent_rad_s`` (joint-1 speed sent; NaN when none was), ``stopj_sent``
    (stopj commanded that cycle),
    ``processing_s`` (arrival → command sent). ``sensor_clock_offset_s``: host − robot clock
    used to map host-stamped sensor samples (NaN for robot-clock sensors).
    """

    spec: RunSpec
    cycle_s: float
    recording: RunRecording
    stop_time_s: float | None
    stop_reason: str | None
    deadline_misses: int
    timestamp_s: np.ndarray
    host_time_s: np.ndarray
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    current_a: np.ndarray
    robot_mode: np.ndarray
    safety_mode: np.ndarray
    v_sent_rad_s: np.ndarray
    stopj_sent: np.ndarray
    processing_s: np.ndarray
    n_clamped: int
    sensor_clock_offset_s: float
    sensor_stats: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    realtime: dict[str, Any] | None = None
    #: Robot-clock jumps met during the run: ``{"cycle": index of the first state after it,
    #: "jump_s": how far the stamps jumped}``; ``timestamp_s`` from there on is the robot's
    #: stamp minus every jump so far (the host clock's account of the time that passed).
    clock_jumps: list[dict[str, float]] = field(default_factory=list)

    @property
    def controller_stop_time_s(self) -> float | None:
        """The controller's (current-threshold) stop command, s from run start."""
        t = self.recording.stop_time_s
        return None if not math.isfinite(t) else float(t)

    def timing(self) -> dict[str, float | int]:
        """Jitter of the state inter-arrival time (ms, p50/p99/max of |Δt − cycle|), processing
        time (ms, p50/p99/max), deadline misses and cycles."""
        period = np.diff(self.host_time_s)
        jitter = np.abs(period - self.cycle_s) * 1e3
        proc = self.processing_s * 1e3

        def pct(a: np.ndarray, q: float) -> float:
            return float(np.percentile(a, q)) if a.size else math.nan

        return {
            "cycles": int(self.timestamp_s.size),
            "cycle_ms": self.cycle_s * 1e3,
            "jitter_p50_ms": pct(jitter, 50),
            "jitter_p99_ms": pct(jitter, 99),
            "jitter_max_ms": float(jitter.max()) if jitter.size else math.nan,
            "processing_p50_ms": pct(proc, 50),
            "processing_p99_ms": pct(proc, 99),
            "processing_max_ms": float(proc.max()) if proc.size else math.nan,
            "deadline_misses": int(self.deadline_misses),
        }

    def to_bundle(
        self, *, body_region: str = "", source: str = "run-executor", notes: str = ""
    ) -> RunBundle:
        """The run as a ``driftguard-run/1`` bundle (robot clock; the executor's stop reason,
        deadline misses and timing in run.json's extra keys)."""
        rec = self.recording
        t0 = float(self.timestamp_s[0])
        cal = rec.calibration
        ctrl_stop = self.controller_stop_time_s
        controller = {
            "timestamp": self.timestamp_s,
            "current_meas_a": rec.current_meas_a,
            "current_filtered_a": rec.current_filt_a,
            "v_pred_deg_s": rad_to_deg(rec.v_pred_rad_s),
            "v_cmd_deg_s": rad_to_deg(_finite_or_zero(rec.v_cmd_rad_s)),
            # extra columns must be finite: 0 °/s where no speedj went out, stopj flags those
            "v_sent_deg_s": rad_to_deg(_finite_or_zero(self.v_sent_rad_s)),
            "stopj": self.stopj_sent.astype(np.float64),
            # a NaN/inf command (bad_command) is written as 0 °/s, flagged 0 here
            "v_cmd_finite": np.isfinite(rec.v_cmd_rad_s).astype(np.float64),
        }
        extra = {
            "stop_reason": self.stop_reason,
            "stop_command_time_s": None if self.stop_time_s is None else t0 + self.stop_time_s,
            "deadline_misses": int(self.deadline_misses),
            "timing": self.timing(),
            "commands_clamped": int(self.n_clamped),
            "sensor_clock_offset_s": (
                None if math.isnan(self.sensor_clock_offset_s) else self.sensor_clock_offset_s
            ),
        }
        if self.message:
            extra["stop_message"] = self.message
        if self.clock_jumps:
            extra["clock_jumps"] = self.clock_jumps
        return bundle_from_arrays(
            t_s=self.timestamp_s,
            q=self.q_rad,
            qd=self.qd_rad_s,
            current=self.current_a,
            sensor_t_s=rec.sensor_t_s + t0,
            sensor_raw=rec.sensor_raw,
            speed_deg_s=self.spec.speed_deg_s,
            drift_ma_s=self.spec.drift_ma_s,
            compensation=self.spec.compensation,
            stop_current_a=self.spec.stop_current_a,
            stop_signal=self.spec.stop_signal,
            median_window=self.spec.median_window,
            cycle_s=self.cycle_s,
            pose_deg=[float(x) for x in rad_to_deg(self.q_rad[0])],
            rate_hz=RunConditions.from_json(rec.conditions).sensor_rate_hz,
            force_fit=cal.force_fit.as_list(),
            deformation_fit=cal.deformation_fit.as_list(),
            stop_time_s=None if ctrl_stop is None else t0 + ctrl_stop,
            body_region=body_region,
            source=source,
            notes=notes,
            controller=controller,
            robot_extra={"robot_mode": self.robot_mode, "safety_mode": self.safety_mode},
            extra=extra,
        )


def _finite_or_zero(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), x, 0.0)


class _Log:
    """Per-cycle lists, stacked at the end."""

    def __init__(self) -> None:
        names = (
            "t_s timestamp_s host_time_s q qd current robot_mode safety_mode meas filt v_pred "
            "v_cmd v_sent stopj processing_s"
        ).split()
        self.cols: dict[str, list[Any]] = {k: [] for k in names}
        self.sensor_t: list[np.ndarray] = []
        self.sensor_raw: list[np.ndarray] = []

    def cycle(self, **values: Any) -> None:
        for k, v in values.items():
            self.cols[k].append(v)

    def __len__(self) -> int:
        """Cycles logged so far."""
        return len(self.cols["t_s"])

    def array(self, name: str, dtype: Any = float) -> np.ndarray:
        return np.asarray(self.cols[name], dtype=dtype)


class RunExecutor:
    """Run one test run of ``run_spec`` on ``robot`` + ``sensor`` (both already connected/open).

    Args:
        robot: a connected :class:`~app.devices.base.Robot`.
        sensor: an open :class:`~app.devices.base.ForceSensor`.
        run_spec: the run (speed °/s, drift mA/s, compensation, stop rule).
        controller_factory: builds the controller (default :func:`default_controller_factory`).
        predictor: velocity network for compensated runs.
        gains: PID gains (default :class:`PIDGains`).
        stop_event: operator STOP — a :class:`threading.Event` or a callable returning True;
            checked every cycle (effective within one cycle).
        settings: :class:`ExecutorSettings`.
    """

    def __init__(
        self,
        robot: Robot,
        sensor: ForceSensor,
        run_spec: RunSpec,
        controller_factory: ControllerFactory | None = None,
        *,
        predictor: VelocityPredictor | None = None,
        gains: PIDGains | None = None,
        stop_event: StopSignal | None = None,
        settings: ExecutorSettings | None = None,
    ) -> None:
        self.robot = robot
        self.sensor = sensor
        self.spec = run_spec
        self.controller_factory = controller_factory or default_controller_factory
        self.predictor = predictor
        self.gains = gains
        self.stop_event = stop_event
        self.settings = settings or ExecutorSettings()

    def _operator_stop(self) -> bool:
        ev = self.stop_event
        if ev is None:
            return False
        if isinstance(ev, threading.Event):
            return ev.is_set()
        return bool(ev())

    def _safe_stop(self, decel: float) -> None:
        try:
            self.robot.stop(decel)
        except DeviceError as exc:  # the speedj dead-man (t ≤ 3 cycles) halts the robot anyway
            log.error("stopj failed: %s", exc)

    def run(self) -> ExecutorResult:
        """Execute the run; returns its result (also for fail-safe stops).

        Raises:
            StateTimeoutError: no first state (nothing was commanded).
            DeviceError: no first sensor sample (nothing was commanded).
        """
        with realtime_loop(self.settings.realtime) as status:
            result = self._run()
        result.realtime = None if status is None else status.as_dict()
        return result

    def _run(self) -> ExecutorResult:
        robot, sensor, s = self.robot, self.sensor, self.settings
        cycle = robot.cycle_s
        ctrl = self.controller_factory(self.spec, cycle, self.predictor, self.gains)
        log_ = _Log()
        t_first, raw_first = sensor.read_samples(s.first_state_timeout_s)
        if t_first.size == 0 and sensor.time_base == "host":
            raise DeviceError("no sample from the force sensor: not starting the run")
        state = robot.read_state(s.first_state_timeout_s)
        for _ in range(s.settle_cycles):
            state = robot.read_state(s.first_state_timeout_s)
        t_recv = time.monotonic()
        if sensor.time_base == "host":
            sensor.read_samples(0.0)  # start the sensor stream at the run's first state
        else:
            log_.sensor_t.append(t_first)
            log_.sensor_raw.append(raw_first)
        t0 = state.timestamp_s
        qd_cmd = np.zeros(robot.n_joints)
        stop_reason: str | None = None
        stop_time: float | None = None
        message = ""
        end_at = math.inf
        decel = s.fault_decel_rad_s2
        n_clamped = 0
        misses = 0
        prev_ts = state.timestamp_s
        prev_recv = t_recv
        first = True
        clock_correction_s = 0.0  # subtracted from the robot's stamps after a clock jump
        clock_jumps: list[dict[str, float]] = []  # cycle index, jump (s)
        try:
            while True:
                ts_robot = state.timestamp_s - clock_correction_s
                gap = ts_robot - prev_ts
                host_gap = t_recv - prev_recv
                jumped = not first and (gap <= 0.0 or gap - host_gap > CLOCK_JUMP_TOLERANCE_S)
                reason = None
                if jumped:
                    # the stamps go on from where the host clock says they should be; the jump
                    # is kept (run.json "clock_jumps") so the raw stamps can be rebuilt
                    expected = max(1, round(host_gap / cycle)) * cycle
                    jump_s = gap - expected
                    clock_correction_s += jump_s
                    ts_robot -= jump_s
                    clock_jumps.append({"cycle": len(log_), "jump_s": float(jump_s)})
                    if stop_reason is None:
                        reason = "clock_jump"
                        message = (
                            f"robot timestamp moved {gap * 1e3:+.1f} ms while the host clock "
                            f"moved {host_gap * 1e3:.1f} ms"
                        )
                    gap = ts_robot - prev_ts
                t = ts_robot - t0
                if gap > 1.5 * cycle:
                    misses += max(1, round(gap / cycle) - 1)
                prev_ts, prev_recv, first = ts_robot, t_recv, False
                if stop_reason is None and reason is None:
                    reason = robot.check_state(state)
                    if reason is None and self._operator_stop():
                        reason = "operator_stop"
                    if reason is None and sensor.stalled:
                        reason = "sensor_stalled"
                    if reason is None and t >= s.max_duration_s:
                        reason = "max_duration"
                out = ctrl.step(
                    t, state.q_rad[:1], state.qd_rad_s[:1], np.asarray(state.current_a[:1])
                )
                v_sent = math.nan
                if stop_reason is None and reason is None and bool(out["stopped"][0]):
                    reason = "current_threshold"
                if stop_reason is None and reason is None:
                    qd_cmd[0] = float(out["v_cmd_rad_s"][0])
                    try:
                        sent = robot.command_speed(
                            qd_cmd, s.accel_rad_s2, s.speedj_t_cycles * cycle
                        )
                        v_sent = float(sent.qd_rad_s[0])
                        n_clamped += int(sent.clamped)
                    except BadCommandError as exc:
                        reason, message = "bad_command", str(exc)
                if reason is not None and stop_reason is None:
                    stop_reason, stop_time = reason, t
                    threshold = reason == "current_threshold"
                    decel = s.stop_decel_rad_s2 if threshold else s.fault_decel_rad_s2
                    end_at = t + (s.hold_s if threshold else s.after_fault_record_s)
                    log.log(logging.INFO if threshold else logging.WARNING,
                            "run stop at t=%.3f s: %s %s", t, reason, message)  # fmt: skip
                if stop_reason is not None:
                    self._safe_stop(decel)
                processing = time.monotonic() - t_recv
                if processing > cycle:
                    misses += 1
                ts, raw = sensor.read_samples(0.0)
                log_.sensor_t.append(ts)
                log_.sensor_raw.append(raw)
                log_.cycle(
                    t_s=t, timestamp_s=ts_robot, host_time_s=t_recv,
                    q=state.q_rad, qd=state.qd_rad_s, current=state.current_a,
                    robot_mode=state.robot_mode, safety_mode=state.safety_mode,
                    meas=float(out["current_meas_a"][0]), filt=float(out["current_filt_a"][0]),
                    v_pred=float(out["v_pred_rad_s"][0]), v_cmd=float(out["v_cmd_rad_s"][0]),
                    v_sent=v_sent, stopj=stop_reason is not None, processing_s=processing,
                )  # fmt: skip
                if t >= end_at - 1e-9:
                    break
                timeout = max(1e-4, t_recv + s.state_timeout_cycles * cycle - time.monotonic())
                try:
                    state = robot.read_state(timeout)
                except (StateTimeoutError, DeviceError) as exc:
                    timed_out = isinstance(exc, StateTimeoutError)
                    lost = "state_timeout" if timed_out else "connection_lost"
                    if stop_reason is None:
                        stop_reason, message = lost, str(exc)
                        stop_time = t + (time.monotonic() - t_recv)
                        decel = s.fault_decel_rad_s2
                        log.warning("run stop at t=%.3f s: %s (%s)", stop_time, lost, exc)
                    self._safe_stop(decel)
                    break
                t_recv = time.monotonic()
        except BaseException:
            self._safe_stop(s.fault_decel_rad_s2)
            raise
        result = self._result(log_, ctrl, t0, stop_reason, stop_time, misses, n_clamped, message)
        result.clock_jumps = clock_jumps
        return result

    def _result(
        self,
        log_: _Log,
        ctrl: BatchedController,
        t0: float,
        stop_reason: str | None,
        stop_time: float | None,
        misses: int,
        n_clamped: int,
        message: str,
    ) -> ExecutorResult:
        ts = log_.array("timestamp_s")
        host = log_.array("host_time_s")
        sensor_t = np.concatenate(log_.sensor_t) if log_.sensor_t else np.empty(0)
        sensor_raw = (
            np.concatenate(log_.sensor_raw).astype(np.int64)
            if log_.sensor_raw
            else np.empty(0, np.int64)
        )
        offset = math.nan
        if self.sensor.time_base == "host":
            offset = float(np.min(host - ts))  # host − robot clock + the smallest latency
            sensor_run_t = sensor_t - offset - t0
        else:
            sensor_run_t = sensor_t - t0
        keep = sensor_run_t >= 0.0
        sensor_run_t, sensor_raw = sensor_run_t[keep], sensor_raw[keep]
        order = np.argsort(sensor_run_t, kind="stable")
        cal = self.settings.calibration or twin_device_calibration()
        ctrl_stop = float(ctrl.stop_time_s[0])
        recording = RunRecording(
            t_s=log_.array("t_s"),
            q_rad=log_.array("q")[:, 0],
            qd_rad_s=log_.array("qd")[:, 0],
            current_raw_a=log_.array("current")[:, 0],
            current_meas_a=log_.array("meas"),
            current_filt_a=log_.array("filt"),
            v_pred_rad_s=log_.array("v_pred"),
            v_cmd_rad_s=log_.array("v_cmd"),
            sensor_t_s=sensor_run_t[order],
            sensor_raw=sensor_raw[order],
            stop_time_s=ctrl_stop if stop_reason == "current_threshold" else math.nan,
            calibration=cal,
            conditions={
                "speed_rad_s": float(deg_to_rad(self.spec.speed_deg_s)),
                "drift_a_per_s": float(ma_per_s_to_a_per_s(self.spec.drift_ma_s)),
                "compensation": bool(self.spec.compensation),
                "stop_threshold_a": float(self.spec.stop_current_a),
                "stop_signal": self.spec.stop_signal,
                "median_window": int(self.spec.median_window),
                "cycle_s": float(self.robot.cycle_s),
                "sensor_rate_hz": float(self.sensor.rate_hz),
                "stop_reason": stop_reason,
            },
        )
        try:
            sensor_stats = self.sensor.stats()
        except DeviceError as exc:
            sensor_stats = {"error": str(exc)}
        return ExecutorResult(
            spec=self.spec,
            cycle_s=float(self.robot.cycle_s),
            recording=recording,
            stop_time_s=stop_time,
            stop_reason=stop_reason,
            deadline_misses=misses,
            timestamp_s=ts,
            host_time_s=host,
            q_rad=log_.array("q").reshape(-1, self.robot.n_joints),
            qd_rad_s=log_.array("qd").reshape(-1, self.robot.n_joints),
            current_a=log_.array("current").reshape(-1, self.robot.n_joints),
            robot_mode=log_.array("robot_mode", np.int64),
            safety_mode=log_.array("safety_mode", np.int64),
            v_sent_rad_s=log_.array("v_sent"),
            stopj_sent=log_.array("stopj", bool),
            processing_s=log_.array("processing_s"),
            n_clamped=n_clamped,
            sensor_clock_offset_s=offset,
            sensor_stats=sensor_stats,
            message=message,
        )
