"""Device interfaces of the hardware path: :class:`Robot`, :class:`ForceSensor`, and the registry
that builds a backend from its typed config (:func:`make_robot`, :func:`make_sensor`).

Every backend — the in-process twin (:mod:`app.devices.sim`), a UR over RTDE + URScript
(:mod:`app.devices.ur`, real robot, URSim or the fake controller) and the FDC2214 serial bridge
(:mod:`app.devices.fdc2214_sensor`) — implements one of the two small interfaces below and is
registered against its config class with :func:`register_backend`; fakes come out of the same
factory. Safety limits live inside the driver: :func:`limit_command` clamps every speed command
and :class:`SentCommand` reports what was actually sent.

Units: s, rad, rad/s, rad/s², A; sensor readings are raw FDC2214 counts (int64).
"""

from __future__ import annotations

import importlib
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Generic, Literal, Self, TypeVar

import numpy as np

N_JOINTS = 6
ROBOT_MODE_RUNNING = 7
"""UR ``robot_mode`` while the arm is powered, brakes released and running."""
SAFETY_MODE_NORMAL = 1
"""UR ``safety_mode`` NORMAL (2 = reduced, 3 = protective stop, ...)."""

TimeBase = Literal["robot", "host"]


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


class DeviceError(RuntimeError):
    """Base class of device failures."""


class StateTimeoutError(DeviceError):
    """No robot state arrived within the timeout."""


class BadCommandError(DeviceError, ValueError):
    """A computed command is not finite (NaN/inf) or malformed; nothing was sent."""


# --------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RobotState:
    """One robot state sample, SI units.

    ``timestamp_s``: robot clock (s since controller start, or simulated time); ``q_rad``,
    ``qd_rad_s``, ``current_a``: one value per joint (base first; :attr:`Robot.n_joints`);
    ``fault``: the driver-neutral fault state — ``None`` while the arm runs normally, else what
    its controller reports (``"protective stop"``, ``"emergency stop"``, …); any fault stops a
    run. ``robot_mode``/``safety_mode``: UR codes (7 = running, 1 = normal), kept because the
    UR drivers and the recording carry them; another arm's driver sets ``fault`` and leaves them.
    """

    timestamp_s: float
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    current_a: np.ndarray
    robot_mode: int = ROBOT_MODE_RUNNING
    safety_mode: int = SAFETY_MODE_NORMAL
    fault: str | None = None


@dataclass(frozen=True, eq=False)
class SentCommand:
    """What a driver actually sent for one ``command_speed`` call (after clamping).

    ``qd_rad_s`` (6,), ``accel_rad_s2`` and ``t_s`` as sent; ``requested_qd_rad_s`` the request;
    ``speed_clamped``/``accel_clamped``/``t_clamped`` say which limit acted.
    """

    qd_rad_s: np.ndarray
    accel_rad_s2: float
    t_s: float
    requested_qd_rad_s: np.ndarray
    speed_clamped: bool = False
    accel_clamped: bool = False
    t_clamped: bool = False

    @property
    def clamped(self) -> bool:
        """Whether any limit changed the request."""
        return self.speed_clamped or self.accel_clamped or self.t_clamped


@dataclass(frozen=True)
class RobotLimits:
    """Limits a robot driver enforces (SI).

    ``max_speed_rad_s``: per-joint |q̇| bound (scalar or ``n_joints`` values);
    ``max_accel_rad_s2``: bound on speedj's ``a``; ``max_speedj_t_cycles``: speedj's ``t`` is
    clamped to this many cycles (the dead-man: the robot halts by itself if the host dies);
    ``q_window_rad``: optional ``(low, high)`` per joint (``n_joints`` pairs, rad) the arm must
    stay inside; ``robot_modes`` / ``safety_modes``: the UR modes that count as normal;
    ``n_joints``: the arm's joints (6 for a UR; the backend's spec says).
    """

    max_speed_rad_s: float | tuple[float, ...] = float(np.deg2rad(20.0))
    max_accel_rad_s2: float = 4.0
    max_speedj_t_cycles: float = 3.0
    q_window_rad: tuple[tuple[float, float], ...] | None = None
    robot_modes: tuple[int, ...] = (ROBOT_MODE_RUNNING,)
    safety_modes: tuple[int, ...] = (SAFETY_MODE_NORMAL,)
    n_joints: int = N_JOINTS

    def __post_init__(self) -> None:
        if not isinstance(self.n_joints, int) or self.n_joints < 1:
            raise ValueError(f"n_joints must be a positive integer, got {self.n_joints!r}")
        try:
            speeds = np.broadcast_to(np.asarray(self.max_speed_rad_s, float), (self.n_joints,))
        except ValueError:
            raise ValueError(
                f"max_speed_rad_s must be one value or {self.n_joints}, "
                f"got {self.max_speed_rad_s!r}"
            ) from None
        if not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
            raise ValueError(f"max_speed_rad_s must be finite and positive, got {speeds}")
        if not (math.isfinite(self.max_accel_rad_s2) and self.max_accel_rad_s2 > 0):
            raise ValueError(f"max_accel_rad_s2 must be positive, got {self.max_accel_rad_s2}")
        if not 0 < self.max_speedj_t_cycles <= 3.0:
            raise ValueError("max_speedj_t_cycles must be in (0, 3]")
        if self.q_window_rad is not None:
            window = np.asarray(self.q_window_rad, float)
            if window.shape != (self.n_joints, 2) or np.any(window[:, 0] > window[:, 1]):
                raise ValueError(
                    f"q_window_rad must be {self.n_joints} (low, high) pairs with low ≤ high"
                )

    @property
    def max_speed_vector_rad_s(self) -> np.ndarray:
        """``max_speed_rad_s`` as an (``n_joints``,) array."""
        return np.broadcast_to(np.asarray(self.max_speed_rad_s, float), (self.n_joints,)).copy()


