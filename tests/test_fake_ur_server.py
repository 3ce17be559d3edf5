"""Fake UR controller against this package's RTDE client and URScript sender (in-process)."""

from __future__ import annotations

import json
import logging
import socket
import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from app.devices.fake_ur import (
    PAPER_POSE_Q_RAD,
    FakeURController,
    FakeURProcess,
    FaultConfig,
    KinematicPlant,
    send_control_command,
)
from app.devices.fake_ur.cli import app as fake_ur_app
from app.devices.rtde import protocol as p
from app.devices.rtde.client import RTDEClient
from app.devices.rtde.protocol import (
    RTDEConnectionError,
    RTDEProtocolError,
    RTDESetupError,
    RTDETimeoutError,
)
from app.devices.rtde.urscript import URScriptClient

pytestmark = pytest.mark.timeout(20)

SPEED = np.deg2rad(4.0)  # rad/s, a test speed of the paper
FIELDS = ["timestamp", "actual_q", "actual_qd", "actual_current", "safety_mode", "robot_mode"]


@pytest.fixture
def controller() -> Iterator[FakeURController]:
    with FakeURController(rtde_port=0, script_port=0, control_port=0) as ctrl:
        yield ctrl


@pytest.fixture
def e_controller() -> Iterator[FakeURController]:
    with FakeURController(rtde_port=0, script_port=0, model="e-series") as ctrl:
        yield ctrl


def _client(ctrl: FakeURController, timeout: float = 2.0) -> RTDEClient:
    client = RTDEClient("127.0.0.1", ctrl.rtde_port, timeout).connect()
    assert client.negotiate_protocol_version(2)
    return client


def _streaming(ctrl: FakeURController, frequency: float = 125.0, fields=FIELDS) -> RTDEClient:
    client = _client(ctrl)
    client.setup_outputs(fields, frequency)
    client.send_start()
    return client


def _count_for(client: RTDEClient, seconds: float) -> int:
    client.receive(timeout=1.0)  # first package, then count for a fixed wall-clock window
    n = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.receive(timeout=1.0)
        n += 1
    return n


