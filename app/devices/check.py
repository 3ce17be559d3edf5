"""The device check: does a robot + sensor cell behave as the run executor needs?

:func:`check_cell` is the conformance suite every backend passes in the tests (the twin, the fake
UR over TCP with the FDC2214 reader on a pty, a toy arm registered in a test), made public so
that a lab runs the same checks against its real cell before a campaign
(``driftguard devices check ID``):

- ``state_stream``: states arrive every cycle, with one finite position, velocity and current
  per joint, robot timestamps strictly increasing at the stated period;
- ``state_normal``: no state reports a fault (the executor would stop at once);
- ``driver_clamps``: the driver's limits clamp a too-fast command (computed, not sent) and the
  driver refuses a non-finite command without sending it;
- ``sensor_stream``: the sensor delivers int64 counts inside the FDC2214's 28-bit range with
  increasing times, at about its stated rate, and is not stalled;
- ``motion`` (only when asked, ``move_rad_s``): joint 1 follows a slow speed command for
  ``move_s`` and ``stopj`` at the cell's fault deceleration halts it (|q̇| ≤ 1e-3 rad/s) within
  its braking time plus 10 cycles. It moves the arm: on a real cell, clear
  the workspace first. Any failure, exception or interrupt stops the arm.

Pure of storage and HTTP: give it an open robot and sensor (:func:`app.devices.cell.open_cell`,
or the stored cell through :func:`app.jobs.device_executor.open_device_cell`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .base import BadCommandError, DeviceError, ForceSensor, Robot, RobotState, limit_command

#: The FDC2214's conversion is 28 bits: a count outside (0, 2**28) is not a reading.
FDC2214_MAX_COUNT = 2**28
#: Deceleration of the motion check's stop, rad/s² (the executor's fault stop).
STOP_DECEL_RAD_S2 = 4.0


@dataclass(frozen=True)
class Check:
    """One check: its ``name``, whether it ``passed`` and what was seen (``detail``)."""

    name: str
    passed: bool
    detail: str


@dataclass(frozen=True)
class CellReport:
    """Every check run on a cell, with what the cell said about itself."""

    checks: tuple[Check, ...]
    n_joints: int
    cycle_s: float
    sensor_rate_hz: float | None
    facts: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether every check passed."""
        return all(c.passed for c in self.checks)

    def check(self, name: str) -> Check:
        """The check called ``name`` (KeyError if it was not run)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def as_json(self) -> dict[str, Any]:
        """Plain JSON: ``ok``, the cell's facts and each check."""
        return {
            "ok": self.ok,
            "n_joints": self.n_joints,
            "cycle_s": self.cycle_s,
            "sensor_rate_hz": self.sensor_rate_hz,
            **self.facts,
            "checks": [
                {"name": c.name, "passed": c.passed, "detail": c.detail} for c in self.checks
            ],
        }


def _read(robot: Robot) -> RobotState:
    return robot.read_state(3 * robot.cycle_s + 0.05)