def q_window_around(
    q0_rad: np.ndarray, joint0_low_rad: float, joint0_high_rad: float, others_rad: float = 0.05
) -> tuple[tuple[float, float], ...]:
    """A ``q_window_rad``: joint 0 in [low, high], the other joints within ±``others_rad`` of
    ``q0_rad`` (rad)."""
    q0 = np.asarray(q0_rad, float)
    window = [(float(joint0_low_rad), float(joint0_high_rad))]
    window += [(float(q - others_rad), float(q + others_rad)) for q in q0[1:]]
    return tuple(window)


def limit_command(
    qd_rad_s: np.ndarray, accel_rad_s2: float, t_s: float, limits: RobotLimits, cycle_s: float
) -> SentCommand:
    """Clamp a speed command to ``limits``; the driver sends what this returns.

    Raises:
        BadCommandError: a speed, ``accel`` or ``t`` is NaN/inf, or ``qd`` is not one value per
            joint (``limits.n_joints``).
    """
    requested = np.asarray(qd_rad_s, dtype=float).reshape(-1)
    if requested.shape != (limits.n_joints,):
        raise BadCommandError(
            f"speed command must have {limits.n_joints} values, got {requested.shape}"
        )
    if not np.all(np.isfinite(requested)):
        raise BadCommandError(f"speed command is not finite: {requested.tolist()}")
    accel, t = float(accel_rad_s2), float(t_s)
    if not (math.isfinite(accel) and accel > 0):
        raise BadCommandError(f"acceleration must be finite and positive, got {accel_rad_s2}")
    if not (math.isfinite(t) and t > 0):
        raise BadCommandError(f"speedj t must be finite and positive, got {t_s}")
    vmax = limits.max_speed_vector_rad_s
    qd = np.clip(requested, -vmax, vmax)
    t_max = limits.max_speedj_t_cycles * cycle_s
    return SentCommand(
        qd_rad_s=qd,
        accel_rad_s2=min(accel, limits.max_accel_rad_s2),
        t_s=min(t, t_max),
        requested_qd_rad_s=requested,
        speed_clamped=bool(np.any(qd != requested)),
        accel_clamped=accel > limits.max_accel_rad_s2,
        t_clamped=t > t_max,
    )


# --------------------------------------------------------------------------------------------
# Interfaces
# --------------------------------------------------------------------------------------------


