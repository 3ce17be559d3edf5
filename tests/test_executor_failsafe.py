"""Every fail-safe of the run executor against the real fake UR controller over loopback TCP.

Each test runs RunExecutor against FakeURRobot (fake controller with the twin plant in a child
process) and the FDC2214 reader on a fake bridge, triggers one fault with the fake's switches,
and asserts the stop reason and that the fake's joint came to rest within the stated number of
cycles (measured on the fake's own clock).

Budget in cycles (CB3, 8 ms): detection (0 for a state check, 3 for a state timeout,
stall_timeout / cycle for the sensor) + braking at 4 rad/s² from 4 °/s (0.07 rad/s → 17.5 ms,
3 cycles) + 2 cycles of tick alignment and loopback latency.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from app.campaigns import RunSpec
from app.core.control import PIDGains
from app.devices.base import RobotLimits, make_robot, make_sensor, q_window_around
from app.devices.cell import fake_cell
from app.devices.config import FakeURRobotConfig, FDC2214SerialConfig
from app.devices.executor import ExecutorResult, ExecutorSettings, RunExecutor
from app.devices.fake_ur import PAPER_POSE_Q_RAD
from app.devices.fdc2214 import FakeBridge
from app.devices.ur import FakeURRobot

pytestmark = pytest.mark.timeout(30)

SPEED = float(np.deg2rad(4.0))
CYCLE_S = 0.008
BRAKE_CYCLES = math.ceil(SPEED / 4.0 / CYCLE_S)  # fault decel 4 rad/s²
SLACK_CYCLES = 2
SPEC = RunSpec(4.0, 0.0, False, 0)
SETTINGS = ExecutorSettings(max_duration_s=3.0, fault_decel_rad_s2=4.0, hold_s=0.5)
# Tests of other fail-safes must not trip the 3-cycle state timeout when the 2-core machine is
# loaded; only the state-timeout test runs with the real 3 cycles.
TOLERANT = dataclasses.replace(SETTINGS, state_timeout_cycles=15.0)


class FaultInjector(threading.Thread):
    """Waits until the fake's joint 1 runs at ≥ 90 % of the set speed, notes the fake's time,
    applies ``inject()``, then polls the fake until joint 1 is at rest."""

    def __init__(self, robot: FakeURRobot, inject: Callable[[], Any]) -> None:
        super().__init__(daemon=True)
        self.robot, self.inject = robot, inject
        self.t_fault_s = math.nan  # fake controller time, s
        self.t_rest_s = math.nan
        self.wall_fault_s = math.nan
        self.error: BaseException | None = None

    def run(self) -> None:
        fake = self.robot.fake
        try:
            deadline = time.monotonic() + 5.0
            while fake.state()["qd_rad_s"][0] < 0.9 * SPEED:
                assert time.monotonic() < deadline, "joint never reached the set speed"
                time.sleep(0.005)
            self.t_fault_s = fake.state()["timestamp_s"]
            self.wall_fault_s = time.monotonic()
            self.inject()
            while time.monotonic() < deadline:
                state = fake.state()
                if state["qd_rad_s"][0] == 0.0:
                    self.t_rest_s = state["timestamp_s"]
                    return
                time.sleep(0.002)
        except BaseException as exc:  # reported by the test
            self.error = exc

    def cycles_to_rest(self) -> float:
        self.join(10.0)
        if self.error is not None:
            raise self.error
        return (self.t_rest_s - self.t_fault_s) / CYCLE_S


@contextlib.contextmanager
def _cell(**kw: Any) -> Iterator[tuple[FakeURRobot, Any]]:
    with fake_cell(FakeURRobotConfig(model="cb3", **kw)) as pair:
        yield pair


def _run(robot: Any, sensor: Any, **kw: Any) -> ExecutorResult:
    settings = kw.pop("settings", TOLERANT)
    return RunExecutor(robot, sensor, kw.pop("spec", SPEC), settings=settings, **kw).run()


def _assert_kept_data(res: ExecutorResult) -> None:
    assert res.timestamp_s.size > 10 and res.recording.sensor_raw.size > 20
    bundle = res.to_bundle()
    assert bundle.meta.extra["stop_reason"] == res.stop_reason
    assert bundle.meta.stop_time_s is None  # no controller stop command


@pytest.mark.parametrize(
    ("fault", "reason", "detect_cycles"),
    [
        ("fault stop_sending", "state_timeout", 3),
        ("fault drop", "connection_lost", 1),
        ("fault corrupt size", "connection_lost", 1),
        ("fault protective_stop", "protective_stop", 1),
        ("fault clock_jump 1.0", "clock_jump", 1),
        ("fault clock_jump -0.5", "clock_jump", 1),
    ],
)
def test_robot_side_faults_stop_motion(fault: str, reason: str, detect_cycles: int) -> None:
    with _cell() as (robot, sensor):
        injector = FaultInjector(robot, lambda: robot.fake.control(fault))
        injector.start()
        res = _run(robot, sensor, settings=SETTINGS if reason == "state_timeout" else TOLERANT)
        assert res.stop_reason == reason, res.message
        assert injector.cycles_to_rest() <= detect_cycles + BRAKE_CYCLES + SLACK_CYCLES
        assert res.timestamp_s.size > 10 and res.recording.sensor_raw.size > 20
        if reason == "state_timeout":
            # detected after 3 cycles without state, not earlier
            assert res.stop_time_s is not None
            assert res.stop_time_s - res.recording.t_s[-1] >= 3 * CYCLE_S - 1e-3
        if reason == "protective_stop":
            assert res.safety_mode[-1] == 3
            _assert_kept_data(res)
        if reason == "clock_jump":
            assert "robot timestamp moved" in res.message
            # stamps stay increasing (the jump taken out, and kept in run.json)
            assert np.all(np.diff(res.timestamp_s) > 0)
            [jump] = res.clock_jumps
            assert abs(jump["jump_s"] - float(fault.split()[-1])) < 3 * CYCLE_S
            _assert_kept_data(res)
            assert res.to_bundle().meta.extra["clock_jumps"] == res.clock_jumps


def test_q_window_stops_motion() -> None:
    q0 = PAPER_POSE_Q_RAD.copy()
    high = 0.02  # rad: joint 1 leaves the window ≈ 0.3 s into the run
    limits = RobotLimits(q_window_rad=q_window_around(q0, -0.01, high))
    with _cell(limits=limits) as (robot, sensor):
        res = _run(robot, sensor)
    assert res.stop_reason == "q_window"
    k_out = int(np.flatnonzero(res.q_rad[:, 0] > high)[0])
    assert res.stop_time_s == pytest.approx(res.recording.t_s[k_out])
    k_rest = k_out + int(np.flatnonzero(res.qd_rad_s[k_out:, 0] == 0.0)[0])
    assert k_rest - k_out <= BRAKE_CYCLES + SLACK_CYCLES
    assert res.q_rad[-1, 0] - high < SPEED * CYCLE_S + SPEED**2 / (2 * 4.0) + 1e-4
    _assert_kept_data(res)


def test_nan_command_stops_motion() -> None:
    def broken_net(t_s: np.ndarray, q: np.ndarray, i: np.ndarray) -> np.ndarray:
        return np.where(t_s >= 0.5, np.nan, 0.0698)

    spec = RunSpec(4.0, 0.0, True, 0)
    gains = PIDGains(kp=0.05, ki=0.0, engage_after_s=0.3)
    with _cell() as (robot, sensor):
        res = _run(robot, sensor, spec=spec, predictor=broken_net, gains=gains)
    assert res.stop_reason == "bad_command"
    assert "not finite" in res.message
    assert res.stop_time_s == pytest.approx(0.5, abs=CYCLE_S + 1e-9)
    k_stop = int(np.searchsorted(res.recording.t_s, res.stop_time_s))
    assert np.isnan(res.v_sent_rad_s[k_stop:]).all()
    k_rest = k_stop + int(np.flatnonzero(res.qd_rad_s[k_stop:, 0] == 0.0)[0])
    assert k_rest - k_stop <= BRAKE_CYCLES + SLACK_CYCLES
    _assert_kept_data(res)


def test_speed_and_accel_clamped_in_driver() -> None:
    vmax = 0.05  # rad/s, below the 4 °/s = 0.0698 rad/s set speed
    limits = RobotLimits(max_speed_rad_s=vmax, max_accel_rad_s2=1.0)
    settings = ExecutorSettings(
        max_duration_s=0.8, accel_rad_s2=8.0, fault_decel_rad_s2=4.0, state_timeout_cycles=15.0
    )
    with _cell(limits=limits) as (robot, sensor):
        res = _run(robot, sensor, settings=settings)
    assert res.stop_reason == "max_duration"
    sent = res.v_sent_rad_s[np.isfinite(res.v_sent_rad_s)]
    assert sent.size > 50 and np.all(sent == vmax)
    assert res.n_clamped == sent.size
    assert np.max(res.qd_rad_s[:, 0]) <= vmax + 1e-9
    # the accel clamp (1 rad/s² instead of 8) shows in the ramp: ≥ 50 ms to reach vmax
    k = int(np.flatnonzero(res.qd_rad_s[:, 0] >= 0.99 * vmax)[0])
    assert res.recording.t_s[k] >= 0.05


@pytest.mark.parametrize("fault", ["stalled", "unplugged"])
def test_a_silent_sensor_stops_motion(fault: str) -> None:
    """The bridge stops streaming, or its USB serial goes away (the pty closes for 1 s): the
    reader sees no samples, the run stops as a stalled sensor within the stall timeout, and
    what was read is kept."""
    with contextlib.ExitStack() as stack:
        bridge = stack.enter_context(FakeBridge())
        robot = stack.enter_context(make_robot(FakeURRobotConfig(fake_bridge=False)))
        stall_s = 0.1
        sensor = stack.enter_context(
            make_sensor(FDC2214SerialConfig(bridge.port_path, stall_timeout_s=stall_s))
        )
        assert isinstance(robot, FakeURRobot)
        if fault == "stalled":
            inject = lambda: bridge.set_stalled(True)  # noqa: E731
        else:
            inject = lambda: bridge.unplug(down_s=1.0)  # noqa: E731
        injector = FaultInjector(robot, inject)
        injector.start()
        res = _run(robot, sensor)
        assert res.stop_reason == "sensor_stalled", res.message
        detect = math.ceil(stall_s / CYCLE_S) + 1
        assert injector.cycles_to_rest() <= detect + BRAKE_CYCLES + SLACK_CYCLES
        _assert_kept_data(res)


def test_operator_stop_within_one_cycle() -> None:
    stop = threading.Event()
    with _cell() as (robot, sensor):
        injector = FaultInjector(robot, stop.set)
        injector.start()
        res = _run(robot, sensor, stop_event=stop)
        assert res.stop_reason == "operator_stop"
        # the first state that arrived after the STOP was the stop cycle
        k_stop = int(np.searchsorted(res.recording.t_s, res.stop_time_s))
        k_first_after = int(np.flatnonzero(res.host_time_s >= injector.wall_fault_s)[0])
        assert k_stop == k_first_after
        # when that state arrived is the host's scheduling, not the executor's reaction: on the
        # loaded 2-core machine it came 12.2 ms after the STOP once (8 ms cycle); the property
        # is the line above, this bound only catches a stop that waits for a later poll
        assert res.host_time_s[k_stop] - injector.wall_fault_s <= 2 * CYCLE_S + 0.004
        assert injector.cycles_to_rest() <= 1 + BRAKE_CYCLES + SLACK_CYCLES
        _assert_kept_data(res)


def test_operator_stop_callable_before_start() -> None:
    with _cell() as (robot, sensor):
        res = _run(robot, sensor, stop_event=lambda: True)
    assert res.stop_reason == "operator_stop" and res.stop_time_s == 0.0
    assert np.all(np.isnan(res.v_sent_rad_s)), "no speed command was ever sent"
    assert np.all(res.qd_rad_s[:, 0] == 0.0)
