"""Typed device configs from a stored device (backend name + JSON config, as the web service keeps
them), with errors that name the field.

Robot backends: ``"ur"`` (:class:`~app.devices.config.URRobotConfig`: a UR10 / URSim over the
network) and ``"fake-ur"`` (:class:`~app.devices.config.FakeURRobotConfig`: the fake controller
with the twin behind it, its FDC2214 fake bridge included). Sensor backend: ``"fdc2214"``
(:class:`~app.devices.config.FDC2214SerialConfig`). ``"sim"`` devices need no config here (the
twin runs batched, not through the executor).

Besides its driver's fields a robot's config may hold an ``"executor"`` object with
:class:`~app.devices.executor.ExecutorSettings` fields that belong to the cell, not to a run
(:class:`CellExecutorOptions`: ``realtime``, ``state_timeout_cycles`` — at most 3 on a ``ur``
robot, the issue's fail-safe; a fake-ur cell may wait longer on a loaded test machine —,
``max_duration_s``, ``fault_decel_rad_s2``, ``after_fault_record_s``, ``first_state_timeout_s``,
``settle_cycles``).
"""

from __future__ import annotations

import dataclasses
import ipaddress
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal
from urllib.parse import urlsplit

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from .base import RobotLimits
from .config import (
    UR10_RATED_JOINT_SPEED_DEG_S,
    UR_JOINT_RANGE_RAD,
    FakeURRobotConfig,
    FDC2214SerialConfig,
    URRobotConfig,
)

ROBOT_BACKENDS: dict[str, type] = {"ur": URRobotConfig, "fake-ur": FakeURRobotConfig}
"""Robot backends run through the run executor, by stored backend name."""
SENSOR_BACKENDS: dict[str, type] = {"fdc2214": FDC2214SerialConfig}
"""Sensor backends, by stored backend name."""


REAL_ROBOT_MAX_STATE_TIMEOUT_CYCLES = 3.0
"""A ``ur`` robot's state timeout may not exceed this many cycles (the issue's fail-safe)."""


class CellExecutorOptions(BaseModel):
    """ExecutorSettings fields a robot device's ``"executor"`` object may set (SI)."""

    model_config = ConfigDict(extra="forbid")

    realtime: bool = False
    state_timeout_cycles: float = Field(default=3.0, gt=0, le=50.0)
    max_duration_s: float = Field(default=60.0, gt=0)
    fault_decel_rad_s2: float = Field(default=4.0, gt=0)
    after_fault_record_s: float = Field(default=0.3, ge=0)
    first_state_timeout_s: float = Field(default=2.0, gt=0)
    settle_cycles: int = Field(default=10, ge=0)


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


class DeviceConfigError(ValueError):
    """A stored device config that does not describe a usable device; the message names the
    field (``config.limits.max_speed_rad_s: ...``)."""


@dataclass(frozen=True)
class RobotDevice:
    """A robot device's driver config and its cell's executor options."""

    backend: str
    config: Any
    executor: dict[str, Any] = field(default_factory=dict)


def _loc(loc: tuple[Any, ...]) -> str:
    return ".".join(["config", *(str(p) for p in loc)])


def _check_keys(config: Mapping[str, Any], allowed: set[str] | frozenset[str], where: str) -> None:
    unknown = sorted(set(config) - set(allowed))
    if unknown:
        raise DeviceConfigError(
            f"{where}: unknown key(s) {', '.join(map(repr, unknown))} "
            f"(allowed: {', '.join(sorted(allowed))})"
        )


def _validate(
    cls: type, config: Mapping[str, Any], backend: str, under: tuple[str, ...] = ()
) -> Any:
    """``config`` as a ``cls``; errors name the field, below ``config.<under>``."""
    try:
        return TypeAdapter(cls).validate_python(dict(config))
    except ValidationError as exc:
        first = exc.errors()[0]
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise DeviceConfigError(
            f"{backend} device {_loc((*under, *first['loc']))}: {first['msg']}{more}"
        ) from exc