class Robot(ABC):
    """An arm (:attr:`n_joints` joints) streaming state every ``cycle_s`` and taking
    joint-speed commands.

    Use as a context manager (``with make_robot(cfg) as robot:``): :meth:`connect` on entry,
    :meth:`close` on exit, always (never rely on ``__del__``).
    """

    limits: RobotLimits

    @property
    def n_joints(self) -> int:
        """Joints per state and per command (its limits say; 6 for a UR)."""
        return self.limits.n_joints

    @property
    @abstractmethod
    def cycle_s(self) -> float:
        """State period, s (8 ms CB3, 2 ms e-Series, the twin's 10 ms)."""

    @abstractmethod
    def connect(self) -> None:
        """Open connections / start streaming."""

    @abstractmethod
    def close(self) -> None:
        """Release every connection and thread (idempotent)."""

    @abstractmethod
    def read_state(self, timeout_s: float) -> RobotState:
        """The next state sample (blocks until it arrives).

        Raises:
            StateTimeoutError: nothing within ``timeout_s`` s.
            DeviceError: the connection failed or a corrupted package arrived.
        """

    @abstractmethod
    def command_speed(self, qd_rad_s: np.ndarray, accel_rad_s2: float, t_s: float) -> SentCommand:
        """Send a joint-speed command (clamped to :attr:`limits`); returns what was sent.

        Raises:
            BadCommandError: the command is not finite; nothing was sent.
            DeviceError: the send failed.
        """

    @abstractmethod
    def stop(self, decel_rad_s2: float) -> None:
        """Decelerate every joint to rest at ``decel_rad_s2`` (``stopj``)."""

    def check_state(self, state: RobotState) -> str | None:
        """Fail-safe check of one state: ``"protective_stop"`` (a fault reported, or a robot or
        safety mode not normal), ``"q_window"`` (a joint outside
        :attr:`RobotLimits.q_window_rad`, or not one position per joint) or None."""
        lim = self.limits
        if state.fault is not None:
            return "protective_stop"
        if state.robot_mode not in lim.robot_modes or state.safety_mode not in lim.safety_modes:
            return "protective_stop"
        if lim.q_window_rad is not None:
            window = np.asarray(lim.q_window_rad, float)
            q = np.asarray(state.q_rad, float)
            if q.shape != (window.shape[0],):
                return "q_window"
            if np.any(q < window[:, 0]) or np.any(q > window[:, 1]) or not np.all(np.isfinite(q)):
                return "q_window"
        return None

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class ForceSensor(ABC):
    """A stream of timestamped raw FDC2214 counts.

    ``time_base``: ``"robot"`` when :meth:`read_samples` stamps samples on the robot's clock
    (the twin), ``"host"`` when on ``time.monotonic`` (a serial bridge; the executor maps them
    onto the robot clock).
    """

    time_base: TimeBase = "host"
    rate_hz: float = 250.0

    @abstractmethod
    def open(self) -> None:
        """Start streaming."""

    @abstractmethod
    def close(self) -> None:
        """Stop streaming and release the port (idempotent)."""

    @abstractmethod
    def read_samples(self, timeout_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Every sample since the last call, waiting up to ``timeout_s`` s for at least one.

        Returns ``(t_s float64, raw int64)``, possibly empty.
        """

    @property
    @abstractmethod
    def stalled(self) -> bool:
        """True when the stream has stopped (no sample within the stall timeout)."""

    @abstractmethod
    def stats(self) -> dict[str, Any]:
        """Counters and events of the stream (JSON-serialisable)."""

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------

T = TypeVar("T")
_BUILTIN_BACKEND_MODULES = ("app.devices.sim", "app.devices.ur", "app.devices.fdc2214_sensor")


@dataclass
class BackendRegistry(Generic[T]):
    """Config class → backend constructor (``backend(config)``). Filled by :func:`register_backend`
    at import of the backend modules; nothing else mutates it."""

    kind: str
    _backends: dict[type, Callable[[Any], T]] = field(default_factory=dict)

    def add(self, config_cls: type, backend: Callable[[Any], T]) -> None:
        if config_cls in self._backends:
            raise ValueError(f"a {self.kind} backend for {config_cls.__name__} is registered")
        self._backends[config_cls] = backend

    def make(self, config: object) -> T:
        backend = self._backends.get(type(config))
        if backend is None:
            for module in _BUILTIN_BACKEND_MODULES:  # lazy: importing registers the backends
                importlib.import_module(module)
            backend = self._backends.get(type(config))
        if backend is None:
            known = ", ".join(sorted(c.__name__ for c in self._backends)) or "none"
            raise ValueError(
                f"no {self.kind} backend registered for {type(config).__name__} (known: {known})"
            )
        return backend(config)

    def config_types(self) -> list[type]:
        """Registered config classes."""
        return list(self._backends)


ROBOT_BACKENDS: BackendRegistry[Robot] = BackendRegistry("robot")
SENSOR_BACKENDS: BackendRegistry[ForceSensor] = BackendRegistry("sensor")


def register_backend(config_cls: type) -> Callable[[type[T]], type[T]]:
    """Class decorator: register a :class:`Robot` or :class:`ForceSensor` subclass as the backend
    built from ``config_cls`` instances (its constructor takes the config)."""

    def decorate(cls: type[T]) -> type[T]:
        if issubclass(cls, Robot):
            ROBOT_BACKENDS.add(config_cls, cls)  # type: ignore[arg-type]
        elif issubclass(cls, ForceSensor):
            SENSOR_BACKENDS.add(config_cls, cls)  # type: ignore[arg-type]
        else:
            raise TypeError(f"{cls.__name__} is neither a Robot nor a ForceSensor")
        return cls

    return decorate


def make_robot(config: object) -> Robot:
    """Build the robot backend registered for ``type(config)`` (not yet connected)."""
    return ROBOT_BACKENDS.make(config)


def make_sensor(config: object) -> ForceSensor:
    """Build the force-sensor backend registered for ``type(config)`` (not yet open)."""
    return SENSOR_BACKENDS.make(config)