def _wait_until(predicate, timeout: float = 2.0, interval: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


# --- RTDE handshake --------------------------------------------------------------------------


def test_protocol_version_and_controller_version(controller, e_controller) -> None:
    with _client(controller) as client:
        v = client.get_controller_version()
        assert (v.major, v.minor) == (3, 15)
    with _client(e_controller) as client:
        assert client.get_controller_version().major == 5
    with RTDEClient("127.0.0.1", controller.rtde_port, 2.0) as client:
        assert client.negotiate_protocol_version(1) is False
        assert client.negotiate_protocol_version(3) is False
        assert client.negotiate_protocol_version(2) is True


def test_setup_outputs_not_found_names_the_variable(controller) -> None:
    with _client(controller) as client:
        with pytest.raises(RTDESetupError, match="'no_such_output' NOT_FOUND"):
            client.setup_outputs(["timestamp", "no_such_output"], 125.0)
        with pytest.raises(RTDESetupError, match="ft_raw_wrench"):  # e-Series only
            client.setup_outputs(["ft_raw_wrench"], 125.0)
        recipe = client.setup_outputs(["timestamp", "actual_q"], 125.0)
        assert recipe.recipe_id >= 1 and recipe.types == ("DOUBLE", "VECTOR6D")


def _raw_request(port: int, data: bytes) -> p.Package:
    with socket.create_connection(("127.0.0.1", port), timeout=2.0) as sock:
        sock.sendall(p.encode_request_protocol_version(2) + data)
        dec = p.PackageDecoder()
        got: list[p.Package] = []
        while len(got) < 2:
            got.extend(dec.feed(sock.recv(4096)))
    return got[1]


def test_trailing_comma_empty_name_is_ignored(controller) -> None:
    """ur-rtde sends "a,b," — the empty last name must not be answered NOT_FOUND."""
    payload = struct.pack(">d", 125.0) + b"timestamp,actual_q,actual_current,"
    reply = _raw_request(
        controller.rtde_port, p.encode_package(p.PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, payload)
    )
    recipe_id, types = p.decode_setup_reply(reply.payload)
    assert recipe_id == 1
    assert reply.payload[1:] == b"DOUBLE,VECTOR6D,VECTOR6D"
    assert types == ["DOUBLE", "VECTOR6D", "VECTOR6D"]


def test_packages_arrive_at_125_hz_cb3(controller) -> None:
    with _streaming(controller) as client:
        n = _count_for(client, 1.0)
    assert 112 <= n <= 138, n


def test_packages_arrive_at_500_hz_e_series(e_controller) -> None:
    with _streaming(e_controller, 500.0) as client:
        n = _count_for(client, 1.0)
        sample = client.receive()
    assert 450 <= n <= 550, n
    assert sample["robot_mode"] == 7 and sample["safety_mode"] == 1


def test_lower_frequency_and_several_recipes(controller) -> None:
    with _client(controller) as client:
        fast = client.setup_outputs(["timestamp"], 125.0)
        slow = client.setup_outputs(["timestamp", "actual_current"], 25.0)
        assert slow.recipe_id != fast.recipe_id
        client.send_start()
        counts = {fast.recipe_id: 0, slow.recipe_id: 0}
        end = time.monotonic() + 0.8
        while time.monotonic() < end:
            rid, values = client.receive_package(timeout=1.0)
            counts[rid] += 1
            if rid == slow.recipe_id:
                assert values["actual_current"].shape == (6,)
    assert 90 <= counts[fast.recipe_id] <= 110
    assert 17 <= counts[slow.recipe_id] <= 23


@pytest.mark.parametrize(
    ("model", "ok", "too_high"), [("cb3", 125.0, 126.0), ("e-series", 500.0, 600.0)]
)
def test_too_high_frequency_is_refused(model: str, ok: float, too_high: float) -> None:
    with FakeURController(rtde_port=0, script_port=0, model=model) as ctrl, _client(ctrl) as client:
        with pytest.raises(RTDESetupError, match="recipe id 0"):
            client.setup_outputs(["timestamp"], too_high)
        msg = client.wait_text_message(timeout=1.0)
        assert "out of range" in msg.message and msg.level == p.WarningLevel.ERROR
        with pytest.raises(RTDESetupError):
            client.setup_outputs(["timestamp"], 0.0)
        assert client.setup_outputs(["timestamp"], ok).recipe_id >= 1


def test_pause_stops_the_stream_and_start_resumes(controller) -> None:
    with _streaming(controller) as client:
        client.receive()
        client.send_pause()
        leftovers = 0
        with pytest.raises(RTDETimeoutError):
            while True:  # only packages sent before the pause reply may remain
                client.receive(timeout=0.3)
                leftovers += 1
        assert leftovers <= 2
        client.send_start()
        assert client.receive(timeout=1.0)["timestamp"] > 0


def test_multiple_simultaneous_clients(controller) -> None:
    clients = [_streaming(controller) for _ in range(3)]
    try:
        assert controller.rtde_connection_count == 3
        stamps = [[c.receive()["timestamp"] for _ in range(20)] for c in clients]
        for s in stamps:
            assert np.all(np.diff(s) > 0)
            np.testing.assert_allclose(np.diff(s), 1 / 125, atol=1e-9)
    finally:
        for c in clients:
            c.disconnect()
    assert _wait_until(lambda: controller.rtde_connection_count == 0)


def test_setup_inputs_and_input_packages(controller) -> None:
    with _client(controller) as a, _client(controller) as b:
        recipe = a.setup_inputs(["input_double_register_24", "input_int_register_24"])
        assert recipe.types == ("DOUBLE", "INT32")
        with pytest.raises(RTDESetupError, match="IN_USE"):
            b.setup_inputs(["input_double_register_24"])
        with pytest.raises(RTDESetupError, match="NOT_FOUND"):
            b.setup_inputs(["actual_q"])
        a.setup_outputs(["timestamp", "input_double_register_24"], 125.0)
        a.send_start()
        a.send_input(recipe, {"input_double_register_24": 0.125, "input_int_register_24": -3})
        assert _wait_until(lambda: controller.inputs.get("input_int_register_24") == -3)
        assert _wait_until(lambda: a.receive()["input_double_register_24"] == 0.125)


def test_values_match_the_plant(controller) -> None:
    with _streaming(controller) as client:
        sample = client.receive()
    np.testing.assert_allclose(sample["actual_q"], PAPER_POSE_Q_RAD, atol=1e-12)
    np.testing.assert_allclose(sample["actual_qd"], 0.0, atol=1e-12)
    np.testing.assert_allclose(sample["actual_current"], 0.05, atol=0.02)
    assert sample["robot_mode"] == 7 and sample["safety_mode"] == 1


# --- URScript --------------------------------------------------------------------------------


def test_speedj_moves_joint_1_at_commanded_speed(controller) -> None:
    with URScriptClient("127.0.0.1", controller.script_port) as script:
        script.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 5.0)
        t0 = controller.state().timestamp_s
        s1 = controller.wait_for_timestamp(t0 + 0.3)
        s2 = controller.wait_for_timestamp(s1.timestamp_s + 0.4)
        assert s2.qd_rad_s[0] == pytest.approx(SPEED, abs=1e-4)
        np.testing.assert_allclose(s2.qd_rad_s[1:], 0.0, atol=1e-12)
        moved = s2.q_rad[0] - s1.q_rad[0]
        assert moved == pytest.approx(SPEED * (s2.timestamp_s - s1.timestamp_s), rel=0.02)
        assert s2.runtime_state == 2
        script.stopj(2.0)


