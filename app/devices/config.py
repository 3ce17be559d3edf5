"""Typed configs of the device backends (build them with :func:`app.devices.base.make_robot` /
:func:`~app.devices.base.make_sensor`). SI units; every field has the unit in its name."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from app.core.params import PlantParams

from .base import RobotLimits

if TYPE_CHECKING:
    from .sim import SimRobot

URModel = Literal["cb3", "e-series"]
UR_RATE_HZ: dict[str, float] = {"cb3": 125.0, "e-series": 500.0}
"""Controller (and maximum RTDE) rate per model, Hz."""

UR10_RATED_JOINT_SPEED_DEG_S: tuple[float, ...] = (120.0, 120.0, 180.0, 180.0, 180.0, 180.0)
"""The UR10's (CB3 and e-Series) rated joint speeds, °/s: base and shoulder 120, elbow and wrists
180 (UR10 technical specifications; ``shared/reference/ur10_rtde_fdc2214.md``)."""

#: Largest joint window a ``q_window_rad`` may name, rad: UR joints turn ±360°.
UR_JOINT_RANGE_RAD = 2.0 * np.pi


@dataclass(frozen=True)
class SimRobotConfig:
    """The in-process twin as a robot, in simulated time (each ``read_state`` advances one cycle).

    ``plant``: scalar :class:`PlantParams`; ``q0_joint1_rad``: joint-1 start angle (the other
    joints at the paper's pose); ``seed``: noise seed.
    """

    cycle_s: float = 0.01
    physics_dt_s: float = 0.001
    plant: PlantParams = field(default_factory=PlantParams)
    q0_joint1_rad: float = 0.0
    seed: int = 0
    sensor_rate_hz: float = 250.0
    limits: RobotLimits = field(default_factory=RobotLimits)


@dataclass(frozen=True)
class SimSensorConfig:
    """The twin's FDC2214 on ``robot``'s plant (250 Hz counts on the robot's simulated clock)."""

    robot: SimRobot
    stall_after_s: float | None = None
    """Stop delivering samples after this much simulated time (a fault switch for tests)."""


@dataclass(frozen=True)
class URRobotConfig:
    """A UR over the network: RTDE state on ``rtde_port``, URScript ``speedj``/``stopj`` on
    ``script_port`` (30003, real-time interface).

    ``frequency_hz``: RTDE output rate (default: the model's controller rate, so every package
    is one controller tick); ``rtde_client``: ``"builtin"`` (:class:`~app.devices.rtde.client.
    RTDEClient`) or ``"ur_rtde"`` (SDU's ``RTDEReceiveInterface``, port 30004 only);
    ``connect_timeout_s``: TCP connect and RTDE handshake timeout.
    """

    host: str
    rtde_port: int = 30004
    script_port: int = 30003
    model: URModel = "cb3"
    frequency_hz: float | None = None
    rtde_client: Literal["builtin", "ur_rtde"] = "builtin"
    connect_timeout_s: float = 5.0
    limits: RobotLimits = field(default_factory=RobotLimits)

    @property
    def rate_hz(self) -> float:
        """The RTDE rate used, Hz."""
        return float(self.frequency_hz or UR_RATE_HZ[self.model])


@dataclass(frozen=True)
class FakeURRobotConfig:
    """The fake UR controller (``driftguard fake-ur``) in a child process, driven by a
    :class:`~app.devices.ur.URRobot` over loopback TCP: the network path with a twin behind it.

    ``plant``: ``"twin"`` (joint-1 physics and contact) or ``"kinematic"``; ``q0_rad``: start
    pose (default: the paper's pose); ``fake_bridge``: the child also runs the FDC2214 fake
    bridge on a pty (read :attr:`~app.devices.ur.FakeURRobot.bridge_port`); ``twin_params``,
    ``seed``: the twin plant's parameters; ``faults``: FaultConfig fields at start;
    ``realtime``: the fake's clock runs ``SCHED_FIFO`` where permitted (timing benchmarks).
    """

    model: URModel = "cb3"
    plant: Literal["twin", "kinematic"] = "twin"
    q0_rad: tuple[float, ...] | None = None
    fake_bridge: bool = True
    twin_params: PlantParams = field(default_factory=PlantParams)
    seed: int = 0
    limits: RobotLimits = field(default_factory=RobotLimits)
    faults: dict[str, Any] = field(default_factory=dict)
    realtime: bool = False

    def q0_array(self) -> np.ndarray | None:
        """``q0_rad`` as an array (None: the paper's pose)."""
        return None if self.q0_rad is None else np.asarray(self.q0_rad, float)


@dataclass(frozen=True)
class FDC2214SerialConfig:
    """The FDC2214 bridge on a serial port (``/dev/ttyACM0``, a pty, a pyserial URL).

    ``stall_timeout_s``: no sample for this long is a stalled stream (the executor stops).
    """

    port: str
    baud: int = 115200
    expected_rate_hz: float = 250.0
    stall_timeout_s: float = 0.1
    reconnect: bool = True
    require_checksum: bool = False
