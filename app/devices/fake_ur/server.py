"""Fake UR controller: RTDE server (30004), URScript real-time port (30003), fault switches.

:class:`FakeURController` is a real TCP server driven by its own clock thread that steps a
pluggable :class:`~app.devices.fake_ur.plant.FakeURPlant` at the model's control rate (125 Hz on a
CB3, 500 Hz on an e-Series); ``timestamp`` is controller time in s since :meth:`start`.

RTDE (protocol v2 only): version negotiation (v2 accepted, anything else answered 0), URControl
version (CB3 3.15.8.0, e-Series 5.12.0.0), any number of output and input recipes per client and
any number of clients, start/pause, text messages. Setup replies follow the real controller's
layout; where the real behaviour is not documented this fake chooses:

- a recipe with an unknown name is answered with ``NOT_FOUND`` for that name **and recipe id 0**
  (setup failed);
- an empty name (ur-rtde terminates its list with a comma) is ignored, not answered;
- a frequency outside (0, 125] Hz (CB3) / (0, 500] Hz (e-Series) is refused with recipe id 0 and,
  after the reply, an RTDE text message (level ERROR) saying why;
- setup while started is refused the same way;
- input names already claimed by another client's input recipe are answered ``IN_USE``.

URScript (one statement per line): ``speedj([6 speeds rad/s], a rad/s², t s)`` sets the joint
speed command, which stays in force for ``t`` s after receipt (``t`` omitted: until replaced);
then the joints decelerate to rest at ``a`` (dead-man). ``stopj(a)`` decelerates at ``a``.
Anything else is logged (WARNING) and ignored, and an RTDE text message (source "URScript",
level WARNING) goes to every client whose synchronisation is started. Asynchronous text messages
are only sent to started clients, because clients in the request/reply handshake (ur-rtde) read
whatever package comes next as the reply.

Faults (constructor ``faults=FaultConfig(...)``, methods, or the optional line-based control
port, see :meth:`FakeURController.handle_control_command`): drop the RTDE connections, delay every
data package by N s, stop sending (for N s or until cleared), protective stop (safety_mode 3,
joints stop, motion commands refused), one corrupted package (bad size, unknown type or short
data package).

ur-rtde (1.6.5) holds the GIL while its ``RTDEReceiveInterface`` constructor does blocking socket
I/O, so it cannot talk to a fake running in the same Python process: run the fake in its own
process (``driftguard fake-ur``, :func:`run_fake_ur` or
:class:`app.devices.fake_ur.process.FakeURProcess`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import select
import selectors
import signal
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Literal

import numpy as np

from app.devices.fake_ur.kinematics import rotation_vector, tcp_and_elbow
from app.devices.fake_ur.plant import PAPER_POSE_Q_RAD, FakeURPlant, KinematicPlant
from app.devices.realtime import (
    REALTIME_SPIN_S,
    REALTIME_SWITCH_INTERVAL_S,
    CycleClock,
    enter_realtime,
)
from app.devices.rtde import protocol as p
from app.devices.rtde.protocol import (
    ControllerVersion,
    PackageType,
    Recipe,
    RTDEProtocolError,
    TextMessage,
    WarningLevel,
)

log = logging.getLogger(__name__)

Model = Literal["cb3", "e-series"]

CONTROL_RATE_HZ: Mapping[str, float] = {"cb3": 125.0, "e-series": 500.0}
"""Controller tick rate per model (also the maximum RTDE output frequency), Hz."""

CONTROLLER_VERSIONS: Mapping[str, ControllerVersion] = {
    "cb3": ControllerVersion(3, 15, 8, 0),
    "e-series": ControllerVersion(5, 12, 0, 0),
}

ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_PROTECTIVE_STOP = 3
JOINT_MODE_RUNNING = 253
RUNTIME_STATE_STOPPED = 1
RUNTIME_STATE_PLAYING = 2
SAFETY_STATUS_BIT_NORMAL = 1 << 0
SAFETY_STATUS_BIT_PROTECTIVE_STOPPED = 1 << 2
ROBOT_STATUS_BIT_POWER_ON = 1 << 0
ROBOT_STATUS_BIT_PROGRAM_RUNNING = 1 << 1

PROTECTIVE_STOP_DECEL_RAD_S2 = 10.0
"""Joint deceleration during an injected protective stop, rad/s²."""
IDLE_DECEL_RAD_S2 = 1.0
_STOPPED_SPEED_RAD_S = 1e-9
_SEND_TIMEOUT_S = 1.0
_MAX_BACKLOG_BYTES = 1 << 20
_MAX_CATCHUP_S = 0.2  # a late clock steps (and streams) up to this much controller time at once
CORRUPT_KINDS = ("size", "type", "short")
KINEMATIC_OUTPUTS = frozenset(
    {"actual_TCP_pose", "target_TCP_pose", "actual_TCP_speed", "target_TCP_speed",
     "elbow_position", "elbow_velocity"}
)  # fmt: skip
"""Outputs that need forward kinematics; computed only while some recipe asks for them."""

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


@dataclass
class FaultConfig:
    """Faults active from :meth:`FakeURController.start` (tests set them at construction).

    Attributes:
        drop_after_s: close every RTDE connection this many s after it was accepted.
        delay_s: delay every data package by this many s (latency, the rate is kept).
        stop_sending: send no data packages (connections stay open) until cleared.
        protective_stop: start in protective stop (safety_mode 3).
        corrupt_after_packages: replace the N-th data package (1-based) of every connection with a
            corrupted one of kind ``corrupt_kind`` ("size", "type" or "short").
        clock_offset_s: added to the ``timestamp`` the controller streams (a clock jump; the
            plant's own time and :meth:`FakeURController.state` are not moved).
    """

    drop_after_s: float | None = None
    delay_s: float = 0.0
    stop_sending: bool = False
    protective_stop: bool = False
    corrupt_after_packages: int | None = None
    corrupt_kind: str = "size"
    clock_offset_s: float = 0.0


@dataclass(frozen=True, eq=False)
class ControllerState:
    """The controller's latest tick, SI units (s, rad, rad/s, A)."""

    timestamp_s: float
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    current_a: np.ndarray
    target_q_rad: np.ndarray
    target_qd_rad_s: np.ndarray
    robot_mode: int
    safety_mode: int
    runtime_state: int
    tick: int

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (lists for vectors)."""
        return {
            "timestamp_s": self.timestamp_s,
            "q_rad": self.q_rad.tolist(),
            "qd_rad_s": self.qd_rad_s.tolist(),
            "current_a": self.current_a.tolist(),
            "target_q_rad": self.target_q_rad.tolist(),
            "target_qd_rad_s": self.target_qd_rad_s.tolist(),
            "robot_mode": self.robot_mode,
            "safety_mode": self.safety_mode,
            "runtime_state": self.runtime_state,
            "tick": self.tick,
        }


@dataclass
class _Motion:
    kind: Literal["speedj", "stopj", "decel"]
    qd: np.ndarray
    accel: float
    deadline_s: float | None = None  # controller time


@dataclass(frozen=True)
class ScriptCommand:
    """A parsed URScript line: ``speedj`` (qd rad/s, a rad/s², t s or None) or ``stopj`` (a)."""

    name: Literal["speedj", "stopj"]
    a_rad_s2: float
    qd_rad_s: tuple[float, ...] = ()
    t_s: float | None = None


def parse_urscript_line(line: str) -> ScriptCommand | None:
    """Parse ``speedj(...)``/``stopj(...)``; None for anything else (or invalid arguments)."""
    text = line.strip()
    m = re.fullmatch(
        rf"speedj\(\s*\[([^\]]*)\]\s*,\s*(?:a\s*=\s*)?({_NUMBER})\s*"
        rf"(?:,\s*(?:t\s*=\s*)?({_NUMBER})\s*)?\)",
        text,
    )
    if m:
        parts = [s.strip() for s in m.group(1).split(",")]
        if len(parts) != 6 or not all(re.fullmatch(_NUMBER, s) for s in parts):
            return None
        qd = tuple(float(s) for s in parts)
        a = float(m.group(2))
        t = float(m.group(3)) if m.group(3) is not None else None
        if not all(math.isfinite(v) for v in qd) or not (math.isfinite(a) and a > 0):
            return None
        if t is not None and not (math.isfinite(t) and t >= 0):
            return None
        return ScriptCommand("speedj", a, qd, t)
    m = re.fullmatch(rf"stopj\(\s*(?:a\s*=\s*)?({_NUMBER})\s*\)", text)
    if m:
        a = float(m.group(1))
        if not (math.isfinite(a) and a > 0):
            return None
        return ScriptCommand("stopj", a)
    return None


def _zero_value(type_name: str) -> Any:
    if type_name in ("VECTOR6D", "VECTOR3D"):
        return np.zeros(3 if type_name == "VECTOR3D" else 6)
    if type_name in ("VECTOR6INT32", "VECTOR6UINT32"):
        return np.zeros(6, dtype=np.int64)
    if type_name == "DOUBLE":
        return 0.0
    if type_name == "BOOL":
        return False
    return 0


def _listen(host: str, port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(16)
    except OSError:
        sock.close()
        raise
    return sock


class _RTDEConnection:
    """One RTDE client: a reader thread (requests and their replies), data packages written by
    the controller's clock thread in its tick (non-blocking), and a flusher thread for what
    could not be written at once (a client that reads slowly) and for delayed packages (fault).
    A client whose backlog passes ``_MAX_BACKLOG_BYTES`` is disconnected, as a controller
    drops a client that does not keep up."""

    def __init__(self, controller: FakeURController, sock: socket.socket, peer: str) -> None:
        self.controller = controller
        self.sock = sock
        self.peer = peer
        self.accepted_at = time.monotonic()
        self.send_lock = threading.Lock()
        self.closed = threading.Event()
        self.started = False
        self.output_recipes: dict[int, Recipe] = {}
        self.input_recipes: dict[int, Recipe] = {}
        self._next_recipe_id = 1
        self._accumulators: dict[int, float] = {}
        self._delayed: deque[tuple[float, bytes]] = deque()
        self._backlog = bytearray()
        self._backlog_since = 0.0
        self._wake = threading.Event()
        self._last_tick: int | None = None
        self.packages_sent = 0
        self.corrupt_pending: str | None = None
        self.threads = [
            threading.Thread(target=self._read_loop, name=f"rtde-read-{peer}", daemon=True),
            threading.Thread(target=self._flush_loop, name=f"rtde-flush-{peer}", daemon=True),
        ]

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def close(self) -> None:
        if self.closed.is_set():
            return
        self.closed.set()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        self._wake.set()

    def send(self, data: bytes) -> bool:
        """Send bytes under the connection's send lock; closes the connection on failure."""
        with self.send_lock:
            return self._send_locked(data)

    def _send_locked(self, data: bytes) -> bool:
        """Send without ever blocking (the clock thread calls this in its tick): what the
        socket does not take now is queued behind the backlog, in order, for the flusher.
        False when the connection is (or gets) closed."""
        if self.closed.is_set():
            return False
        if not self._backlog:
            n = self._write_nowait(data)
            if n is None:
                return False
            if n == len(data):
                return True
            data = data[n:]
            self._backlog_since = time.monotonic()
        self._backlog += data
        if len(self._backlog) > _MAX_BACKLOG_BYTES:
            self._drop_slow_client()
            return False
        self._wake.set()
        return True

    def _write_nowait(self, data: bytes | bytearray) -> int | None:
        """Write what the socket takes now: bytes written (0 if none), None when the
        connection failed (it is then closed). Not ``sock.send``: on a socket with a timeout
        CPython waits for writability before sending, whatever the flags; the descriptor itself
        is non-blocking in that mode."""
        try:
            return os.write(self.sock.fileno(), data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            log.warning("RTDE %s: send failed (%s); closing", self.peer, exc)
            self.close()
            return None

    def _drop_slow_client(self) -> None:
        log.warning("RTDE %s: client does not read its data (%d B queued); closing",
                    self.peer, len(self._backlog))  # fmt: skip
        self.close()

    def _drain_backlog(self) -> None:
        """Write the backlog as the socket takes it, without holding the send lock while
        waiting; a backlog older than the send timeout drops the client."""
        while not self.closed.is_set():
            with self.send_lock:
                if not self._backlog:
                    return
                n = self._write_nowait(self._backlog)
                if n is None:
                    return
                del self._backlog[:n]
                if not self._backlog:
                    return
                if time.monotonic() - self._backlog_since > _SEND_TIMEOUT_S:
                    self._drop_slow_client()
                    return
            try:
                select.select([], [self.sock], [], 0.05)
            except (OSError, ValueError):
                return

    # -- requests --------------------------------------------------------------------------

    def _read_loop(self) -> None:
        decoder = p.PackageDecoder()
        try:
            while not self.closed.is_set():
                try:
                    data = self.sock.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not data:
                    break
                try:
                    packages = decoder.feed(data)
                    for pkg in packages:
                        self._handle(pkg)
                except RTDEProtocolError as exc:
                    log.warning("RTDE %s: protocol error from client (%s); closing", self.peer, exc)
                    break
        finally:
            self.close()
            self.controller._forget_connection(self)
            log.info("RTDE client %s disconnected", self.peer)

    def _new_recipe_id(self) -> int | None:
        if self._next_recipe_id > 255:
            return None
        rid = self._next_recipe_id
        self._next_recipe_id += 1
        return rid

    def _handle(self, pkg: p.Package) -> None:
        ctrl = self.controller
        if pkg.ptype == PackageType.REQUEST_PROTOCOL_VERSION:
            version = p.decode_request_protocol_version(pkg.payload)
            accepted = version == p.PROTOCOL_VERSION
            log.info("RTDE %s: protocol version %d %s", self.peer, version,
                     "accepted" if accepted else "rejected")  # fmt: skip
            self.send(p.encode_protocol_version_reply(accepted))
        elif pkg.ptype == PackageType.GET_URCONTROL_VERSION:
            self.send(p.encode_urcontrol_version_reply(ctrl.controller_version))
        elif pkg.ptype == PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(pkg.payload)
        elif pkg.ptype == PackageType.CONTROL_PACKAGE_SETUP_INPUTS:
            self._setup_inputs(pkg.payload)
        elif pkg.ptype == PackageType.CONTROL_PACKAGE_START:
            with self.send_lock:
                ok = bool(self.output_recipes or self.input_recipes)
                if ok:
                    self.started = True
                    self._accumulators = dict.fromkeys(self.output_recipes, 1.0)
                self._send_locked(p.encode_start_reply(ok))
            log.info("RTDE %s: start %s", self.peer, "ok" if ok else "refused (no recipe)")
        elif pkg.ptype == PackageType.CONTROL_PACKAGE_PAUSE:
            with self.send_lock:
                self.started = False
                self._delayed.clear()
                self._send_locked(p.encode_pause_reply(True))
            log.info("RTDE %s: pause", self.peer)
        elif pkg.ptype == PackageType.DATA_PACKAGE:
            rid = p.data_package_recipe_id(pkg.payload)
            recipe = self.input_recipes.get(rid)
            if recipe is None:
                log.warning("RTDE %s: data package for unknown input recipe %d", self.peer, rid)
                self.send(self._text(f"unknown input recipe id {rid}", WarningLevel.ERROR))
                return
            ctrl._apply_inputs(recipe.unpack(pkg.payload))
        elif pkg.ptype == PackageType.TEXT_MESSAGE:
            msg = p.decode_text_message(pkg.payload)
            log.info("RTDE %s says [%s]: %s", self.peer, msg.source, msg.message)

    @staticmethod
    def _text(message: str, level: int) -> bytes:
        return p.encode_text_message(TextMessage(message[:255], "RTDE", level))

    def _setup_outputs(self, payload: bytes) -> None:
        ctrl = self.controller
        frequency, names = p.decode_setup_outputs(payload)
        types = [p.output_variable_type(n, ctrl.model) for n in names]
        problem = None
        if not names:
            problem = "output setup with no variables"
        elif p.NOT_FOUND in types:
            missing = [n for n, t in zip(names, types, strict=True) if t == p.NOT_FOUND]
            problem = f"unknown output variable(s): {', '.join(missing)}"
        elif not (math.isfinite(frequency) and 0 < frequency <= ctrl.max_frequency_hz):
            problem = (
                f"requested output frequency {frequency:g} Hz is out of range "
                f"(0, {ctrl.max_frequency_hz:g}] Hz"
            )
        elif self.started:
            problem = "output setup is not allowed while synchronisation is started"
        recipe_id = None if problem else self._new_recipe_id()
        if recipe_id is None and problem is None:
            problem = "too many recipes"
        if problem is not None:
            log.warning("RTDE %s: output setup refused: %s", self.peer, problem)
            self.send(p.encode_setup_outputs_reply(0, types))
            self.send(self._text(problem, WarningLevel.ERROR))
            return
        assert recipe_id is not None
        recipe = Recipe(recipe_id, tuple(names), tuple(types), frequency)
        with self.send_lock:
            self.output_recipes[recipe_id] = recipe
            self._send_locked(p.encode_setup_outputs_reply(recipe_id, types))
        ctrl._update_kinematics_need()
        log.info("RTDE %s: output recipe %d, %d variables at %g Hz", self.peer, recipe_id,
                 len(names), frequency)  # fmt: skip

    def _setup_inputs(self, payload: bytes) -> None:
        ctrl = self.controller
        names = p.decode_setup_inputs(payload)
        with ctrl._lock:
            types = []
            for n in names:
                t = p.input_variable_type(n)
                owner = ctrl._input_owner.get(n)
                if t != p.NOT_FOUND and owner is not None and owner is not self:
                    t = p.IN_USE
                types.append(t)
            bad = not names or p.NOT_FOUND in types or p.IN_USE in types or self.started
            recipe_id = None if bad else self._new_recipe_id()
            if recipe_id is not None:
                for n in names:
                    ctrl._input_owner[n] = self
        if recipe_id is None:
            log.warning(
                "RTDE %s: input setup refused: %s", self.peer, dict(zip(names, types, strict=True))
            )
            self.send(p.encode_setup_inputs_reply(0, types))
            self.send(self._text("input setup refused", WarningLevel.ERROR))
            return
        self.input_recipes[recipe_id] = Recipe(recipe_id, tuple(names), tuple(types))
        self.send(p.encode_setup_inputs_reply(recipe_id, types))

    # -- data stream -----------------------------------------------------------------------

    def deliver(self, ticks: list[tuple[int, Mapping[str, Any]]]) -> None:
        """Called by the clock thread with the ticks it has just stepped (several after a
        stall): stream them per recipe frequency."""
        if self._drop_after_due():
            return
        for tick, outputs in ticks:
            elapsed = 1 if self._last_tick is None else tick - self._last_tick
            self._last_tick = tick
            self._produce(elapsed, outputs)

    def _drop_after_due(self) -> bool:
        """The drop_after fault: close once the connection is that old; True if closed."""
        drop_after = self.controller._faults.drop_after_s
        if drop_after is None or time.monotonic() - self.accepted_at < drop_after:
            return False
        log.warning("RTDE %s: fault drop_after %.3f s: closing", self.peer, drop_after)
        self.close()
        return True

    def _flush_loop(self) -> None:
        """Write the backlog and the delayed packages when due; close after drop_after."""
        ctrl = self.controller
        if ctrl.realtime:
            enter_realtime()
        try:
            while not self.closed.is_set():
                timeout = 0.05
                if self._delayed:
                    timeout = min(timeout, max(0.0, self._delayed[0][0] - time.monotonic()))
                self._wake.wait(timeout)
                self._wake.clear()
                if self.closed.is_set() or self._drop_after_due():
                    break
                self._drain_backlog()
                self._flush_delayed()
        except Exception:
            log.exception("RTDE %s: flusher crashed", self.peer)
            self.close()

    def _produce(self, elapsed: int, outputs: Mapping[str, Any]) -> None:
        ctrl = self.controller
        with self.send_lock:
            if not self.started or self.closed.is_set():
                return
            for rid, recipe in self.output_recipes.items():
                acc = (
                    self._accumulators.get(rid, 1.0) + elapsed * recipe.frequency_hz / ctrl.rate_hz
                )
                if acc < 1.0 - 1e-9:
                    self._accumulators[rid] = acc
                    continue
                self._accumulators[rid] = max(0.0, acc - math.floor(acc + 1e-9))
                if ctrl._stop_sending_active():
                    continue
                data = p.encode_data_package(recipe, outputs)
                self.packages_sent += 1
                kind = self._corruption_due()
                if kind is not None:
                    data = _corrupt(data, kind)
                    log.warning("RTDE %s: fault: sending corrupted package (%s)", self.peer, kind)
                delay = ctrl._faults.delay_s
                if delay > 0 or self._delayed:  # delayed packages keep their order
                    due = time.monotonic() + delay
                    if self._delayed:
                        due = max(due, self._delayed[-1][0])
                    self._delayed.append((due, data))
                    self._wake.set()
                elif not self._send_locked(data):
                    return

    def _corruption_due(self) -> str | None:
        ctrl = self.controller
        nth = ctrl._faults.corrupt_after_packages
        if nth is not None and self.packages_sent == nth:
            return ctrl._faults.corrupt_kind
        if self.corrupt_pending is not None:
            kind, self.corrupt_pending = self.corrupt_pending, None
            return kind
        return ctrl._take_corrupt_request()

    def _flush_delayed(self) -> None:
        if not self._delayed:
            return
        now = time.monotonic()
        with self.send_lock:
            while self._delayed and self._delayed[0][0] <= now:
                _, data = self._delayed.popleft()
                if not self._send_locked(data):
                    return


def _corrupt(package: bytes, kind: str) -> bytes:
    if kind == "size":  # size field below the header size, then garbage
        return p.HEADER.pack(2, PackageType.DATA_PACKAGE) + b"\xde\xad\xbe\xef"
    if kind == "type":  # unknown package type
        return p.HEADER.pack(8, 0x21) + b"\x00garb"
    if kind == "short":  # well-framed data package, payload too short for its recipe
        payload = package[p.HEADER_SIZE :]
        short = payload[: max(1, len(payload) // 2)]
        return p.encode_package(PackageType.DATA_PACKAGE, short)
    raise ValueError(f"unknown corruption kind {kind!r}; use one of {CORRUPT_KINDS}")


class FakeURController:
    """Fake UR controller serving RTDE, URScript and (optionally) a fault-control port.

    Args:
        host: interface to listen on (keep 127.0.0.1 for tests).
        rtde_port: RTDE port; 0 picks a free port (read back :attr:`rtde_port` after start()).
        script_port: URScript real-time port; 0 picks a free port.
        model: "cb3" (125 Hz, URControl 3.15) or "e-series" (500 Hz, URControl 5.12).
        plant_factory: zero-argument callable returning a :class:`FakeURPlant`
            (default: :class:`KinematicPlant` at the paper's pose).
        control_port: line-based fault-control port (None = disabled, 0 = free port).
        q0_rad: initial joint positions, rad (default: the paper's pose).
        faults: faults active from start.
        realtime: run the clock and flusher threads with ``SCHED_FIFO`` (where permitted) and a
            spinning final wait (:mod:`app.devices.realtime`), as a controller's hard real-time
            loop would, and shorten the process's GIL switch interval at start(); off by default
            (it spins 0.3 ms of every tick).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        rtde_port: int = p.DEFAULT_RTDE_PORT,
        script_port: int = 30003,
        model: Model = "cb3",
        plant_factory: Callable[[], FakeURPlant] | None = None,
        *,
        control_port: int | None = None,
        q0_rad: np.ndarray | None = None,
        faults: FaultConfig | None = None,
        realtime: bool = False,
    ) -> None:
        if model not in CONTROL_RATE_HZ:
            raise ValueError(f"model must be 'cb3' or 'e-series', got {model!r}")
        self.host = host
        self.model: Model = model
        self.rate_hz = CONTROL_RATE_HZ[model]
        self.period_s = 1.0 / self.rate_hz
        self.max_frequency_hz = self.rate_hz
        self.controller_version = CONTROLLER_VERSIONS[model]
        self._requested_ports = (rtde_port, script_port, control_port)
        self._plant_factory = plant_factory or KinematicPlant
        self._q0 = np.array(PAPER_POSE_Q_RAD if q0_rad is None else q0_rad, dtype=float)
        self._faults = FaultConfig(**vars(faults)) if faults is not None else FaultConfig()
        self._lock = threading.RLock()
        self._tick_cond = threading.Condition()
        self._stop = threading.Event()
        self._started = False
        self._threads: list[threading.Thread] = []
        self._listeners: dict[str, socket.socket] = {}
        self._rtde_conns: list[_RTDEConnection] = []
        self._aux_socks: set[socket.socket] = set()
        self._input_owner: dict[str, _RTDEConnection] = {}
        self._inputs: dict[str, Any] = {}
        self._plant: FakeURPlant | None = None
        self._tick = 0
        self._state: ControllerState | None = None
        self._state_candidate: ControllerState | None = None
        self._motion: _Motion | None = None
        self._idle_decel = IDLE_DECEL_RAD_S2
        self._protective_stop = self._faults.protective_stop
        self._stop_sending_until = math.inf if self._faults.stop_sending else 0.0
        self._corrupt_request: str | None = None
        self._prev: dict[str, Any] = {}
        self._base_outputs = self._make_base_outputs()
        self.realtime = bool(realtime)
        self.realtime_status: dict[str, object] | None = None
        self._need_kinematics = False

    # -- lifecycle -------------------------------------------------------------------------

    @property
    def rtde_port(self) -> int:
        """Bound RTDE port (valid after start())."""
        return self._port("rtde")

    @property
    def script_port(self) -> int:
        """Bound URScript port (valid after start())."""
        return self._port("script")

    @property
    def control_port(self) -> int | None:
        """Bound control port, or None when disabled."""
        return self._port("control") if "control" in self._listeners else None

    @property
    def plant(self) -> FakeURPlant | None:
        """The plant stepped by the clock (None before start()); e.g. to share its contact force
        with a fake FDC2214 bridge."""
        return self._plant

    def _port(self, name: str) -> int:
        sock = self._listeners.get(name)
        if sock is None:
            raise RuntimeError(f"{name} port is not bound (call start() first)")
        return int(sock.getsockname()[1])

    def start(self) -> FakeURController:
        """Bind the ports and start the clock and network threads; returns self.

        Raises:
            OSError: a port could not be bound (e.g. already in use).
        """
        if self._started:
            return self
        rtde_port, script_port, control_port = self._requested_ports
        try:
            self._listeners["rtde"] = _listen(self.host, rtde_port)
            self._listeners["script"] = _listen(self.host, script_port)
            if control_port is not None:
                self._listeners["control"] = _listen(self.host, control_port)
        except OSError:
            self._close_listeners()
            raise
        plant = self._plant_factory()
        plant.reset(self._q0.copy())
        self._plant = plant
        self._stop.clear()
        if self.realtime:  # the clock thread must get the GIL back within a fraction of a tick
            sys.setswitchinterval(min(sys.getswitchinterval(), REALTIME_SWITCH_INTERVAL_S))
        self._publish([(self._tick, self._build_outputs(first=True))])
        self._started = True
        self._spawn(self._clock_loop, "fake-ur-clock")
        self._spawn(self._accept_loop, "fake-ur-accept")
        log.info(
            "fake UR (%s, %g Hz) listening on %s: rtde=%d script=%d control=%s",
            self.model, self.rate_hz, self.host, self.rtde_port, self.script_port,
            self.control_port,
        )  # fmt: skip
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop all threads and close every socket. Idempotent."""
        if not self._started:
            return
        self._stop.set()
        self._close_listeners()
        with self._lock:
            conns = list(self._rtde_conns)
            aux = list(self._aux_socks)
        for conn in conns:
            conn.close()
        for sock in aux:
            _shutdown(sock)
        with self._tick_cond:
            self._tick_cond.notify_all()
        deadline = time.monotonic() + timeout
        for t in list(self._threads) + [t for c in conns for t in c.threads]:
            if t is not threading.current_thread() and t.ident is not None:
                t.join(max(0.0, deadline - time.monotonic()))
        alive = [t.name for t in self._threads if t.is_alive()]
        if alive:
            log.warning("fake UR threads still alive after stop: %s", alive)
        self._threads.clear()
        self._started = False
        log.info("fake UR stopped")

    def serve_forever(self) -> None:
        """start() if needed, then block until stop() is called (or Ctrl-C)."""
        self.start()
        try:
            while not self._stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            log.info("fake UR interrupted")
        finally:
            self.stop()

    def __enter__(self) -> FakeURController:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def _spawn(self, target: Callable[..., None], name: str, *args: Any) -> None:
        t = threading.Thread(target=target, args=args, name=name, daemon=True)
        self._threads.append(t)
        t.start()

    def _close_listeners(self) -> None:
        for sock in self._listeners.values():
            sock.close()
        # keep the entries so ports stay readable after stop; sockets are closed

    # -- public state ----------------------------------------------------------------------

    def state(self) -> ControllerState:
        """The latest published tick."""
        with self._tick_cond:
            if self._state is None:
                raise RuntimeError("controller not started")
            return self._state

    def wait_for_timestamp(self, timestamp_s: float, timeout: float = 2.0) -> ControllerState:
        """Block until controller time reaches ``timestamp_s`` (s); returns that state."""
        deadline = time.monotonic() + timeout
        with self._tick_cond:
            while self._state is None or self._state.timestamp_s < timestamp_s:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"controller time did not reach {timestamp_s} s")
                self._tick_cond.wait(remaining)
            return self._state

    @property
    def inputs(self) -> dict[str, Any]:
        """Latest values received in RTDE input data packages."""
        with self._lock:
            return dict(self._inputs)

    @property
    def rtde_connection_count(self) -> int:
        """Number of open RTDE connections."""
        with self._lock:
            return len(self._rtde_conns)

    # -- faults ----------------------------------------------------------------------------

    def drop_rtde_connections(self) -> int:
        """Close every RTDE connection now; returns how many were closed."""
        with self._lock:
            conns = list(self._rtde_conns)
        for conn in conns:
            conn.close()
        log.warning("fault: dropped %d RTDE connection(s)", len(conns))
        return len(conns)

    def set_package_delay(self, delay_s: float) -> None:
        """Delay every data package by ``delay_s`` s (0 = no delay)."""
        if not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError("delay must be finite and >= 0")
        self._faults.delay_s = float(delay_s)
        log.warning("fault: package delay %.4f s", delay_s)

    def stop_sending(self, duration_s: float | None = None) -> None:
        """Send no data packages for ``duration_s`` s (None = until cleared)."""
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError("duration must be finite and >= 0")
        self._stop_sending_until = (
            math.inf if duration_s is None else time.monotonic() + float(duration_s)
        )
        log.warning("fault: stop sending for %s s", "∞" if duration_s is None else duration_s)

    def trigger_protective_stop(self) -> None:
        """Protective stop: safety_mode 3, joints decelerate to rest, motion commands refused."""
        with self._lock:
            self._protective_stop = True
            self._motion = None
        log.warning("fault: protective stop")
        self._broadcast_text("Protective stop (injected fault)", WarningLevel.ERROR, "Safety")

    def corrupt_next_package(self, kind: str = "size") -> None:
        """Replace the next data package sent (to one client) with a corrupted one."""
        if kind not in CORRUPT_KINDS:
            raise ValueError(f"corruption kind must be one of {CORRUPT_KINDS}, got {kind!r}")
        with self._lock:
            self._corrupt_request = kind

    def jump_clock(self, offset_s: float) -> None:
        """Move the streamed ``timestamp`` by ``offset_s`` (s, either way) from now on."""
        with self._lock:
            self._faults.clock_offset_s += float(offset_s)
        log.warning("fault: streamed clock moved by %+.3f s", offset_s)

    def clear_faults(self) -> None:
        """Clear every fault (delay, stop sending, protective stop, pending corruption)."""
        with self._lock:
            self._faults = FaultConfig()
            self._stop_sending_until = 0.0
            self._protective_stop = False
            self._corrupt_request = None
            for conn in self._rtde_conns:
                conn.corrupt_pending = None
        log.warning("faults cleared")

    def set_fault(self, kind: str, value: float | str | None = None) -> None:
        """Set a fault by name, as the control port does: "drop", "delay" (value s),
        "stop_sending" (optional value s), "protective_stop", "corrupt" (optional kind),
        "clock_jump" (value s), "clear".
        """
        if kind == "drop":
            self.drop_rtde_connections()
        elif kind == "delay":
            if value is None:
                raise ValueError("delay needs a value in s")
            self.set_package_delay(float(value))
        elif kind == "stop_sending":
            self.stop_sending(None if value is None else float(value))
        elif kind == "protective_stop":
            self.trigger_protective_stop()
        elif kind == "corrupt":
            self.corrupt_next_package("size" if value is None else str(value))
        elif kind == "clock_jump":
            if value is None:
                raise ValueError("clock_jump needs a value in s (may be negative)")
            self.jump_clock(float(value))
        elif kind == "clear":
            self.clear_faults()
        else:
            raise ValueError(f"unknown fault {kind!r}")

    def handle_control_command(self, line: str) -> str:
        """Execute one control-port line; returns the reply line (``ok ...`` / ``error ...``).

        Commands: ``fault drop``, ``fault delay <s>``, ``fault stop_sending [<s>]``,
        ``fault protective_stop``, ``fault corrupt [size|type|short]``, ``fault clock_jump <s>``,
        ``fault clear``,
        ``state`` (JSON of the latest tick), ``ping``, ``help``.
        """
        words = line.strip().split()
        try:
            if not words:
                return "error empty command"
            if words[0] == "ping":
                return "ok pong"
            if words[0] == "help":
                return "ok " + " | ".join(
                    [
                        "fault drop",
                        "fault delay <s>",
                        "fault stop_sending [<s>]",
                        "fault protective_stop",
                        "fault corrupt [size|type|short]",
                        "fault clock_jump <s>",
                        "fault clear",
                        "state",
                        "ping",
                    ]
                )
            if words[0] == "state":
                return "ok " + json.dumps(self.state().to_json_dict())
            if words[0] == "fault" and len(words) in (2, 3):
                value = words[2] if len(words) == 3 else None
                if words[1] == "drop":
                    return f"ok dropped {self.drop_rtde_connections()}"
                self.set_fault(words[1], value)
                return "ok " + " ".join(words[1:])
        except (ValueError, RuntimeError) as exc:
            return f"error {exc}"
        return f"error unknown command {line.strip()!r}"

    def _stop_sending_active(self) -> bool:
        return time.monotonic() < self._stop_sending_until

    def _take_corrupt_request(self) -> str | None:
        if self._corrupt_request is None:
            return None
        with self._lock:
            kind, self._corrupt_request = self._corrupt_request, None
            return kind

    # -- URScript --------------------------------------------------------------------------

    def execute_urscript(self, line: str) -> bool:
        """Run one URScript line as the real-time port does; False when it was ignored."""
        text = line.strip()
        if not text or text.startswith("#"):
            return True
        cmd = parse_urscript_line(text)
        if cmd is None:
            log.warning("URScript: ignoring line not understood: %r", text[:200])
            self._broadcast_text(
                f"URScript line not understood, ignored: {text[:180]}", WarningLevel.WARNING
            )
            return False
        with self._lock:
            if self._protective_stop:
                refused = True
            else:
                refused = False
                now = self._tick * self.period_s
                if cmd.name == "speedj":
                    deadline = None if cmd.t_s is None else now + cmd.t_s
                    self._motion = _Motion("speedj", np.array(cmd.qd_rad_s), cmd.a_rad_s2, deadline)
                else:
                    self._motion = _Motion("stopj", np.zeros(6), cmd.a_rad_s2)
                self._idle_decel = cmd.a_rad_s2
        if refused:
            log.warning("URScript: %s refused during protective stop", cmd.name)
            self._broadcast_text(f"{cmd.name} refused: protective stop active", WarningLevel.ERROR)
            return False
        log.debug("URScript: %s", text)
        return True

    def _broadcast_text(self, message: str, level: int, source: str = "URScript") -> None:
        data = p.encode_text_message(TextMessage(message[:255], source, level))
        with self._lock:
            conns = [c for c in self._rtde_conns if c.started]
        for conn in conns:
            conn.send(data)

    def _apply_inputs(self, values: Mapping[str, Any]) -> None:
        with self._lock:
            self._inputs.update(values)

    # -- network ---------------------------------------------------------------------------

    def _accept_loop(self) -> None:
        sel = selectors.DefaultSelector()
        try:
            for name, sock in self._listeners.items():
                sel.register(sock, selectors.EVENT_READ, name)
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=0.1):
                    if self._stop.is_set():
                        break
                    try:
                        conn, addr = key.fileobj.accept()  # type: ignore[union-attr]
                    except OSError:
                        continue
                    self._on_accept(str(key.data), conn, f"{addr[0]}:{addr[1]}")
        except (OSError, ValueError):
            if not self._stop.is_set():
                log.exception("fake UR accept loop failed")
        finally:
            sel.close()

    def _on_accept(self, kind: str, sock: socket.socket, peer: str) -> None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(_SEND_TIMEOUT_S)
        if kind == "rtde":
            conn = _RTDEConnection(self, sock, peer)
            with self._lock:
                self._rtde_conns.append(conn)
            log.info("RTDE client %s connected", peer)
            conn.start()
        else:
            with self._lock:
                self._aux_socks.add(sock)
            handler = self._script_client if kind == "script" else self._control_client
            self._spawn(handler, f"fake-ur-{kind}-{peer}", sock, peer)

    def _forget_connection(self, conn: _RTDEConnection) -> None:
        with self._lock:
            if conn in self._rtde_conns:
                self._rtde_conns.remove(conn)
            for name in [n for n, owner in self._input_owner.items() if owner is conn]:
                del self._input_owner[name]
        self._update_kinematics_need()

    def _lines(self, sock: socket.socket) -> Any:
        buf = b""
        while not self._stop.is_set():
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            buf += data
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                yield raw.decode("utf-8", errors="replace").rstrip("\r")
            if len(buf) > 1 << 20:
                log.warning("line longer than 1 MiB; discarding")
                buf = b""

    def _script_client(self, sock: socket.socket, peer: str) -> None:
        log.info("URScript client %s connected", peer)
        try:
            for line in self._lines(sock):
                self.execute_urscript(line)
        finally:
            self._close_aux(sock)
            log.info("URScript client %s disconnected", peer)

    def _control_client(self, sock: socket.socket, peer: str) -> None:
        try:
            for line in self._lines(sock):
                reply = self.handle_control_command(line)
                log.info("control %s: %r -> %s", peer, line, reply[:80])
                try:
                    sock.sendall(reply.encode("utf-8") + b"\n")
                except OSError:
                    return
        finally:
            self._close_aux(sock)

    def _close_aux(self, sock: socket.socket) -> None:
        with self._lock:
            self._aux_socks.discard(sock)
        _shutdown(sock)

    # -- clock and physics -----------------------------------------------------------------

    def _clock_loop(self) -> None:
        max_catchup = max(1, math.ceil(_MAX_CATCHUP_S * self.rate_hz))
        if self.realtime:
            self.realtime_status = enter_realtime().as_dict()
            log.info("fake UR clock real-time status: %s", self.realtime_status)
        clock = CycleClock(self.period_s, REALTIME_SPIN_S if self.realtime else 0.0)
        try:
            while not self._stop.is_set():
                n = clock.wait(max_catchup)
                ticks = []
                with self._lock:
                    for _ in range(n):
                        t0 = time.perf_counter()
                        self._step_locked()
                        outputs = self._build_outputs()
                        outputs["actual_execution_time"] = (time.perf_counter() - t0) * 1e3
                        ticks.append((self._tick, outputs))
                self._publish(ticks)
        except Exception:
            log.exception("fake UR clock thread crashed")
            raise

    def _command_locked(self, t_s: float) -> tuple[np.ndarray, float]:
        assert self._plant is not None
        if self._protective_stop:
            return np.zeros(6), PROTECTIVE_STOP_DECEL_RAD_S2
        m = self._motion
        if m is None:
            return np.zeros(6), self._idle_decel
        if m.kind == "speedj":
            if m.deadline_s is None or t_s < m.deadline_s:
                return m.qd, m.accel
            self._motion = m = _Motion("decel", np.zeros(6), m.accel)  # dead-man expired
        if float(np.max(np.abs(self._plant.target_qd_rad_s))) <= _STOPPED_SPEED_RAD_S:
            self._motion = None
        return np.zeros(6), m.accel

    def _step_locked(self) -> None:
        assert self._plant is not None
        cmd, accel = self._command_locked(self._tick * self.period_s)
        self._plant.step(self.period_s, cmd, accel)
        self._tick += 1

    def _make_base_outputs(self) -> dict[str, Any]:
        out = {name: _zero_value(t) for name, t in p.OUTPUT_VARIABLES.items()}
        out.update(
            joint_temperatures=np.full(6, 30.0),
            actual_joint_voltage=np.full(6, 48.0),
            actual_main_voltage=48.0,
            actual_robot_voltage=48.0,
            actual_robot_current=1.0,
            joint_mode=np.full(6, JOINT_MODE_RUNNING),
            actual_tool_accelerometer=np.array([0.0, 0.0, -9.81]),
            speed_scaling=1.0,
            target_speed_fraction=1.0,
            tool_mode=255,
        )
        return out

    def _build_outputs(self, *, first: bool = False) -> dict[str, Any]:
        plant = self._plant
        assert plant is not None
        dt = self.period_s
        q = np.array(plant.q_rad, dtype=float)
        qd = np.array(plant.qd_rad_s, dtype=float)
        current = np.array(plant.current_a, dtype=float)
        tq = np.array(plant.target_q_rad, dtype=float)
        tqd = np.array(plant.target_qd_rad_s, dtype=float)
        prev = self._prev if not first else {}
        tqdd = (tqd - prev["tqd"]) / dt if prev else np.zeros(6)
        kin, kin_prev = (
            self._kinematic_outputs(q, tq, prev) if first or self._need_kinematics else ({}, {})
        )
        self._prev = {"tqd": tqd, **kin_prev}
        protective = self._protective_stop
        safety_mode = SAFETY_MODE_PROTECTIVE_STOP if protective else SAFETY_MODE_NORMAL
        moving = self._motion is not None
        runtime_state = RUNTIME_STATE_PLAYING if moving else RUNTIME_STATE_STOPPED
        out = dict(self._base_outputs)
        for name, value in self._inputs.items():
            if name in out:
                out[name] = value
        out.update(kin)
        out.update(
            timestamp=self._tick * dt + self._faults.clock_offset_s,
            actual_q=q,
            actual_qd=qd,
            actual_current=current,
            target_current=current,
            joint_control_output=current,
            target_q=tq,
            target_qd=tqd,
            target_qdd=tqdd,
            robot_mode=ROBOT_MODE_RUNNING,
            safety_mode=safety_mode,
            safety_status=safety_mode,
            safety_status_bits=(
                SAFETY_STATUS_BIT_PROTECTIVE_STOPPED if protective else SAFETY_STATUS_BIT_NORMAL
            ),
            robot_status_bits=ROBOT_STATUS_BIT_POWER_ON
            | (ROBOT_STATUS_BIT_PROGRAM_RUNNING if moving else 0),
            runtime_state=runtime_state,
            actual_momentum=0.0,
        )
        self._state_candidate = ControllerState(
            timestamp_s=self._tick * dt,
            q_rad=q,
            qd_rad_s=qd,
            current_a=current,
            target_q_rad=tq,
            target_qd_rad_s=tqd,
            robot_mode=ROBOT_MODE_RUNNING,
            safety_mode=safety_mode,
            runtime_state=runtime_state,
            tick=self._tick,
        )
        return out

    def _kinematic_outputs(
        self, q: np.ndarray, tq: np.ndarray, prev: Mapping[str, Any]
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """TCP pose/speed and elbow outputs (speeds by differences with the previous tick; zero
        on the first tick they are computed), and what the next tick needs of this one."""
        dt = self.period_s
        pose, rot, elbow = tcp_and_elbow(q)
        tpose, trot, _ = tcp_and_elbow(tq)
        tcp_speed = np.zeros(6)
        ttcp_speed = np.zeros(6)
        elbow_velocity = np.zeros(3)
        if "pose" in prev:
            tcp_speed[:3] = (pose[:3] - prev["pose"][:3]) / dt
            tcp_speed[3:] = rotation_vector(rot @ prev["rot"].T) / dt
            ttcp_speed[:3] = (tpose[:3] - prev["tpose"][:3]) / dt
            ttcp_speed[3:] = rotation_vector(trot @ prev["trot"].T) / dt
            elbow_velocity = (elbow - prev["elbow"]) / dt
        outputs = {
            "actual_TCP_pose": pose,
            "target_TCP_pose": tpose,
            "actual_TCP_speed": tcp_speed,
            "target_TCP_speed": ttcp_speed,
            "elbow_position": elbow,
            "elbow_velocity": elbow_velocity,
        }
        return outputs, {"pose": pose, "rot": rot, "tpose": tpose, "trot": trot, "elbow": elbow}

    def _update_kinematics_need(self) -> None:
        """Recompute whether any connected client's output recipe needs kinematics."""
        with self._lock:
            self._need_kinematics = any(
                KINEMATIC_OUTPUTS.intersection(r.names)
                for c in self._rtde_conns
                for r in c.output_recipes.values()
            )

    def _publish(self, ticks: list[tuple[int, dict[str, Any]]]) -> None:
        with self._tick_cond:
            self._state = self._state_candidate
            self._tick_cond.notify_all()
        with self._lock:
            conns = list(self._rtde_conns)
        for conn in conns:
            conn.deliver(ticks)


def _shutdown(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()


def run_fake_ur(
    host: str = "127.0.0.1",
    rtde_port: int = p.DEFAULT_RTDE_PORT,
    script_port: int = 30003,
    model: Model = "cb3",
    control_port: int | None = None,
    plant_factory: Callable[[], FakeURPlant] | None = None,
    *,
    fake_bridge: bool = False,
    q0_rad: np.ndarray | None = None,
    realtime: bool = False,
) -> None:
    """Run a fake UR controller until Ctrl-C or SIGTERM (blocking; for ``driftguard fake-ur``).

    Logs ``fake-ur ready rtde_port=<n> script_port=<n> control_port=<n|None>`` (INFO) once the
    ports are bound, so a parent process can read the actual ports when it passed 0; with
    ``fake_bridge`` the same process also runs the FDC2214 fake bridge on a pty, fed by the
    plant's ``sensor_counts_at`` when it has one (the twin plant), and the ready line ends with
    ``bridge_port=<path>``. ``realtime``: SCHED_FIFO clock (see :class:`FakeURController`).
    """
    from app.devices.fdc2214.fake_bridge import FakeBridge

    controller = FakeURController(
        host, rtde_port, script_port, model, plant_factory, control_port=control_port,
        q0_rad=q0_rad, realtime=realtime,
    )  # fmt: skip
    bridge: FakeBridge | None = None
    previous = None
    if threading.current_thread() is threading.main_thread():

        def _on_sigterm(signum: int, frame: object) -> None:
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        controller.start()
        ready = (
            f"fake-ur ready rtde_port={controller.rtde_port} "
            f"script_port={controller.script_port} control_port={controller.control_port}"
        )
        if fake_bridge:
            bridge = FakeBridge(counts_at=getattr(controller.plant, "sensor_counts_at", None))
            bridge.start()
            ready += f" bridge_port={bridge.port_path}"
        log.info("%s", ready)
        controller.serve_forever()
    finally:
        if bridge is not None:
            bridge.stop()
        controller.stop()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


__all__ = [
    "CONTROLLER_VERSIONS",
    "CONTROL_RATE_HZ",
    "ControllerState",
    "FakeURController",
    "FaultConfig",
    "ScriptCommand",
    "parse_urscript_line",
    "run_fake_ur",
]