def test_dead_man_decelerates_after_t(controller) -> None:
    with _streaming(controller, fields=["timestamp", "actual_qd", "target_qd"]) as rtde:
        with URScriptClient("127.0.0.1", controller.script_port) as script:
            script.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 0.25)
        samples = []
        end = time.monotonic() + 0.8
        while time.monotonic() < end:
            samples.append(rtde.receive())
    qd = np.array([s["actual_qd"][0] for s in samples])
    t = np.array([s["timestamp"] for s in samples])
    assert qd.max() == pytest.approx(SPEED, abs=1e-3)  # it reached the speed
    assert abs(qd[-1]) < 1e-5  # and stopped without a new speedj
    t_peak_end = t[np.nonzero(qd > 0.99 * SPEED)[0][-1]]
    t_start = t[np.nonzero(qd > 1e-6)[0][0]]
    # commanded for 0.25 s, then a 0.035 s ramp at 2 rad/s² (+ servo lag)
    assert 0.2 <= t_peak_end - t_start <= 0.35


def test_stopj_stops(controller) -> None:
    with URScriptClient("127.0.0.1", controller.script_port) as script:
        script.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 10.0)
        t0 = controller.state().timestamp_s
        moving = controller.wait_for_timestamp(t0 + 0.2)
        assert moving.qd_rad_s[0] > 0.9 * SPEED
        script.stopj(2.0)
        stopped = controller.wait_for_timestamp(moving.timestamp_s + 0.3)
    assert abs(stopped.qd_rad_s[0]) < 1e-5
    assert stopped.runtime_state == 1


def test_garbage_line_is_ignored_and_logged(controller, caplog) -> None:
    caplog.set_level(logging.WARNING, logger="app.devices.fake_ur.server")
    with _streaming(controller) as rtde, URScriptClient("127.0.0.1", controller.script_port) as s:
        s.send_line("rm -rf / ; movex(")
        msg = rtde.wait_text_message(timeout=2.0)
        assert "not understood" in msg.message and "movex(" in msg.message
        assert msg.source == "URScript"
        assert any("movex(" in r.getMessage() for r in caplog.records)
        np.testing.assert_allclose(controller.state().qd_rad_s, 0.0)
        s.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 5.0)  # the connection still works
        t0 = controller.state().timestamp_s
        assert controller.wait_for_timestamp(t0 + 0.3).qd_rad_s[0] > 0.9 * SPEED


# --- faults ----------------------------------------------------------------------------------


def test_fault_drop_closes_connections(controller) -> None:
    with _streaming(controller) as client:
        client.receive()
        reply = send_control_command("127.0.0.1", controller.control_port, "fault drop")
        assert reply == "ok dropped 1"
        with pytest.raises(RTDEConnectionError):
            for _ in range(1000):
                client.receive(timeout=1.0)


