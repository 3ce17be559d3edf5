"""One backend registry (#11 item 5): a new arm is registered from its own module — here a toy
7-joint arm and its sensor, defined in this test — without editing any existing module, and
every place that needs a backend reads the registry: stored-config validation (the device
API), cell pairing, the job system's executors, whether runs are physical, and the device
check (``app.devices.check.check_cell``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from app.devices import registry
from app.devices.base import (
    ForceSensor,
    Robot,
    RobotLimits,
    RobotState,
    SentCommand,
    limit_command,
    register_backend,
)
from app.devices.cell import open_cell
from app.devices.check import check_cell
from app.devices.registry import BackendSpec
from app.devices.stored_config import (
    DeviceConfigError,
    check_pairing,
    driven_robot_backends,
    robot_device,
    sensor_config,
)
from app.jobs.device_executor import DeviceExecutor
from app.jobs.system import default_executors
from tests.auth_helpers import sign_in

N = 7


@dataclass(frozen=True)
class ToyArmConfig:
    """A kinematic 7-joint arm on a simulated clock."""

    cycle_s: float = 0.004
    limits: RobotLimits = field(
        default_factory=lambda: RobotLimits(n_joints=N, max_speed_rad_s=0.5)
    )


@dataclass(frozen=True)
class ToyCountsConfig:
    """A sensor of constant counts plus a ramp, on the host clock."""

    rate_hz: float = 500.0


@register_backend(ToyArmConfig)
class ToyArm(Robot):
    def __init__(self, config: ToyArmConfig) -> None:
        self.config, self.limits = config, config.limits
        self.t, self.q, self.qd, self.decel = 0.0, np.zeros(N), np.zeros(N), 0.0

    @property
    def cycle_s(self) -> float:
        return self.config.cycle_s

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    def read_state(self, timeout_s: float) -> RobotState:
        self.t += self.cycle_s
        if self.decel:
            step = self.decel * self.cycle_s
            self.qd = np.sign(self.qd) * np.maximum(np.abs(self.qd) - step, 0.0)
        self.q = self.q + self.qd * self.cycle_s
        return RobotState(self.t, self.q.copy(), self.qd.copy(), 0.1 + self.qd)

    def command_speed(self, qd_rad_s: np.ndarray, accel_rad_s2: float, t_s: float) -> SentCommand:
        sent = limit_command(qd_rad_s, accel_rad_s2, t_s, self.limits, self.cycle_s)
        self.qd, self.decel = sent.qd_rad_s.copy(), 0.0
        return sent

    def stop(self, decel_rad_s2: float) -> None:
        self.decel = decel_rad_s2


@register_backend(ToyCountsConfig)
class ToyCounts(ForceSensor):
    time_base = "robot"

    def __init__(self, config: ToyCountsConfig) -> None:
        self.rate_hz, self.n = config.rate_hz, 0

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def read_samples(self, timeout_s: float) -> tuple[np.ndarray, np.ndarray]:
        k = np.arange(self.n, self.n + 2)  # two samples per 4 ms robot cycle: 500 Hz
        self.n += 2
        return k / self.rate_hz, (40_000_000 + k).astype(np.int64)

    @property
    def stalled(self) -> bool:
        return False

    def stats(self) -> dict[str, Any]:
        return {"samples": self.n}


TOY_ARM = BackendSpec(
    "toy7",
    "robot",
    "toy 7-joint arm",
    config_cls=ToyArmConfig,
    hardware=True,
    executor="cell",
    pairs_with=frozenset({"toy-counts"}),
    n_joints=N,
    model="Toy7",
)
TOY_COUNTS = BackendSpec(
    "toy-counts", "sensor", "toy counts", config_cls=ToyCountsConfig, hardware=True
)


@pytest.fixture
def toy() -> Iterator[None]:
    registry.register(TOY_ARM)
    registry.register(TOY_COUNTS)
    try:
        yield
    finally:
        registry.unregister("robot", "toy7")
        registry.unregister("sensor", "toy-counts")


def test_the_builtin_backends_are_in_the_registry() -> None:
    robots = {s.name: s for s in registry.specs("robot")}
    assert set(robots) >= {"sim", "ur", "fake-ur"}
    assert robots["ur"].hardware and robots["ur"].driven and robots["ur"].model == "UR10 CB3"
    assert robots["sim"].executor == "twin" and not robots["sim"].driven
    assert robots["fake-ur"].own_sensor and not robots["fake-ur"].hardware
    assert registry.physical_runs("fake-ur") and not registry.physical_runs("sim")
    assert registry.physical_runs("kuka-someday")  # a record no driver claims is not the twin
    with pytest.raises(ValueError, match="is registered"):
        registry.register(dataclasses.replace(robots["ur"], label="another UR"))


def test_a_toy_seven_joint_arm_registers_without_editing_a_module(toy) -> None:
    assert "toy7" in driven_robot_backends()
    executors = default_executors()
    assert isinstance(executors["toy7"], DeviceExecutor)
    assert executors["toy7"] is executors["ur"]  # one cell executor for every driven arm
    assert registry.physical_runs("toy7")

    # stored JSON → typed config, with the spec's joint count and errors naming the field
    dev = robot_device("toy7", {"limits": {"max_speed_rad_s": 0.3, "q_window_rad": [[-1, 1]] * N}})
    assert dev.config.limits.n_joints == N
    assert dev.config.limits.max_speed_vector_rad_s.shape == (N,)
    with pytest.raises(DeviceConfigError, match=r"config\.limits\.n_joints: a Toy7 has 7 joints"):
        robot_device("toy7", {"limits": {"n_joints": 6}})
    with pytest.raises(DeviceConfigError, match=r"config\.limits\.q_window_rad: required"):
        robot_device("toy7", {})  # hardware: a joint window is required
    with pytest.raises(DeviceConfigError, match="unknown key"):
        robot_device("toy7", {"speed": 1})
    assert sensor_config("toy-counts", {"rate_hz": 500.0}) == ToyCountsConfig(500.0)

    # pairing comes from the spec
    check_pairing("toy7", "toy-counts")
    for bad in ("fdc2214", None):
        with pytest.raises(DeviceConfigError, match="toy7"):
            check_pairing("toy7", bad)

    # the device check runs on the toy cell as on a UR, seven joints and a motion included
    with open_cell(dev.config, ToyCountsConfig()) as (robot, sensor):
        assert robot.n_joints == N
        report = check_cell(robot, sensor, move_rad_s=0.05)
    assert report.ok, report.as_json()
    assert report.n_joints == N and "7 joints" in report.check("state_stream").detail


def test_a_rating_needs_a_range_and_a_joint_count_mismatch_is_named() -> None:
    with pytest.raises(ValueError, match="needs joint_range_rad"):
        BackendSpec("r", "robot", "r", n_joints=N, rated_speed_deg_s=(90.0,) * N)

    @dataclass(frozen=True)
    class SixByDefault:  # a config class whose default limits forget the seventh joint
        cycle_s: float = 0.004
        limits: RobotLimits = field(default_factory=RobotLimits)

    spec = BackendSpec(
        "toy7r", "robot", "rated toy", config_cls=SixByDefault, executor="cell",
        pairs_with=frozenset({"toy-counts"}), n_joints=N, model="Toy7",
        rated_speed_deg_s=(90.0,) * N, joint_range_rad=6.0,
    )  # fmt: skip
    registry.register(spec)
    try:
        with pytest.raises(DeviceConfigError, match="6 joints, but a Toy7 has 7"):
            robot_device("toy7r", {})
    finally:
        registry.unregister("robot", "toy7r")


def test_the_device_api_validates_a_registered_arm(toy, web_client) -> None:
    sign_in(web_client)
    window = [[-1.0, 1.0]] * N
    ok = web_client.post(
        "/api/v1/devices",
        json={
            "kind": "robot",
            "name": "arm",
            "backend": "toy7",
            "config": {"limits": {"q_window_rad": window}},
        },
    )
    assert ok.status_code == 201, ok.text
    bad = web_client.post(
        "/api/v1/devices",
        json={
            "kind": "robot",
            "name": "arm",
            "backend": "toy7",
            "config": {"limits": {"n_joints": 6}},
        },
    )
    assert bad.status_code == 422 and "config.limits.n_joints" in bad.json()["detail"]
