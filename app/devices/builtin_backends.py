"""The backends DriftGuard ships, registered in :mod:`app.devices.registry` on first use.

========================  ======  ====================================================  ========
name                      kind    what                                                  executor
========================  ======  ====================================================  ========
``sim``                   robot   the UR10 twin, batched in-process (no driver)         twin
``ur``                    robot   a UR10 / URSim over RTDE + URScript (hardware)        cell
``fake-ur``               robot   the fake UR controller with the twin and its fake     cell
                                  FDC2214 bridge behind it
``sim``                   sensor  the twin's forearm surrogate
``fdc2214``               sensor  the FDC2214 serial bridge (hardware)
``fake-bridge``           sensor  stands for the fake UR's own bridge in a cell
========================  ======  ====================================================  ========
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.devices.base import RobotLimits
from app.devices.config import (
    UR10_RATED_JOINT_SPEED_DEG_S,
    UR_JOINT_RANGE_RAD,
    FakeURRobotConfig,
    FDC2214SerialConfig,
    URRobotConfig,
)
from app.devices.registry import BackendSpec, register
from app.devices.validation import check_keys, fields_of, validate

UR10 = "UR10 CB3"


class _FakeURIn(BaseModel):
    """The stored fields of a fake-ur robot (the twin's parameters are the defaults)."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)

    model: Literal["cb3", "e-series"] = "cb3"
    plant: Literal["twin", "kinematic"] = "twin"
    q0_rad: tuple[float, float, float, float, float, float] | None = None
    seed: int = 0
    limits: RobotLimits = Field(default_factory=RobotLimits)
    faults: dict[str, Any] = Field(default_factory=dict)
    realtime: bool = False
    fake_bridge: Literal[True] = True


def parse_fake_ur(cfg: Mapping[str, Any]) -> FakeURRobotConfig:
    """A fake-ur robot's stored config (the twin's parameters are the defaults), typed."""
    fields = validate(_FakeURIn, cfg, "fake-ur")
    if fields.faults:
        from app.devices.fake_ur.server import FaultConfig

        check_keys(fields.faults, fields_of(FaultConfig), "fake-ur device config.faults")
    return FakeURRobotConfig(**dict(fields))


register(
    BackendSpec(
        "sim",
        "robot",
        "UR10 twin (built-in simulation)",
        executor="twin",
        model=f"{UR10} — simulated (DriftGuard collision twin)",
        arm="UR10",
    )
)
register(
    BackendSpec(
        "ur",
        "robot",
        "UR10 over RTDE + URScript",
        config_cls=URRobotConfig,
        hardware=True,
        executor="cell",
        model=UR10,
        arm="UR10",
        rated_speed_deg_s=tuple(UR10_RATED_JOINT_SPEED_DEG_S),
        joint_range_rad=UR_JOINT_RANGE_RAD,
    )
)
register(
    BackendSpec(
        "fake-ur",
        "robot",
        "fake UR controller (twin plant)",
        config_cls=FakeURRobotConfig,
        executor="cell",
        pairs_with=frozenset({"fake-bridge", "sim"}),
        own_sensor="fake FDC2214 bridge",
        parse=parse_fake_ur,
        model=f"{UR10} (fake controller)",
        arm="UR10",
        rated_speed_deg_s=tuple(UR10_RATED_JOINT_SPEED_DEG_S),
        joint_range_rad=UR_JOINT_RANGE_RAD,
    )
)
register(BackendSpec("sim", "sensor", "forearm surrogate twin"))
register(
    BackendSpec(
        "fdc2214", "sensor", "FDC2214 serial bridge", config_cls=FDC2214SerialConfig, hardware=True
    )
)
register(BackendSpec("fake-bridge", "sensor", "the fake UR's FDC2214 bridge"))