def test_fault_drop_after_from_constructor() -> None:
    faults = FaultConfig(drop_after_s=0.3)
    with FakeURController(rtde_port=0, script_port=0, faults=faults) as ctrl:
        with _streaming(ctrl) as client:
            t0 = time.monotonic()
            with pytest.raises(RTDEConnectionError):
                for _ in range(1000):
                    client.receive(timeout=1.0)
            assert 0.2 <= time.monotonic() - t0 <= 0.6


def test_fault_stop_sending_window(controller) -> None:
    with _streaming(controller) as client:
        stamps = [client.receive()["timestamp"]]
        arrivals = [time.monotonic()]
        controller.set_fault("stop_sending", 0.5)
        end = time.monotonic() + 1.2
        while time.monotonic() < end:
            stamps.append(client.receive(timeout=1.5)["timestamp"])
            arrivals.append(time.monotonic())
    assert 0.45 <= np.max(np.diff(arrivals)) <= 0.8
    assert 0.45 <= np.max(np.diff(stamps)) <= 0.8  # controller time went on meanwhile


def test_fault_stop_sending_until_cleared_via_control_port(controller) -> None:
    port = controller.control_port
    with _streaming(controller) as client:
        client.receive()
        assert send_control_command("127.0.0.1", port, "fault stop_sending").startswith("ok")
        with pytest.raises(RTDETimeoutError):
            for _ in range(5):
                client.receive(timeout=0.3)
        send_control_command("127.0.0.1", port, "fault clear")
        assert client.receive(timeout=1.0)["timestamp"] > 0


def test_fault_delay(controller) -> None:
    with _streaming(controller) as client:
        client.receive()
        t_set = time.monotonic()
        send_control_command("127.0.0.1", controller.control_port, "fault delay 0.1")
        samples = []
        while time.monotonic() < t_set + 0.9:
            ts = client.receive(timeout=1.0)["timestamp"]
            samples.append((time.monotonic(), ts, controller.state().timestamp_s))
    late = [s for s in samples if s[0] > t_set + 0.3]  # the client keeps up: fresh arrivals
    lags = [now_ts - ts for _, ts, now_ts in late]
    assert 0.08 <= min(lags) and max(lags) <= 0.2
    rate = (len(late) - 1) / (late[-1][0] - late[0][0])
    assert 105 <= rate <= 145  # latency, not a lower rate


def test_fault_protective_stop(controller) -> None:
    fields = ["timestamp", "actual_qd", "safety_mode", "safety_status_bits"]
    with (
        _streaming(controller, fields=fields) as rtde,
        URScriptClient("127.0.0.1", controller.script_port) as script,
    ):
        script.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 10.0)
        assert _wait_until(lambda: rtde.receive()["actual_qd"][0] > 0.9 * SPEED)
        controller.set_fault("protective_stop")
        assert _wait_until(lambda: rtde.receive()["safety_mode"] == 3)
        assert _wait_until(lambda: abs(rtde.receive()["actual_qd"][0]) < 1e-6)
        sample = rtde.receive()
        assert sample["safety_status_bits"] & (1 << 2)
        script.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 10.0)  # refused during the stop
        time.sleep(0.2)
        assert abs(controller.state().qd_rad_s[0]) < 1e-6
        assert any("protective stop" in m.message.lower() for m in rtde.pop_text_messages())
        controller.clear_faults()
        assert _wait_until(lambda: rtde.receive()["safety_mode"] == 1)


def test_fault_protective_stop_from_constructor() -> None:
    with FakeURController(
        rtde_port=0, script_port=0, faults=FaultConfig(protective_stop=True)
    ) as ctrl:
        with _streaming(ctrl) as client:
            assert client.receive()["safety_mode"] == 3


@pytest.mark.parametrize("kind", ["size", "type", "short"])
def test_fault_corrupt_package_is_detected(controller, kind: str) -> None:
    with _streaming(controller) as client:
        client.receive()
        reply = send_control_command("127.0.0.1", controller.control_port, f"fault corrupt {kind}")
        assert reply == f"ok corrupt {kind}"
        with pytest.raises(RTDEProtocolError):
            for _ in range(100):
                client.receive(timeout=1.0)
        if kind == "short":  # well framed: the stream is still in sync and goes on
            assert client.receive(timeout=1.0)["timestamp"] > 0
        else:  # framing lost: the client closes the connection
            assert not client.is_connected


