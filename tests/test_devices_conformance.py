"""One conformance suite for every Robot/ForceSensor backend built by the registry.

Backends: the in-process twin (SimRobot + SimSensor, simulated time) and URRobot over loopback
TCP against the fake UR controller (twin plant) with the FDC2214 reader on the fake bridge's pty.
A real UR10 (or URSim) passes the same checks: see the README section "Running on a real UR10".
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import socket
import time
from collections.abc import Iterator

import numpy as np
import pytest

from app.devices.base import (
    BadCommandError,
    ForceSensor,
    Robot,
    RobotLimits,
    RobotState,
    limit_command,
    make_robot,
    make_sensor,
    register_backend,
)
from app.devices.cell import fake_cell
from app.devices.check import check_cell
from app.devices.config import (
    FakeURRobotConfig,
    FDC2214SerialConfig,
    SimRobotConfig,
    SimSensorConfig,
    URRobotConfig,
)
from app.devices.fake_ur import FakeURProcess
from app.devices.fdc2214_sensor import FDC2214SerialSensor
from app.devices.sim import SimRobot, SimSensor
from app.devices.ur import FakeURRobot, URRobot

pytestmark = pytest.mark.timeout(30)

SPEED = float(np.deg2rad(4.0))


@contextlib.contextmanager
def _sim() -> Iterator[tuple[Robot, ForceSensor]]:
    robot = make_robot(SimRobotConfig(cycle_s=0.01))
    assert isinstance(robot, SimRobot)
    with robot, make_sensor(SimSensorConfig(robot)) as sensor:
        assert isinstance(sensor, SimSensor)
        yield robot, sensor


@contextlib.contextmanager
def _fake_ur() -> Iterator[tuple[Robot, ForceSensor]]:
    with fake_cell(FakeURRobotConfig(model="cb3")) as (robot, sensor):
        assert isinstance(robot, FakeURRobot) and isinstance(sensor, FDC2214SerialSensor)
        yield robot, sensor


BACKENDS = {"sim": _sim, "fake-ur": _fake_ur}


@pytest.fixture(params=sorted(BACKENDS))
def cell(request: pytest.FixtureRequest) -> Iterator[tuple[Robot, ForceSensor]]:
    with BACKENDS[request.param]() as pair:
        yield pair


def _states(robot: Robot, n: int) -> list[RobotState]:
    return [robot.read_state(3 * robot.cycle_s + 0.05) for _ in range(n)]


def test_every_backend_passes_the_device_check(cell: tuple[Robot, ForceSensor]) -> None:
    """The public device check (``app.devices.check.check_cell``, what ``driftguard devices
    check`` runs against a lab's cell) passes on every backend, the motion check included."""
    robot, sensor = cell
    assert 0 < robot.cycle_s <= 0.01
    report = check_cell(robot, sensor, move_rad_s=SPEED)
    assert [c.name for c in report.checks] == [
        "state_stream",
        "state_normal",
        "driver_clamps",
        "sensor_stream",
        "motion",
    ]
    assert report.ok, report.as_json()
    assert report.n_joints == 6 and report.facts["measured_sensor_rate_hz"] > 0
    # the motion check left the arm at rest
    assert all(s.qd_rad_s[0] == 0.0 for s in _states(robot, 3))


def test_the_device_check_fails_a_cell_that_misbehaves(cell: tuple[Robot, ForceSensor]) -> None:
    """The same check names what is wrong: a stream whose clock runs backwards, a state that
    reports a fault, a driver that would send NaN, a sensor that stalls; and with one failure
    it does not move the arm."""
    robot, sensor = cell

    class Wrapped:
        """The robot as it is (subclasses change one thing)."""

        def __init__(self, inner: Robot) -> None:
            self.inner, self.flip = inner, False

        def __getattr__(self, name):
            return getattr(self.inner, name)

    class Backwards(Wrapped):
        """Timestamps that step back every other state."""

        def read_state(self, timeout_s: float) -> RobotState:
            s = self.inner.read_state(timeout_s)
            self.flip = not self.flip
            t = s.timestamp_s - (3 * self.inner.cycle_s if self.flip else 0.0)
            return dataclasses.replace(s, timestamp_s=t)

    report = check_cell(Backwards(robot), sensor, move_rad_s=SPEED)  # type: ignore[arg-type]
    assert not report.check("state_stream").passed
    assert "does not increase" in report.check("state_stream").detail
    assert report.check("motion").detail == "not tried: an earlier check failed"

    class Faulted(Wrapped):
        def read_state(self, timeout_s: float) -> RobotState:
            return dataclasses.replace(self.inner.read_state(timeout_s), fault="protective stop")

    faulted = check_cell(Faulted(robot), sensor)  # type: ignore[arg-type]
    assert faulted.check("state_stream").passed and not faulted.check("state_normal").passed
    assert "protective stop" in faulted.check("state_normal").detail

    class SendsNaN(Wrapped):
        def command_speed(self, qd, a, t):
            return None  # a driver that does not refuse (and does not raise)

    assert not check_cell(SendsNaN(robot), sensor).check("driver_clamps").passed

    class Silent:
        rate_hz, stalled = sensor.rate_hz, True

        def read_samples(self, timeout_s):
            return np.zeros(0), np.zeros(0, np.int64)

    silent = check_cell(robot, Silent())  # type: ignore[arg-type]
    assert not silent.check("sensor_stream").passed
    assert "samples in" in silent.check("sensor_stream").detail


def test_commands_clamped_in_driver(cell: tuple[Robot, ForceSensor]) -> None:
    robot, _ = cell
    vmax = robot.limits.max_speed_vector_rad_s
    sent = robot.command_speed(np.full(6, 10.0), 100.0, 1.0)
    assert np.array_equal(sent.qd_rad_s, vmax)
    assert sent.speed_clamped and sent.accel_clamped and sent.t_clamped
    assert sent.accel_rad_s2 == robot.limits.max_accel_rad_s2
    assert sent.t_s <= 3 * robot.cycle_s + 1e-12
    robot.stop(4.0)
    for bad in (np.nan, np.inf):
        with pytest.raises(BadCommandError):
            robot.command_speed(np.array([bad, 0, 0, 0, 0, 0]), 1.0, robot.cycle_s)


def test_registry() -> None:
    class UnknownConfig:
        pass

    with pytest.raises(ValueError, match="no robot backend registered for UnknownConfig"):
        make_robot(UnknownConfig())
    with pytest.raises(ValueError, match="no sensor backend"):
        make_sensor(UnknownConfig())
    with pytest.raises(TypeError):
        register_backend(UnknownConfig)(int)
    with pytest.raises(ValueError, match="registered"):
        register_backend(SimRobotConfig)(SimRobot)
    assert isinstance(make_robot(URRobotConfig("192.0.2.1")), URRobot)
    assert isinstance(make_sensor(FDC2214SerialConfig("loop://")), FDC2214SerialSensor)


def test_limits_and_window() -> None:
    with pytest.raises(ValueError):
        RobotLimits(max_speedj_t_cycles=5)
    with pytest.raises(ValueError):
        RobotLimits(q_window_rad=((1.0, 0.0),) * 6)
    lim = RobotLimits(max_speed_rad_s=0.1, q_window_rad=((-1.0, 1.0),) * 6)
    sent = limit_command(np.array([0.05, -0.5, 0, 0, 0, 0]), 1.0, 0.005, lim, 0.008)
    assert sent.qd_rad_s.tolist() == [0.05, -0.1, 0, 0, 0, 0] and sent.speed_clamped
    assert sent.t_s == 0.005 and not sent.t_clamped
    robot = make_robot(SimRobotConfig(limits=lim))
    ok = RobotState(0.0, np.zeros(6), np.zeros(6), np.zeros(6))
    assert robot.check_state(ok) is None
    assert robot.check_state(dataclasses.replace(ok, safety_mode=3)) == "protective_stop"
    assert robot.check_state(dataclasses.replace(ok, robot_mode=5)) == "protective_stop"
    assert robot.check_state(dataclasses.replace(ok, q_rad=np.full(6, 1.5))) == "q_window"


def test_sim_is_deterministic() -> None:
    def trace() -> list[float]:
        with _sim() as (robot, _):
            out = []
            for _ in range(50):
                s = robot.read_state(1.0)
                robot.command_speed(np.array([SPEED, 0, 0, 0, 0, 0]), 2.0, 0.03)
                out.append(float(s.current_a[0]))
            return out

    assert trace() == trace()


def _port_30004_free() -> bool:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(("127.0.0.1", 30004))
        return True
    except OSError:
        return False
    finally:
        sock.close()


def test_ur_rtde_state_source() -> None:
    """URRobot with SDU's ur-rtde RTDEReceiveInterface (port 30004 only) as its state source."""
    pytest.importorskip("rtde_receive")
    if not _port_30004_free():
        pytest.skip("127.0.0.1:30004 is busy; ur-rtde can only connect to port 30004")
    with FakeURProcess(rtde_port=30004, plant="twin") as fake:
        cfg = URRobotConfig("127.0.0.1", script_port=fake.script_port, rtde_client="ur_rtde")
        with make_robot(cfg) as robot:
            assert isinstance(robot, URRobot)
            states = _states(robot, 10)
            ts = np.diff([s.timestamp_s for s in states])
            assert np.all(ts > 0) and robot.check_state(states[-1]) is None
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                robot.command_speed(np.array([SPEED, 0, 0, 0, 0, 0]), 2.0, 0.024)
                state = robot.read_state(0.1)
                if state.qd_rad_s[0] > 0.9 * SPEED:
                    break
            assert state.qd_rad_s[0] > 0.9 * SPEED
            robot.stop(4.0)
            assert not math.isnan(states[0].current_a[0])