def _fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def robot_device(backend: str, config: Mapping[str, Any] | None) -> RobotDevice:
    """The typed driver config of a stored robot device.

    Raises:
        DeviceConfigError: unknown backend, unknown keys, wrong types or values (named).
    """
    if backend not in ROBOT_BACKENDS:
        raise DeviceConfigError(
            f"robot backend {backend!r} does not run through the executor "
            f"(known: {', '.join(sorted(ROBOT_BACKENDS))})"
        )
    cfg = dict(config or {})
    executor = cfg.pop("executor", None) or {}
    if not isinstance(executor, Mapping):
        raise DeviceConfigError(f"{backend} device config.executor: must be an object")
    options = _validate(CellExecutorOptions, executor, backend, under=("executor",))
    if backend == "ur" and options.state_timeout_cycles > REAL_ROBOT_MAX_STATE_TIMEOUT_CYCLES:
        raise DeviceConfigError(
            f"{backend} device config.executor.state_timeout_cycles: at most "
            f"{REAL_ROBOT_MAX_STATE_TIMEOUT_CYCLES:g} on a real robot (no state for 3 cycles must "
            f"stop it); longer timeouts are for fake-ur cells on loaded test machines only"
        )
    if isinstance(cfg.get("limits"), Mapping):
        _check_keys(cfg["limits"], _fields(RobotLimits), f"{backend} device config.limits")
    cls = ROBOT_BACKENDS[backend]
    if cls is FakeURRobotConfig:
        fields = _validate(_FakeURIn, cfg, backend)
        if fields.faults:
            from .fake_ur.server import FaultConfig

            _check_keys(fields.faults, _fields(FaultConfig), f"{backend} device config.faults")
        typed: Any = FakeURRobotConfig(**dict(fields))
    else:
        _check_keys(cfg, _fields(cls), f"{backend} device config")
        typed = _validate(cls, cfg, backend)
    check_rated_limits(backend, typed.limits, real=backend == "ur")
    return RobotDevice(backend, typed, options.model_dump(exclude_unset=True))


def check_rated_limits(backend: str, limits: RobotLimits, *, real: bool) -> None:
    """Refuse limits beyond the UR10's rating: a joint speed above its rated speed
    (:data:`~app.devices.config.UR10_RATED_JOINT_SPEED_DEG_S`), a joint window outside the
    joints' ±360° or, on a real robot (``real``), no joint window at all (the executor stops the
    arm when it leaves the window; without one nothing bounds where a run may drive it).

    Raises:
        DeviceConfigError: naming the field and joint, e.g.
            ``config.limits.max_speed_rad_s[1]``.
    """
    speeds = limits.max_speed_vector_rad_s
    rated = np.deg2rad(np.asarray(UR10_RATED_JOINT_SPEED_DEG_S))
    for j in np.flatnonzero(speeds > rated * (1.0 + 1e-9)):
        raise DeviceConfigError(
            f"{backend} device config.limits.max_speed_rad_s[{j}]: joint {j + 1} at "
            f"{speeds[j]:g} rad/s ({np.rad2deg(speeds[j]):.1f} °/s) exceeds the UR10's rated "
            f"{rated[j]:.4f} rad/s ({UR10_RATED_JOINT_SPEED_DEG_S[j]:g} °/s)"
        )
    if limits.q_window_rad is None:
        if real:
            raise DeviceConfigError(
                f"{backend} device config.limits.q_window_rad: required on a real robot — 6 "
                f"(low, high) pairs in rad; the executor stops the arm when it leaves them"
            )
        return
    window = np.asarray(limits.q_window_rad, float)
    for j in np.flatnonzero(np.any(np.abs(window) > UR_JOINT_RANGE_RAD, axis=1)):
        raise DeviceConfigError(
            f"{backend} device config.limits.q_window_rad[{j}]: {window[j].tolist()} rad lies "
            f"outside joint {j + 1}'s range ±{UR_JOINT_RANGE_RAD:.4f} rad (±360°)"
        )


def sensor_config(backend: str, config: Mapping[str, Any] | None) -> Any:
    """The typed config of a stored sensor device.

    Raises:
        DeviceConfigError: unknown backend, unknown keys, wrong types or values (named).
    """
    if backend not in SENSOR_BACKENDS:
        raise DeviceConfigError(
            f"sensor backend {backend!r} is not a hardware sensor "
            f"(known: {', '.join(sorted(SENSOR_BACKENDS))})"
        )
    cls = SENSOR_BACKENDS[backend]
    cfg = dict(config or {})
    _check_keys(cfg, _fields(cls), f"{backend} device config")
    return _validate(cls, cfg, backend)