def test_fault_corrupt_after_packages_from_constructor() -> None:
    faults = FaultConfig(corrupt_after_packages=5, corrupt_kind="short")
    with FakeURController(rtde_port=0, script_port=0, faults=faults) as ctrl:
        with _streaming(ctrl) as client:
            for _ in range(4):
                client.receive()
            with pytest.raises(RTDEProtocolError, match="expected"):
                client.receive()


def test_control_port_commands(controller) -> None:
    port = controller.control_port
    assert send_control_command("127.0.0.1", port, "ping") == "ok pong"
    state = json.loads(send_control_command("127.0.0.1", port, "state")[3:])
    np.testing.assert_allclose(state["q_rad"], PAPER_POSE_Q_RAD)
    assert state["safety_mode"] == 1
    for bad in ("fault delay abc", "fault explode", "dance"):
        with pytest.raises(RuntimeError, match="error"):
            send_control_command("127.0.0.1", port, bad)
    assert "fault drop" in send_control_command("127.0.0.1", port, "help")


# --- lifecycle, process, CLI -----------------------------------------------------------------


def test_stop_joins_threads_and_releases_ports() -> None:
    ctrl = FakeURController(rtde_port=0, script_port=0, control_port=0)
    ctrl.start()
    client = _streaming(ctrl)
    client.receive()
    port = ctrl.rtde_port
    ctrl.stop()
    client.disconnect()
    names = [t.name for t in threading.enumerate()]
    assert not [n for n in names if n.startswith(("fake-ur", "rtde-"))], names
    with socket.create_server(("127.0.0.1", port)):  # the port is free again
        pass
    ctrl.stop()  # idempotent


