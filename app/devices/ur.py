"""Universal Robots backend: state over RTDE (30004), commands as URScript (30003).

:class:`URRobot` reads ``timestamp, actual_q, actual_qd, actual_current, robot_mode,
safety_mode`` at the controller's rate (125 Hz CB3, 500 Hz e-Series) with this package's
:class:`~app.devices.rtde.client.RTDEClient` — or with SDU's ``ur-rtde``
``RTDEReceiveInterface`` (``rtde_client="ur_rtde"``, port 30004 only) — and sends
``speedj(qd, a, t)`` with ``t`` ≤ 3 cycles (a dead-man: the robot halts by itself if this host
stops sending) and ``stopj(a)``. Commands are clamped inside the driver
(:func:`~app.devices.base.limit_command`); :class:`~app.devices.base.SentCommand` says what was
sent. When the loop falls behind, :meth:`URRobot.read_state` returns the newest state and counts
the skipped ones (:attr:`URRobot.skipped_states`).

:class:`FakeURRobot` is the same driver against the fake controller (``driftguard fake-ur``)
started in a child process on ephemeral loopback ports — the fake comes out of the same factory.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import select
import time
from typing import Any, Protocol

import numpy as np

from .base import (
    DeviceError,
    Robot,
    RobotState,
    SentCommand,
    StateTimeoutError,
    limit_command,
    register_backend,
)
from .config import FakeURRobotConfig, URRobotConfig
from .rtde.client import RTDEClient
from .rtde.protocol import RTDEError, RTDETimeoutError
from .rtde.urscript import URScriptClient

log = logging.getLogger(__name__)

STATE_FIELDS = ("timestamp", "actual_q", "actual_qd", "actual_current", "robot_mode",
                "safety_mode")  # fmt: skip
"""RTDE outputs the driver subscribes to."""


class _StateSource(Protocol):
    skipped: int

    def open(self) -> None: ...

    def close(self) -> None: ...

    def read(self, timeout_s: float) -> RobotState: ...


def _state_from_sample(sample: dict[str, Any]) -> RobotState:
    return RobotState(
        timestamp_s=float(sample["timestamp"]),
        q_rad=np.asarray(sample["actual_q"], float),
        qd_rad_s=np.asarray(sample["actual_qd"], float),
        current_a=np.asarray(sample["actual_current"], float),
        robot_mode=int(sample["robot_mode"]),
        safety_mode=int(sample["safety_mode"]),
    )


class _LatestRTDEClient(RTDEClient):
    """RTDEClient that can skip to the newest buffered data package."""

    def pending(self) -> bool:
        """Whether more data is buffered or readable without blocking."""
        if self._data_backlog or self._packages:
            return True
        sock = self._sock
        if sock is None:
            return False
        readable, _, _ = select.select([sock], [], [], 0.0)
        return bool(readable)

    def receive_latest(self, timeout_s: float) -> tuple[dict[str, Any], int]:
        """The newest data package (waiting up to ``timeout_s`` for one) and how many older
        ones were skipped."""
        sample = self.receive(timeout_s)
        skipped = 0
        while self.pending():
            try:
                newer = self.receive(1e-4)
            except RTDETimeoutError:  # only a partial package was readable
                break
            sample, skipped = newer, skipped + 1
        return sample, skipped


class _BuiltinSource:
    def __init__(self, config: URRobotConfig) -> None:
        self.config = config
        self.client: _LatestRTDEClient | None = None
        self.skipped = 0

    def open(self) -> None:
        cfg = self.config
        client = _LatestRTDEClient(cfg.host, cfg.rtde_port, cfg.connect_timeout_s)
        client.connect()
        try:
            if not client.negotiate_protocol_version(2):
                raise DeviceError(f"{cfg.host}:{cfg.rtde_port} refused RTDE protocol v2")
            version = client.get_controller_version()
            log.info("RTDE %s:%d, URControl %s", cfg.host, cfg.rtde_port, version)
            client.setup_outputs(list(STATE_FIELDS), cfg.rate_hz)
            client.send_start()
        except BaseException:
            client.disconnect()
            raise
        self.client = client

    def close(self) -> None:
        client, self.client = self.client, None
        if client is not None:
            client.disconnect()

    def read(self, timeout_s: float) -> RobotState:
        if self.client is None:
            raise DeviceError("RTDE is not connected")
        try:
            sample, skipped = self.client.receive_latest(max(timeout_s, 1e-4))
        except RTDETimeoutError as exc:
            raise StateTimeoutError(str(exc)) from exc
        except RTDEError as exc:
            raise DeviceError(f"RTDE state stream lost: {exc}") from exc
        self.skipped += skipped
        return _state_from_sample(sample)


class _URRTDESource:
    """SDU ur-rtde ``RTDEReceiveInterface`` (polls its background thread's latest state)."""

    POLL_S = 2e-4

    def __init__(self, config: URRobotConfig) -> None:
        if config.rtde_port != 30004:
            raise ValueError("ur-rtde's RTDEReceiveInterface only connects to port 30004")
        self.config = config
        self.rx: Any = None
        self.skipped = 0
        self._last_ts = -math.inf

    def open(self) -> None:
        import rtde_receive  # optional dependency (ur-rtde)

        self.rx = rtde_receive.RTDEReceiveInterface(
            self.config.host, self.config.rate_hz, list(STATE_FIELDS)
        )

    def close(self) -> None:
        rx, self.rx = self.rx, None
        if rx is not None:
            rx.disconnect()

    def read(self, timeout_s: float) -> RobotState:
        rx = self.rx
        if rx is None:
            raise DeviceError("ur-rtde is not connected")
        deadline = time.monotonic() + timeout_s
        while True:
            ts = float(rx.getTimestamp())
            if ts > self._last_ts:
                break
            if not rx.isConnected():
                raise DeviceError("ur-rtde lost the RTDE connection")
            if time.monotonic() >= deadline:
                raise StateTimeoutError(f"no new RTDE state from ur-rtde within {timeout_s} s")
            time.sleep(self.POLL_S)
        cycle = 1.0 / self.config.rate_hz
        if math.isfinite(self._last_ts):
            self.skipped += max(0, round((ts - self._last_ts) / cycle) - 1)
        self._last_ts = ts
        return RobotState(
            timestamp_s=ts,
            q_rad=np.asarray(rx.getActualQ(), float),
            qd_rad_s=np.asarray(rx.getActualQd(), float),
            current_a=np.asarray(rx.getActualCurrent(), float),
            robot_mode=int(rx.getRobotMode()),
            safety_mode=int(rx.getSafetyMode()),
        )


_SOURCES = {"builtin": _BuiltinSource, "ur_rtde": _URRTDESource}


@register_backend(URRobotConfig)
class URRobot(Robot):
    """A UR over RTDE + URScript (see module doc)."""

    def __init__(self, config: URRobotConfig) -> None:
        if config.rtde_client not in _SOURCES:
            raise ValueError(f"rtde_client must be one of {sorted(_SOURCES)}")
        self.config = config
        self.limits = config.limits
        self._source: _StateSource | None = None
        self._script: URScriptClient | None = None
        self.n_commands = 0

    @property
    def cycle_s(self) -> float:
        return 1.0 / self.config.rate_hz

    @property
    def skipped_states(self) -> int:
        """States skipped because a newer one was already waiting."""
        return 0 if self._source is None else self._source.skipped

    def connect(self) -> None:
        if self._source is not None:
            return
        cfg = self.config
        source = _SOURCES[cfg.rtde_client](cfg)
        script = URScriptClient(cfg.host, cfg.script_port, cfg.connect_timeout_s)
        try:
            source.open()
            script.connect()
        except BaseException:
            script.close()
            source.close()
            raise
        self._source, self._script = source, script
        log.info("UR %s connected (RTDE %d at %g Hz, URScript %d)", cfg.host, cfg.rtde_port,
                 cfg.rate_hz, cfg.script_port)  # fmt: skip

    def close(self) -> None:
        source, self._source = self._source, None
        script, self._script = self._script, None
        try:
            if script is not None:
                script.close()
        finally:
            if source is not None:
                source.close()

    def read_state(self, timeout_s: float) -> RobotState:
        if self._source is None:
            raise DeviceError("URRobot is not connected")
        return self._source.read(timeout_s)

    def _require_script(self) -> URScriptClient:
        if self._script is None:
            raise DeviceError("URRobot is not connected")
        return self._script

    def command_speed(self, qd_rad_s: np.ndarray, accel_rad_s2: float, t_s: float) -> SentCommand:
        sent = limit_command(qd_rad_s, accel_rad_s2, t_s, self.limits, self.cycle_s)
        try:
            self._require_script().speedj(sent.qd_rad_s.tolist(), sent.accel_rad_s2, sent.t_s)
        except (ConnectionError, OSError) as exc:
            raise DeviceError(f"speedj not sent: {exc}") from exc
        self.n_commands += 1
        return sent

    def stop(self, decel_rad_s2: float) -> None:
        try:
            self._require_script().stopj(decel_rad_s2)
        except (ConnectionError, OSError) as exc:
            raise DeviceError(f"stopj not sent: {exc}") from exc


@register_backend(FakeURRobotConfig)
class FakeURRobot(URRobot):
    """:class:`URRobot` against a fake UR controller it starts in a child process.

    :attr:`fake` is the :class:`~app.devices.fake_ur.process.FakeURProcess` (fault switches via
    ``fake.control(...)``, plant state via ``fake.state()``); :attr:`bridge_port` the pty of its
    FDC2214 fake bridge (with ``fake_bridge=True``), for an :class:`~app.devices.config.
    FDC2214SerialConfig`.
    """

    def __init__(self, config: FakeURRobotConfig) -> None:
        super().__init__(URRobotConfig(host="127.0.0.1", model=config.model, limits=config.limits))
        self.fake_config = config
        self.fake: Any = None

    @property
    def bridge_port(self) -> str | None:
        """Path of the fake bridge's pty (None without ``fake_bridge``)."""
        return None if self.fake is None else self.fake.bridge_port

    def connect(self) -> None:
        if self.fake is not None:
            return
        from .fake_ur.process import FakeURProcess
        from .fake_ur.server import FaultConfig

        cfg = self.fake_config
        plant_kwargs = {"params": cfg.twin_params, "seed": cfg.seed} if cfg.plant == "twin" else {}
        fake = FakeURProcess(
            model=cfg.model,
            plant=cfg.plant,
            plant_kwargs=plant_kwargs,
            q0_rad=cfg.q0_array(),
            fake_bridge=cfg.fake_bridge,
            faults=FaultConfig(**cfg.faults) if cfg.faults else None,
            realtime=cfg.realtime,
        )
        fake.start()
        try:
            self.config = dataclasses.replace(
                self.config, rtde_port=fake.rtde_port, script_port=fake.script_port
            )
            super().connect()
        except BaseException:
            fake.stop()
            raise
        self.fake = fake

    def close(self) -> None:
        try:
            super().close()
        finally:
            fake, self.fake = self.fake, None
            if fake is not None:
                fake.stop()
