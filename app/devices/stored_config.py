"""Typed device configs from a stored device (backend name + JSON config, as the web service keeps
them), with errors that name the field.

What a backend name means comes from :mod:`app.devices.registry` (the built-in ones:
:mod:`app.devices.builtin_backends`): robots driven through the run executor (``"ur"``: a UR10 /
URSim over the network; ``"fake-ur"``: the fake controller with the twin behind it, its FDC2214
fake bridge included), hardware sensors (``"fdc2214"``). ``"sim"`` devices need no config here
(the twin runs batched, not through the executor).

Besides its driver's fields a robot's config may hold an ``"executor"`` object with
:class:`~app.devices.executor.ExecutorSettings` fields that belong to the cell, not to a run
(:class:`CellExecutorOptions`: ``realtime``, ``state_timeout_cycles`` — at most 3 on a ``ur``
robot, the issue's fail-safe; a fake-ur cell may wait longer on a loaded test machine —,
``max_duration_s``, ``fault_decel_rad_s2``, ``after_fault_record_s``, ``first_state_timeout_s``,
``settle_cycles``).
"""

from __future__ import annotations

import ipaddress
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from . import registry
from .base import RobotLimits
from .config import UR10_RATED_JOINT_SPEED_DEG_S, UR_JOINT_RANGE_RAD
from .registry import BackendSpec
from .validation import DeviceConfigError, check_keys, fields_of, validate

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


@dataclass(frozen=True)
class RobotDevice:
    """A robot device's driver config and its cell's executor options."""

    backend: str
    config: Any
    executor: dict[str, Any] = field(default_factory=dict)


def driven_robot_backends() -> list[str]:
    """Stored robot backend names whose runs go through the run executor (a typed config)."""
    return registry.names("robot", lambda s: s.driven)


def hardware_sensor_backends() -> list[str]:
    """Stored sensor backend names with a typed config (a driver reads them)."""
    return registry.names("sensor", lambda s: s.config_cls is not None)


def _driven_robot(backend: str) -> BackendSpec:
    spec = registry.spec("robot", backend)
    if spec is None or not spec.driven:
        raise DeviceConfigError(
            f"robot backend {backend!r} does not run through the executor "
            f"(known: {', '.join(driven_robot_backends())})"
        )
    return spec


def robot_device(backend: str, config: Mapping[str, Any] | None) -> RobotDevice:
    """The typed driver config of a stored robot device.

    Raises:
        DeviceConfigError: unknown backend, unknown keys, wrong types or values (named).
    """
    spec = _driven_robot(backend)
    cfg = dict(config or {})
    executor = cfg.pop("executor", None) or {}
    if not isinstance(executor, Mapping):
        raise DeviceConfigError(f"{backend} device config.executor: must be an object")
    options = validate(CellExecutorOptions, executor, backend, under=("executor",))
    if spec.hardware and options.state_timeout_cycles > REAL_ROBOT_MAX_STATE_TIMEOUT_CYCLES:
        raise DeviceConfigError(
            f"{backend} device config.executor.state_timeout_cycles: at most "
            f"{REAL_ROBOT_MAX_STATE_TIMEOUT_CYCLES:g} on a real robot (no state for 3 cycles must "
            f"stop it); longer timeouts are for fake-ur cells on loaded test machines only"
        )
    if isinstance(cfg.get("limits"), Mapping):
        check_keys(cfg["limits"], fields_of(RobotLimits), f"{backend} device config.limits")
        stated = cfg["limits"].get("n_joints", spec.n_joints)
        if stated != spec.n_joints:
            raise DeviceConfigError(
                f"{backend} device config.limits.n_joints: a "
                f"{spec.arm or spec.model or backend} has {spec.n_joints} joints, not {stated!r}"
            )
        cfg["limits"] = {**cfg["limits"], "n_joints": spec.n_joints}
    if spec.parse is not None:
        typed: Any = spec.parse(cfg)
    else:
        assert spec.config_cls is not None  # driven
        check_keys(cfg, fields_of(spec.config_cls), f"{backend} device config")
        typed = validate(spec.config_cls, cfg, backend)
    if typed.limits.n_joints != spec.n_joints:
        raise DeviceConfigError(
            f"{backend} device config.limits: {typed.limits.n_joints} joints, but a "
            f"{spec.arm or spec.model or backend} has {spec.n_joints}"
        )
    if spec.rated_speed_deg_s is not None:
        check_rated_limits(
            backend,
            typed.limits,
            real=spec.hardware,
            rated_speed_deg_s=spec.rated_speed_deg_s,
            joint_range_rad=float(spec.joint_range_rad or UR_JOINT_RANGE_RAD),
            model=spec.arm or spec.model or backend,
        )
    elif spec.hardware and typed.limits.q_window_rad is None:
        raise DeviceConfigError(
            f"{backend} device config.limits.q_window_rad: required on a real robot — "
            f"{spec.n_joints} (low, high) pairs in rad; the executor stops the arm when it "
            "leaves them"
        )
    return RobotDevice(backend, typed, options.model_dump(exclude_unset=True))