def test_custom_plant_factory_and_pose() -> None:
    q0 = np.zeros(6)
    factory = lambda: KinematicPlant(current_offset_a=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6],  # noqa: E731
                                     current_noise_a=0.0)  # fmt: skip
    with FakeURController(rtde_port=0, script_port=0, plant_factory=factory, q0_rad=q0) as ctrl:
        with _streaming(ctrl, fields=["actual_q", "actual_current", "actual_TCP_pose"]) as client:
            sample = client.receive()
    np.testing.assert_array_equal(sample["actual_q"], q0)
    np.testing.assert_array_equal(sample["actual_current"], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    # UR10 at q = 0: flange at x = a2 + a3, y = -(d4 + d6), z = d1 - d5
    np.testing.assert_allclose(
        sample["actual_TCP_pose"][:3], [-1.1843, -0.256141, 0.0116], atol=1e-9
    )


def test_fake_ur_in_its_own_process() -> None:
    with FakeURProcess(model="e-series") as fake:
        assert fake.is_alive
        with RTDEClient("127.0.0.1", fake.rtde_port, 5.0) as client:
            assert client.negotiate_protocol_version()
            assert client.get_controller_version().major == 5
            client.setup_outputs(["timestamp", "actual_q"], 500.0)
            client.send_start()
            first = client.receive()["timestamp"]
            with URScriptClient("127.0.0.1", fake.script_port) as script:
                script.speedj([SPEED, 0, 0, 0, 0, 0], 2.0, 5.0)
                assert _wait_until(lambda: fake.state()["qd_rad_s"][0] > 0.9 * SPEED)
            assert client.receive()["timestamp"] > first
            fake.control("fault protective_stop")
            assert _wait_until(lambda: fake.state()["safety_mode"] == 3)
    assert not fake.is_alive


def test_fake_ur_process_reports_busy_port() -> None:
    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        with pytest.raises(OSError, match=r"in use|Address"):
            FakeURProcess(rtde_port=port).start()


def test_cli_help_mounted_like_the_lead_will() -> None:
    main = typer.Typer()
    main.add_typer(fake_ur_app)

    @main.command()
    def other() -> None:
        """Another command, so the group keeps subcommand names."""

    result = CliRunner().invoke(main, ["fake-ur", "--help"])
    assert result.exit_code == 0, result.output
    for option in ("--host", "--rtde-port", "--script-port", "--model", "--control-port"):
        assert option in result.output
    assert "e-series" in result.output


class _StillPlant:
    """A minimal plant written only against the FakeURPlant protocol (what the twin will do)."""

    def __init__(self) -> None:
        self.q = np.zeros(6)
        self.steps = 0

    def reset(self, q0_rad: np.ndarray) -> None:
        self.q = np.array(q0_rad, dtype=float)

    def step(self, dt_s: float, qd_cmd_rad_s: np.ndarray, accel_rad_s2: float) -> None:
        self.steps += 1
        self.q = self.q + np.asarray(qd_cmd_rad_s) * dt_s  # ideal speed tracking

    @property
    def q_rad(self) -> np.ndarray:
        return self.q.copy()

    @property
    def qd_rad_s(self) -> np.ndarray:
        return np.zeros(6)

    @property
    def current_a(self) -> np.ndarray:
        return np.full(6, 1.75)

    @property
    def target_q_rad(self) -> np.ndarray:
        return self.q.copy()

    @property
    def target_qd_rad_s(self) -> np.ndarray:
        return np.zeros(6)


def test_any_plant_following_the_protocol_plugs_in() -> None:
    from app.devices.fake_ur import FakeURPlant

    plant = _StillPlant()
    assert isinstance(plant, FakeURPlant) and isinstance(KinematicPlant(), FakeURPlant)
    with FakeURController(rtde_port=0, script_port=0, plant_factory=lambda: plant) as ctrl:
        with _streaming(ctrl, fields=["timestamp", "actual_q", "actual_current"]) as client:
            sample = client.receive()
    np.testing.assert_allclose(sample["actual_q"], PAPER_POSE_Q_RAD)
    np.testing.assert_array_equal(sample["actual_current"], 1.75)
    assert plant.steps > 0


# --- the clock's own sending ---------------------------------------------------------------


def test_kinematics_are_computed_only_while_a_recipe_asks_for_them(controller) -> None:
    assert controller._need_kinematics is False
    with _streaming(controller, fields=["timestamp", "actual_TCP_pose", "actual_TCP_speed"]) as c:
        assert controller._need_kinematics is True
        with URScriptClient("127.0.0.1", controller.script_port) as script:
            script.speedj([SPEED, 0, 0, 0, 0, 0], 10.0, 0.5)
            for _ in range(20):
                a = c.receive(timeout=1.0)
            b = c.receive(timeout=1.0)
        dt = b["timestamp"] - a["timestamp"]
        # TCP speed is the difference of consecutive poses: a moving base joint moves the TCP
        v = (b["actual_TCP_pose"][:3] - a["actual_TCP_pose"][:3]) / dt
        np.testing.assert_allclose(b["actual_TCP_speed"][:3], v, rtol=0.05, atol=1e-4)
        assert np.linalg.norm(v) > 0.01
    assert _wait_until(lambda: controller._need_kinematics is False)


def test_a_client_that_does_not_read_is_dropped_and_the_clock_keeps_time(
    monkeypatch, caplog
) -> None:
    import app.devices.fake_ur.server as server

    monkeypatch.setattr(server, "_MAX_BACKLOG_BYTES", 4096)
    original = server.FakeURController._on_accept

    def small_buffers(self, kind, sock, peer):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        original(self, kind, sock, peer)

    monkeypatch.setattr(server.FakeURController, "_on_accept", small_buffers)
    with FakeURController(rtde_port=0, script_port=0, model="e-series") as ctrl:
        raw = socket.socket()
        raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        raw.connect(("127.0.0.1", ctrl.rtde_port))
        client = RTDEClient("127.0.0.1", ctrl.rtde_port, 2.0)
        client._sock = raw  # the handshake through our client, then it stops reading
        assert client.negotiate_protocol_version(2)
        client.setup_outputs(list(p.OUTPUT_VARIABLES)[:40], 500.0)
        client.send_start()
        t0 = ctrl.state().timestamp_s
        assert _wait_until(lambda: ctrl.rtde_connection_count == 0, timeout=10.0)
        w1, t1 = time.monotonic(), ctrl.state().timestamp_s
        time.sleep(0.2)
        w2, t2 = time.monotonic(), ctrl.state().timestamp_s
        assert t1 > t0
        # the clock kept time (a send blocked for the 1 s timeout would show; a host stall of
        # tens of ms, which this machine has, is caught up by the clock's burst)
        assert t2 - t1 == pytest.approx(w2 - w1, abs=0.3)
        raw.close()
    assert any("does not read its data" in r.getMessage() for r in caplog.records)