FAKE_UR_SENSOR_BACKENDS = frozenset({"fake-bridge", "sim"})
"""Sensor devices that may stand for a fake-ur robot's own fake bridge (the twin's sensor)."""


def check_cell(robot_backend: str, sensor_backend: str | None) -> None:
    """Check that a robot backend and a sensor device's backend form a cell the executor
    can run (the robot's config is :func:`robot_device`'s business).

    Raises:
        DeviceConfigError: the sensor does not fit the robot.
    """
    if robot_backend == "fake-ur":
        if sensor_backend is not None and sensor_backend not in FAKE_UR_SENSOR_BACKENDS:
            raise DeviceConfigError(
                f"a fake-ur robot reads its own fake FDC2214 bridge; the sensor device must be "
                f"none or one of {', '.join(sorted(FAKE_UR_SENSOR_BACKENDS))}, "
                f"not {sensor_backend!r}"
            )
    elif sensor_backend not in SENSOR_BACKENDS:
        raise DeviceConfigError(
            f"a {robot_backend!r} robot needs a hardware sensor device "
            f"({', '.join(sorted(SENSOR_BACKENDS))}), got "
            f"{'none' if sensor_backend is None else repr(sensor_backend)}"
        )


def validate_device(
    kind: str,
    backend: str,
    config: Mapping[str, Any] | None,
    *,
    allowed_hosts: Sequence[str] | None = None,
) -> None:
    """Check a device before it is stored: hardware backends must have a valid config; other
    backends (``"sim"``, names a later driver will claim) are accepted as they are.

    ``allowed_hosts`` (the server's ``DRIFTGUARD_DEVICE_HOSTS``): the hosts and networks a
    robot's ``host`` or a sensor's network port may name — the worker connects to what is
    stored, so an open choice would let anyone make it reach any host (SSRF). ``None``: no
    host check (the command line, tests). A sensor's ``port`` must be a serial device
    (``/dev/…``) or ``socket://host:port`` / ``rfc2217://host:port``.

    Raises:
        DeviceConfigError: see :func:`robot_device` / :func:`sensor_config`; a host outside
            ``allowed_hosts`` or a port of another kind, naming the field.
    """
    if kind == "robot" and backend in ROBOT_BACKENDS:
        typed = robot_device(backend, config).config
        host = getattr(typed, "host", None)
        if host is not None and allowed_hosts is not None:
            check_allowed_host(host, allowed_hosts, f"{backend} device config.host")
    elif kind == "sensor" and backend in SENSOR_BACKENDS:
        port = str(sensor_config(backend, config).port)
        if port.startswith("/dev/"):
            return
        url = urlsplit(port)
        if url.scheme not in NETWORK_PORT_SCHEMES or not url.hostname:
            raise DeviceConfigError(
                f"{backend} device config.port: {port!r} is neither a serial device (/dev/…) "
                f"nor {' / '.join(s + '://host:port' for s in NETWORK_PORT_SCHEMES)}"
            )
        if allowed_hosts is not None:
            check_allowed_host(url.hostname, allowed_hosts, f"{backend} device config.port")


#: pyserial URL schemes a sensor port may use besides a device path (a serial-to-TCP bridge)
NETWORK_PORT_SCHEMES = ("socket", "rfc2217")


def check_allowed_host(host: str, allowed: Sequence[str], where: str) -> None:
    """Refuse ``host`` unless it is one of ``allowed`` (names, compared case-blind, or IP
    addresses / networks such as ``192.168.10.0/24``).

    Raises:
        DeviceConfigError: naming ``where`` and the allow-list.
    """
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        address = None
    for entry in allowed:
        entry = entry.strip()
        if not entry:
            continue
        try:
            network = ipaddress.ip_network(entry, strict=False)
        except ValueError:
            if address is None and entry.lower() == host.lower():
                return
            continue
        if address is not None and address.version == network.version and address in network:
            return
    raise DeviceConfigError(
        f"{where}: host {host!r} is not in the server's device allow-list "
        f"(DRIFTGUARD_DEVICE_HOSTS = {', '.join(a for a in allowed if a.strip()) or 'empty'})"
    )