def check_rated_limits(
    backend: str,
    limits: RobotLimits,
    *,
    real: bool,
    rated_speed_deg_s: Sequence[float] = UR10_RATED_JOINT_SPEED_DEG_S,
    joint_range_rad: float = UR_JOINT_RANGE_RAD,
    model: str = "UR10",
) -> None:
    """Refuse limits beyond the arm's rating (the UR10's by default): a joint speed above its
    rated speed (``rated_speed_deg_s``, °/s), a joint window outside the joints' range
    (±``joint_range_rad``) or, on a real robot (``real``), no joint window at all (the executor
    stops the arm when it leaves the window; without one nothing bounds where a run may drive
    it).

    Raises:
        DeviceConfigError: naming the field and joint, e.g.
            ``config.limits.max_speed_rad_s[1]``.
    """
    speeds = limits.max_speed_vector_rad_s
    rated_deg = np.asarray(rated_speed_deg_s, float)
    rated = np.deg2rad(rated_deg)
    for j in np.flatnonzero(speeds > rated * (1.0 + 1e-9)):
        raise DeviceConfigError(
            f"{backend} device config.limits.max_speed_rad_s[{j}]: joint {j + 1} at "
            f"{speeds[j]:g} rad/s ({np.rad2deg(speeds[j]):.1f} °/s) exceeds the {model}'s rated "
            f"{rated[j]:.4f} rad/s ({rated_deg[j]:g} °/s)"
        )
    if limits.q_window_rad is None:
        if real:
            raise DeviceConfigError(
                f"{backend} device config.limits.q_window_rad: required on a real robot — "
                f"{len(rated_deg)} (low, high) pairs in rad; the executor stops the arm when it "
                "leaves them"
            )
        return
    window = np.asarray(limits.q_window_rad, float)
    for j in np.flatnonzero(np.any(np.abs(window) > joint_range_rad, axis=1)):
        raise DeviceConfigError(
            f"{backend} device config.limits.q_window_rad[{j}]: {window[j].tolist()} rad lies "
            f"outside joint {j + 1}'s range ±{joint_range_rad:.4f} rad "
            f"(±{np.rad2deg(joint_range_rad):.0f}°)"
        )


def sensor_config(backend: str, config: Mapping[str, Any] | None) -> Any:
    """The typed config of a stored sensor device.

    Raises:
        DeviceConfigError: unknown backend, unknown keys, wrong types or values (named).
    """
    spec = registry.spec("sensor", backend)
    if spec is None or spec.config_cls is None:
        raise DeviceConfigError(
            f"sensor backend {backend!r} is not a hardware sensor "
            f"(known: {', '.join(hardware_sensor_backends())})"
        )
    cfg = dict(config or {})
    if spec.parse is not None:
        return spec.parse(cfg)
    check_keys(cfg, fields_of(spec.config_cls), f"{backend} device config")
    return validate(spec.config_cls, cfg, backend)


def check_pairing(robot_backend: str, sensor_backend: str | None) -> None:
    """Check that a robot backend and a sensor device's backend form a cell the executor
    can run (the robot's config is :func:`robot_device`'s business): the robot's spec says which
    sensors it pairs with (:meth:`~app.devices.registry.BackendSpec.accepts_sensor`).

    Raises:
        DeviceConfigError: the sensor does not fit the robot.
    """
    robot = _driven_robot(robot_backend)
    sensor = None if sensor_backend is None else registry.spec("sensor", sensor_backend)
    if robot.accepts_sensor(sensor, sensor_backend):
        return
    got = "none" if sensor_backend is None else repr(sensor_backend)
    if robot.pairs_with is not None:
        extra = "none or one of " if robot.own_sensor else "one of "
        raise DeviceConfigError(
            f"a {robot_backend} robot reads its own {robot.own_sensor}; the sensor device "
            f"must be {extra}{', '.join(sorted(robot.pairs_with))}, not {got}"
            if robot.own_sensor
            else f"a {robot_backend!r} robot pairs with {extra}"
            f"{', '.join(sorted(robot.pairs_with))}, got {got}"
        )
    hardware = registry.names("sensor", lambda s: s.hardware)
    raise DeviceConfigError(
        f"a {robot_backend!r} robot needs a hardware sensor device ({', '.join(hardware)}), "
        f"got {got}"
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
    if kind == "robot" and backend in driven_robot_backends():
        typed = robot_device(backend, config).config
        host = getattr(typed, "host", None)
        if host is not None and allowed_hosts is not None:
            check_allowed_host(host, allowed_hosts, f"{backend} device config.host")
    elif kind == "sensor" and backend in hardware_sensor_backends():
        port = getattr(sensor_config(backend, config), "port", None)
        if port is None:
            return
        port = str(port)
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