def _state_stream(robot: Robot, states: list[RobotState]) -> Check:
    n = robot.n_joints
    for i, s in enumerate(states):
        for name in ("q_rad", "qd_rad_s", "current_a"):
            vec = np.asarray(getattr(s, name), float)
            if vec.shape != (n,):
                return Check(
                    "state_stream", False, f"state {i}: {name} has shape {vec.shape}, not ({n},)"
                )
            if not np.all(np.isfinite(vec)):
                return Check(
                    "state_stream", False, f"state {i}: {name} is not finite: {vec.tolist()}"
                )
    ts = np.array([s.timestamp_s for s in states], float)
    steps = np.diff(ts)
    if steps.size and not np.all(steps > 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        return Check(
            "state_stream",
            False,
            f"robot timestamp does not increase at state {k + 1}: {ts[k]:.6f} → {ts[k + 1]:.6f} s",
        )
    period = float(np.mean(steps)) if steps.size else math.nan
    if not abs(period - robot.cycle_s) <= 0.5 * robot.cycle_s:
        return Check(
            "state_stream",
            False,
            f"mean state period {period * 1e3:.2f} ms against the stated "
            f"{robot.cycle_s * 1e3:.2f} ms",
        )
    return Check(
        "state_stream",
        True,
        f"{len(states)} states, {n} joints, mean period {period * 1e3:.2f} ms "
        f"(stated {robot.cycle_s * 1e3:.2f} ms)",
    )


def _state_normal(robot: Robot, states: list[RobotState]) -> Check:
    for i, s in enumerate(states):
        reason = robot.check_state(s)
        if reason is not None:
            what = s.fault or f"robot mode {s.robot_mode}, safety mode {s.safety_mode}"
            return Check("state_normal", False, f"state {i}: {reason} ({what})")
    return Check("state_normal", True, f"{len(states)} states without a fault")


def _driver_clamps(robot: Robot) -> Check:
    lim = robot.limits
    vmax = lim.max_speed_vector_rad_s
    sent = limit_command(np.full(robot.n_joints, 10.0), 100.0, 1.0, lim, robot.cycle_s)
    if not (np.array_equal(sent.qd_rad_s, vmax) and sent.clamped):
        return Check("driver_clamps", False, f"10 rad/s was not clamped to {vmax.tolist()}")
    if sent.t_s > lim.max_speedj_t_cycles * robot.cycle_s + 1e-12:
        return Check("driver_clamps", False, f"speedj t {sent.t_s} s exceeds its bound")
    bad = np.zeros(robot.n_joints)
    bad[0] = math.nan
    try:
        robot.command_speed(bad, 1.0, robot.cycle_s)
    except BadCommandError:
        pass
    else:
        robot.stop(STOP_DECEL_RAD_S2)
        return Check("driver_clamps", False, "the driver sent a NaN speed command")
    return Check(
        "driver_clamps",
        True,
        f"speeds clamped to ≤ {float(vmax.max()):.4f} rad/s, a ≤ {lim.max_accel_rad_s2:g} rad/s², "
        f"t ≤ {lim.max_speedj_t_cycles:g} cycles; NaN refused",
    )


def _sensor_stream(robot: Robot, sensor: ForceSensor, cycles: int) -> tuple[Check, float]:
    t_all, raw_all = [], []
    for _ in range(cycles):
        _read(robot)
        t, raw = sensor.read_samples(0.0)
        t_all.append(np.asarray(t))
        raw_all.append(np.asarray(raw))
    t = np.concatenate(t_all) if t_all else np.zeros(0)
    raw = np.concatenate(raw_all) if raw_all else np.zeros(0, np.int64)
    span_s = cycles * robot.cycle_s
    rate = t.size / span_s if span_s > 0 else math.nan
    if raw.dtype != np.int64 or t.dtype != np.float64:
        return Check(
            "sensor_stream", False, f"dtypes {t.dtype}/{raw.dtype}, not float64/int64"
        ), rate
    if t.size < 0.5 * span_s * sensor.rate_hz:
        return Check(
            "sensor_stream",
            False,
            f"{t.size} samples in {span_s:.2f} s against ≈ {span_s * sensor.rate_hz:.0f} at "
            f"{sensor.rate_hz:g} Hz",
        ), rate
    if not np.all(np.diff(t) > 0):
        return Check("sensor_stream", False, "sample times do not increase"), rate
    if not np.all((raw > 0) & (raw < FDC2214_MAX_COUNT)):
        return Check(
            "sensor_stream", False, f"counts outside (0, 2^28): {int(raw.min())}…{int(raw.max())}"
        ), rate
    if sensor.stalled:
        return Check("sensor_stream", False, "the sensor reports itself stalled"), rate
    return Check(
        "sensor_stream",
        True,
        f"{t.size} samples in {span_s:.2f} s (≈ {rate:.0f} Hz, stated {sensor.rate_hz:g} Hz), "
        f"counts {int(raw.min())}…{int(raw.max())}",
    ), rate


#: |q̇| (rad/s) a halted joint may still report (encoder quantisation, the filter of a real arm).
HALTED_RAD_S = 1e-3
#: Cycles of margin after the ideal braking time before the stop must be complete.
STOP_MARGIN_CYCLES = 10


def _motion(robot: Robot, speed_rad_s: float, move_s: float, decel_rad_s2: float) -> Check:
    cmd = np.zeros(robot.n_joints)
    cmd[0] = speed_rad_s
    q_start = _read(robot).q_rad[0]
    state = None
    try:
        for _ in range(max(1, round(move_s / robot.cycle_s))):
            robot.command_speed(cmd, 2.0, 3 * robot.cycle_s)
            state = _read(robot)
            if robot.check_state(state) is not None:
                return Check("motion", False, f"fault while moving: {robot.check_state(state)}")
    finally:
        robot.stop(decel_rad_s2)
    assert state is not None
    moved = float(state.q_rad[0] - q_start)
    n_stop = math.ceil(abs(speed_rad_s) / decel_rad_s2 / robot.cycle_s) + STOP_MARGIN_CYCLES
    halted = [abs(float(_read(robot).qd_rad_s[0])) for _ in range(n_stop)]
    if not moved * np.sign(speed_rad_s) > 0:
        return Check(
            "motion", False, f"joint 1 did not follow the command (moved {moved:+.5f} rad)"
        )
    if not abs(float(state.qd_rad_s[0]) - speed_rad_s) <= 0.2 * abs(speed_rad_s):
        return Check(
            "motion",
            False,
            f"joint 1 at {state.qd_rad_s[0]:.4f} rad/s against the commanded {speed_rad_s:.4f}",
        )
    if halted[-1] > HALTED_RAD_S:
        return Check(
            "motion",
            False,
            f"still {halted[-1]:.5f} rad/s {n_stop} cycles after stopj at {decel_rad_s2:g} rad/s²",
        )
    return Check(
        "motion",
        True,
        f"joint 1 moved {moved:+.5f} rad at {state.qd_rad_s[0]:.4f} rad/s, halted by stopj",
    )


def check_cell(
    robot: Robot,
    sensor: ForceSensor | None,
    *,
    states: int = 20,
    sensor_cycles: int = 30,
    move_rad_s: float | None = None,
    move_s: float = 0.4,
    stop_decel_rad_s2: float = STOP_DECEL_RAD_S2,
) -> CellReport:
    """Run the checks on an open cell (see the module doc); ``move_rad_s``: also the motion
    check at that joint-1 speed (rad/s; e.g. ``np.deg2rad(4)``), stopped at
    ``stop_decel_rad_s2``, else the arm is not moved.
    A check that raises a :class:`DeviceError` fails with its message; the arm is stopped
    whenever anything goes wrong."""
    checks: list[Check] = []
    rate = None
    try:
        try:
            seen = [_read(robot) for _ in range(states)]
            checks += [_state_stream(robot, seen), _state_normal(robot, seen)]
        except DeviceError as exc:
            checks.append(Check("state_stream", False, f"{type(exc).__name__}: {exc}"))
        checks.append(_driver_clamps(robot))
        if sensor is not None:
            try:
                check, rate = _sensor_stream(robot, sensor, sensor_cycles)
                checks.append(check)
            except DeviceError as exc:
                checks.append(Check("sensor_stream", False, f"{type(exc).__name__}: {exc}"))
        if move_rad_s is not None:
            if not all(c.passed for c in checks):
                checks.append(Check("motion", False, "not tried: an earlier check failed"))
            else:
                try:
                    checks.append(
                        _motion(robot, float(move_rad_s), move_s, float(stop_decel_rad_s2))
                    )
                except DeviceError as exc:
                    checks.append(Check("motion", False, f"{type(exc).__name__}: {exc}"))
    except BaseException:
        robot.stop(stop_decel_rad_s2)
        raise
    return CellReport(
        checks=tuple(checks),
        n_joints=robot.n_joints,
        cycle_s=float(robot.cycle_s),
        sensor_rate_hz=None if sensor is None else float(sensor.rate_hz),
        facts={"measured_sensor_rate_hz": rate},
    )
