"""Run a :class:`~app.devices.fake_ur.server.FakeURController` in a child process.

Needed for clients that block the GIL while doing socket I/O (ur-rtde's constructors), and handy
to test against "a real server in its own process". The child always opens a control port, so
the parent can read the plant state (``state``) and set faults over TCP::

    with FakeURProcess(model="cb3") as fake:          # ephemeral ports
        fake.rtde_port, fake.script_port               # ports bound by the child
        fake.state()["q_rad"]                          # latest tick, SI units
        fake.control("fault protective_stop")
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import socket
from collections.abc import Callable
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any

import numpy as np

from app.devices.fake_ur.plant import FakeURPlant
from app.devices.fake_ur.server import FakeURController, FaultConfig, Model
from app.devices.fdc2214.fake_bridge import FakeBridge

log = logging.getLogger(__name__)


def send_control_command(host: str, port: int, line: str, timeout: float = 2.0) -> str:
    """Send one line to a fake UR control port and return its reply line (without newline).

    Raises:
        RuntimeError: the reply starts with ``error``.
        OSError: connection problems or timeout.
    """
    with socket.create_connection((host, port), timeout=timeout) as sock:
        sock.sendall(line.strip().encode("utf-8") + b"\n")
        buf = b""
        while b"\n" not in buf:
            chunk = sock.recv(65536)
            if not chunk:
                break
            buf += chunk
    reply = buf.split(b"\n", 1)[0].decode("utf-8", errors="replace")
    if not reply.startswith("ok"):
        raise RuntimeError(f"fake UR control {line!r}: {reply or 'no reply'}")
    return reply


def _child_main(conn: Connection, stop_event: Any, kwargs: dict[str, Any]) -> None:
    logging.basicConfig(level=kwargs.pop("log_level", logging.WARNING))
    bridge_kwargs = kwargs.pop("bridge_kwargs", None)
    bridge: FakeBridge | None = None
    try:
        controller = FakeURController(**kwargs)
        controller.start()
    except BaseException as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        conn.close()
        return
    try:
        bridge_port = None
        if bridge_kwargs is not None:
            source = getattr(controller.plant, "sensor_counts_at", None)
            bridge = FakeBridge(**({"counts_at": source} | bridge_kwargs))
            bridge.start()
            bridge_port = bridge.port_path
        ports = (controller.rtde_port, controller.script_port, controller.control_port)
        conn.send(("ok", (*ports, bridge_port)))
        conn.close()
        stop_event.wait()
    finally:
        if bridge is not None:
            bridge.stop()
        controller.stop()


class FakeURProcess:
    """A fake UR controller in a spawned child process.

    Args:
        host: listen address.
        rtde_port, script_port, control_port: ports (0 = ephemeral, read back after start()).
        model: "cb3" or "e-series".
        plant_factory: picklable zero-argument plant factory (top-level callable or partial).
        plant: instead of ``plant_factory``, a plant by name: "twin" (the collision twin,
            :class:`~app.devices.fake_ur.twin_plant.TwinPlant`) or "kinematic"; default
            kinematic.
        plant_kwargs: keyword arguments of that plant (e.g. ``params``, ``seed``).
        q0_rad: start pose, rad (default: the paper's pose).
        fake_bridge: the child also runs the FDC2214 fake bridge on a pty, fed by the plant's
            contact force (twin plant); its path is :attr:`bridge_port` after start().
        bridge_kwargs: keyword arguments of that FakeBridge (e.g. ``latency_mean_s``).
        realtime: the child's clock and flusher threads run ``SCHED_FIFO`` where permitted
            (see :class:`~app.devices.fake_ur.server.FakeURController`).
        faults: initial faults.
        start_timeout_s: how long to wait for the child to bind its ports, s.
        log_level: logging level in the child.
    """

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        rtde_port: int = 0,
        script_port: int = 0,
        control_port: int = 0,
        model: Model = "cb3",
        plant_factory: Callable[[], FakeURPlant] | None = None,
        faults: FaultConfig | None = None,
        start_timeout_s: float = 20.0,
        log_level: int = logging.WARNING,
        plant: str | None = None,
        plant_kwargs: dict[str, Any] | None = None,
        q0_rad: np.ndarray | None = None,
        fake_bridge: bool = False,
        bridge_kwargs: dict[str, Any] | None = None,
        realtime: bool = False,
    ) -> None:
        self.host = host
        self.model: Model = model
        if plant is not None:
            if plant_factory is not None:
                raise ValueError("give plant_factory or plant, not both")
            from app.devices.fake_ur.twin_plant import plant_factory as named_plant

            plant_factory = named_plant(plant, **(plant_kwargs or {}))
        self._kwargs: dict[str, Any] = {
            "host": host,
            "rtde_port": rtde_port,
            "script_port": script_port,
            "model": model,
            "plant_factory": plant_factory,
            "control_port": control_port,
            "faults": faults,
            "log_level": log_level,
            "q0_rad": None if q0_rad is None else np.asarray(q0_rad, float),
            "bridge_kwargs": dict(bridge_kwargs or {}) if fake_bridge else None,
            "realtime": bool(realtime),
        }
        self._timeout = start_timeout_s
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._stop_event: Any = None
        self.rtde_port = 0
        self.script_port = 0
        self.control_port = 0
        self.bridge_port: str | None = None

    def start(self) -> FakeURProcess:
        """Spawn the child and wait until its ports are bound.

        Raises:
            OSError: the child could not bind a port (e.g. 30004 in use).
            TimeoutError: the child did not report in time.
        """
        parent_conn, child_conn = self._ctx.Pipe(duplex=False)
        self._stop_event = self._ctx.Event()
        self._proc = self._ctx.Process(
            target=_child_main,
            args=(child_conn, self._stop_event, dict(self._kwargs)),
            name="fake-ur",
            daemon=True,
        )
        self._proc.start()
        child_conn.close()
        try:
            if not parent_conn.poll(self._timeout):
                raise TimeoutError("fake UR child did not start in time")
            status, payload = parent_conn.recv()
        except (EOFError, TimeoutError):
            self.stop()
            raise
        finally:
            parent_conn.close()
        if status != "ok":
            self.stop()
            raise OSError(f"fake UR child failed to start: {payload}")
        self.rtde_port, self.script_port, self.control_port, self.bridge_port = payload
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the child to stop, then terminate/kill it if it does not. Idempotent."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if self._stop_event is not None:
            self._stop_event.set()
        proc.join(timeout)
        if proc.is_alive():
            log.warning("fake UR child did not stop; terminating")
            proc.terminate()
            proc.join(timeout)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout)

    @property
    def is_alive(self) -> bool:
        """Whether the child process runs."""
        return self._proc is not None and self._proc.is_alive()

    def control(self, line: str, timeout: float = 2.0) -> str:
        """Send a control-port command (see FakeURController.handle_control_command)."""
        return send_control_command(self.host, self.control_port, line, timeout)

    def state(self) -> dict[str, Any]:
        """Latest tick as a dict (timestamp_s, q_rad, qd_rad_s, current_a, ..., safety_mode)."""
        return json.loads(self.control("state").split(" ", 1)[1])

    def __enter__(self) -> FakeURProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
