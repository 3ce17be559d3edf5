"""The worker's physical backend: stored device configs, runs of a campaign through the run
executor against the fake UR (real TCP, its fake serial bridge), fail-safe and operator stops
stored with their data."""

from __future__ import annotations

import contextlib
import io
import threading
import time
from pathlib import Path

import numpy as np
import pypdf
import pytest
from fastapi.testclient import TestClient
from huey import MemoryHuey

from app.devices.config import FakeURRobotConfig, FDC2214SerialConfig, URRobotConfig
from app.devices.stored_config import DeviceConfigError, robot_device, sensor_config
from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignRequest
from app.jobs.device_executor import DeviceExecutor, open_device_cell
from app.jobs.system import JobSystem, default_executors, make_job_system
from app.settings import get_settings
from app.storage import repository as repo
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

pytestmark = pytest.mark.timeout(120)

#: a joint window (required on a real robot) and a real robot's config that has one
WINDOW = {"q_window_rad": [[-1.0, 1.0]] * 6}
REAL_UR = {"host": "192.168.10.2", "limits": WINDOW}


# --- stored configs ------------------------------------------------------------------------


def test_stored_configs_build_the_typed_driver_configs() -> None:
    ur = robot_device(
        "ur",
        {
            "host": "192.168.10.2",
            "model": "e-series",
            "limits": {"max_speed_rad_s": 0.2, "q_window_rad": [[-1, 1]] * 6},
            "executor": {"realtime": True, "state_timeout_cycles": 2},
        },
    )
    assert isinstance(ur.config, URRobotConfig)
    assert ur.config.rate_hz == 500.0 and ur.config.limits.max_speed_rad_s == 0.2
    assert ur.executor == {"realtime": True, "state_timeout_cycles": 2.0}
    fake = robot_device("fake-ur", {"model": "cb3", "faults": {"protective_stop": True}})
    assert isinstance(fake.config, FakeURRobotConfig) and fake.config.fake_bridge
    assert fake.config.faults == {"protective_stop": True}
    assert sensor_config("fdc2214", {"port": "/dev/ttyACM0"}) == FDC2214SerialConfig("/dev/ttyACM0")


@pytest.mark.parametrize(
    ("backend", "config", "named"),
    [
        ("ur", {}, "config.host: Field required"),
        ("ur", {"host": "x", "rtde_port": "abc"}, "config.rtde_port"),
        ("ur", {"host": "x", "model": "ur20"}, "config.model"),
        ("ur", {"host": "x", "bogus": 1}, "'bogus'"),
        (
            "ur",
            {"host": "x", "limits": {"max_sped": 1}},
            "config.limits: unknown key(s) 'max_sped'",
        ),
        ("ur", {"host": "x", "limits": {"max_accel_rad_s2": -1}}, "max_accel_rad_s2 must be"),
        ("ur", {"host": "x", "executor": {"hold_s": 3}}, "config.executor.hold_s"),
        ("ur", {"host": "x", "executor": {"state_timeout_cycles": 4}}, "at most 3 on a real robot"),
        ("fake-ur", {"executor": {"state_timeout_cycles": 51}}, "less than or equal to 50"),
        ("ur", {"host": "x", "executor": {"realtime": "maybe"}}, "config.executor.realtime"),
        ("fake-ur", {"fake_bridge": False}, "config.fake_bridge"),
        ("fake-ur", {"faults": {"explode": True}}, "config.faults: unknown key(s) 'explode'"),
        ("fake-ur", {"q0_rad": [0.0, 1.0]}, "config.q0_rad"),
        ("kuka", {}, "robot backend 'kuka'"),
        # beyond the UR10's rating (base 120 °/s, elbow 180 °/s) or without a joint window
        ("fake-ur", {"limits": {"max_speed_rad_s": 1000}}, "config.limits.max_speed_rad_s[0]"),
        (
            "ur",
            {"host": "x", "limits": {"max_speed_rad_s": [0.1, 0.1, 3.5, 0.1, 0.1, 0.1],
                                     "q_window_rad": [[-1, 1]] * 6}},
            "max_speed_rad_s[2]: joint 3 at 3.5 rad/s (200.5 °/s) exceeds the UR10's rated",
        ),
        ("ur", {"host": "x"}, "config.limits.q_window_rad: required on a real robot"),
        (
            "fake-ur",
            {"limits": {"q_window_rad": [[-7, 1]] + [[-1, 1]] * 5}},
            "config.limits.q_window_rad[0]",
        ),
    ],
)  # fmt: skip
def test_bad_robot_configs_are_refused_naming_the_field(backend, config, named) -> None:
    with pytest.raises(DeviceConfigError) as info:
        robot_device(backend, config)
    assert named in str(info.value)


def test_limits_at_the_rating_are_accepted() -> None:
    rated = np.deg2rad([120.0, 120.0, 180.0, 180.0, 180.0, 180.0]).tolist()
    fake = robot_device("fake-ur", {"limits": {"max_speed_rad_s": rated}})
    np.testing.assert_allclose(fake.config.limits.max_speed_vector_rad_s, rated)
    window = {"q_window_rad": [[-6.28, 6.28]] * 6}
    assert robot_device("ur", {"host": "x", "limits": window}).config.limits.q_window_rad


def test_bad_sensor_config_is_refused() -> None:
    with pytest.raises(DeviceConfigError, match=r"config\.port: Field required"):
        sensor_config("fdc2214", {})
    with pytest.raises(DeviceConfigError, match="sensor backend 'sim'"):
        sensor_config("sim", {})


def test_api_refuses_a_bad_hardware_device_and_accepts_a_good_one(tmp_path: Path) -> None:
    settings = get_settings(data_dir=tmp_path / "data", device_hosts="192.168.10.0/24,ursim")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        bad = {"kind": "robot", "name": "ur10", "backend": "ur", "config": {"rtde_port": 30004}}
        r = client.post("/api/v1/devices", json=bad)
        assert r.status_code == 422
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "config.host: Field required" in r.json()["detail"]
        assert client.get("/api/v1/devices").json()["total"] == 0  # nothing stored
        fast = {"host": "192.168.10.2", "limits": {"max_speed_rad_s": 1000, **WINDOW}}
        r = client.post("/api/v1/devices", json={**bad, "config": fast})
        assert r.status_code == 422 and "max_speed_rad_s[0]" in r.json()["detail"]
        assert client.get("/api/v1/devices").json()["total"] == 0
        # the worker connects to what is stored: only hosts on the server's allow-list
        for host in ("10.0.0.5", "metadata.internal", "192.168.11.2"):
            elsewhere = {**bad, "config": {"host": host, "limits": WINDOW}}
            r = client.post("/api/v1/devices", json=elsewhere)
            assert r.status_code == 422 and "not in the server's device allow-list" in r.text
        sensor = {"kind": "sensor", "name": "s", "backend": "fdc2214"}
        for port in ("socket://10.0.0.5:9000", "spy:///dev/ttyACM0", "COM3"):
            r = client.post("/api/v1/devices", json={**sensor, "config": {"port": port}})
            assert r.status_code == 422 and "config.port" in r.text, port
        assert client.get("/api/v1/devices").json()["total"] == 0
        good = {**bad, "config": {"host": "192.168.10.2", "model": "cb3", "limits": WINDOW}}
        assert client.post("/api/v1/devices", json=good).status_code == 201
        named = {**bad, "config": {"host": "URSim", "limits": WINDOW}}
        assert client.post("/api/v1/devices", json=named).status_code == 201
        for port in ("/dev/ttyACM0", "socket://192.168.10.7:9000"):
            r = client.post("/api/v1/devices", json={**sensor, "config": {"port": port}})
            assert r.status_code == 201, r.text


# --- campaigns on the fake cell through the job system -------------------------------------


#: a fake cell on a loaded 2-core test machine: the host can stall a process for > 3 cycles
#: (see benchmarks/machine_floor.py), which would end a run with state_timeout by chance
TOLERANT = {"executor": {"state_timeout_cycles": 12}}


def _campaign(factory, system: JobSystem, config: dict, drifts=(0.0, 90.0)) -> int:
    config = {**TOLERANT, **config}
    with factory() as s:
        robot = repo.create_device(s, kind="robot", name="fake", backend="fake-ur", config=config)
        req = CampaignRequest(
            name="cell",
            preset="custom",
            speeds_deg_s=(4.0,),
            drifts_ma_s=drifts,
            repetitions=1,
            hold_s=0.5,
            robot_device_id=robot.id,
        )
        return cj.create_campaign(s, req).id


def _runs(factory, cid: int):
    with factory() as s:
        return repo.list_runs(s, campaign_id=cid).items


def test_a_campaign_on_the_fake_cell_runs_through_the_executor(factory, tmp_path) -> None:
    system = make_job_system(MemoryHuey(immediate=True), factory)
    assert system.executors["fake-ur"].physical
    cid = _campaign(factory, system, {"model": "cb3"})
    cj.queue_campaign(system, cid)
    runs = _runs(factory, cid)
    assert [r.status for r in runs] == ["done", "done"], [r.error for r in runs]
    for run in runs:
        assert run.physical
        ex = run.conditions["executor"]
        assert ex["stop_reason"] == "current_threshold"
        assert ex["cycle_ms"] == pytest.approx(8.0)
        assert ex["cycles"] > 100 and run.deadline_misses == ex["deadline_misses"]
        assert run.verdict is not None
        assert run.verdict["quasi_static_limit_n"] == pytest.approx(160.0)
        assert run.stop_time_s is not None and 2.0 < run.stop_time_s < 4.0
        with factory() as s:
            channels = {i.channel for i in repo.list_series(s, run.id)}
        assert {"robot.actual_current_0", "controller.current_meas_a", "sensor.raw"} <= channels
    slow, fast = (r.metrics["peak_force_n"] for r in runs)
    assert 30.0 < slow < fast < 120.0  # 90 mA/s of drift stops later: more force
    assert runs[0].conditions["cycle_s"] == pytest.approx(0.008)  # the robot's, not the plan's
    settings = get_settings(data_dir=tmp_path)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        page = client.get(f"/runs/{runs[0].id}")
        pdf = client.get(f"/api/v1/runs/{runs[0].id}/report.pdf")
    assert page.status_code == 200
    assert 'id="executor-stop">current_threshold' in page.text
    assert "8.0 ms × " in page.text and "Real-time scheduling" in page.text
    assert pdf.status_code == 200
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(pdf.content)).pages)
    assert "Real-time execution on the cell" in text
    assert "Executor stop current_threshold" in text
    assert f"Deadline misses {runs[0].deadline_misses}" in text


def test_a_fail_safe_stop_is_stored_with_its_reason_and_data_and_an_invalid_verdict(
    factory,
) -> None:
    system = make_job_system(MemoryHuey(immediate=True), factory)
    cid = _campaign(factory, system, {"model": "cb3", "faults": {"protective_stop": True}}, (0.0,))
    cj.queue_campaign(system, cid)
    (run,) = _runs(factory, cid)
    assert run.status == "interrupted"
    assert run.stop_reason == "protective_stop"
    assert "fail-safe stop: protective_stop" in run.error
    # issue #10: every run is valid or invalid; a fail-safe stop is invalid, never pass/fail
    assert run.verdict["label"] == "invalid" and run.metrics is not None
    ids = [r["id"] for r in run.verdict["validity"]["reasons"]]
    assert "stopped_otherwise" in ids
    assert run.stop_time_s == pytest.approx(0.0, abs=0.02)  # at the first cycle
    with factory() as s:
        assert repo.list_series(s, run.id)  # the data is kept


def test_operator_stop_while_running_keeps_the_data(factory) -> None:
    cell_open = threading.Event()

    @contextlib.contextmanager
    def open_cell(*args):
        with open_device_cell(*args) as pair:
            cell_open.set()
            yield pair

    # the press waits for the open cell, not a wall-clock guess: on a loaded machine starting
    # the fake controller's process takes longer than the approach's first second
    cell = DeviceExecutor(open_cell=open_cell)
    executors = {**default_executors(), "ur": cell, "fake-ur": cell}
    system = make_job_system(MemoryHuey(immediate=True), factory, executors=executors)
    cid = _campaign(factory, system, {"model": "cb3"}, (0.0,))
    (queued,) = _runs(factory, cid)

    def press_stop() -> None:
        cell_open.wait(60)
        time.sleep(1.0)  # into the approach
        cj.cancel_run(system, queued.id)

    presser = threading.Thread(target=press_stop)
    presser.start()
    cj.queue_campaign(system, cid)
    presser.join()
    (run,) = _runs(factory, cid)
    assert run.status == "cancelled"
    assert run.stop_reason == "operator_stop"
    assert 0.1 < run.stop_time_s < 2.0  # during the approach, before the contact at ≈ 2.5 s
    assert run.metrics["peak_force_n"] < 5.0  # stopped before touching the surrogate
    # issue #10: invalid (operator stop, no contact), never pass/fail
    assert run.verdict["label"] == "invalid"
    ids = [r["id"] for r in run.verdict["validity"]["reasons"]]
    assert "stopped_otherwise" in ids and "no_contact" in ids
    with factory() as s:
        assert repo.list_series(s, run.id)


def test_the_stop_poller_checks_every_period_and_sets_its_event_at_the_first_true() -> None:
    from app.jobs.device_executor import _stop_poller

    calls: list[float] = []

    def should_stop(run_id: int) -> bool:
        assert run_id == 7
        calls.append(time.monotonic())
        return len(calls) == 50

    started = time.monotonic()
    with _stop_poller(should_stop, 7, 0.002) as stop:
        assert stop.wait(10.0)
        time.sleep(0.02)
    assert len(calls) == 50  # stops polling once set
    assert calls[-1] - started >= 50 * 0.002 - 1e-3  # never faster than the period
    gaps = np.diff(calls)
    assert np.median(gaps) < 0.01  # polled every few ms, not every second


def test_a_failing_stop_check_stops_rather_than_going_on_blind() -> None:
    from app.jobs.device_executor import _stop_poller

    def broken(run_id: int) -> bool:
        raise RuntimeError("database is locked")

    with _stop_poller(broken, 7, 0.002) as stop:
        assert stop.wait(1.0)


def test_a_running_physical_run_offers_stop_the_robot(factory, tmp_path: Path) -> None:
    from app.storage.records import RunSpec as StoredRunSpec

    settings = get_settings(data_dir=tmp_path)
    with factory() as s:
        camp = repo.create_campaign(s, name="cell", body_region="forearm")
        phys, sim = repo.create_runs(
            s,
            camp.id,
            [StoredRunSpec(4.0, 0.0, False, physical=True), StoredRunSpec(4.0, 0.0, False)],
        )
        repo.start_run(s, phys.id, device_cell_id="robot-1")
        repo.start_run(s, sim.id)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        physical_page = client.get(f"/runs/{phys.id}").text
        sim_page = client.get(f"/runs/{sim.id}").text
    assert 'id="stop-run"' in physical_page and "STOP the robot" in physical_page
    assert 'id="stop-run"' not in sim_page and "Cancel run" in sim_page


@pytest.mark.parametrize(
    ("robot_backend", "robot_config", "sensor_backend", "field", "says"),
    [
        ("ur", REAL_UR, None, "sensor_device_id", "needs a hardware sensor"),
        ("ur", REAL_UR, "sim", "sensor_device_id", "got 'sim'"),
        ("fake-ur", {}, "fdc2214", "sensor_device_id", "reads its own fake FDC2214 bridge"),
        ("ur", {"hots": "x"}, "fdc2214", "robot_device_id", "unknown key(s) 'hots'"),
    ],
)
def test_a_campaign_on_an_unusable_cell_is_refused_naming_the_field(
    factory, robot_backend, robot_config, sensor_backend, field, says
) -> None:
    with factory() as s:
        robot = repo.create_device(
            s, kind="robot", name="r", backend=robot_backend, config=robot_config
        )
        sensor = None
        if sensor_backend is not None:
            config = {"port": "/dev/ttyACM0"} if sensor_backend == "fdc2214" else {}
            sensor = repo.create_device(
                s, kind="sensor", name="s", backend=sensor_backend, config=config
            )
        req = CampaignRequest(
            name="cell",
            preset="custom",
            speeds_deg_s=(4.0,),
            drifts_ma_s=(0.0,),
            repetitions=1,
            robot_device_id=robot.id,
            sensor_device_id=None if sensor is None else sensor.id,
        )
        with pytest.raises(cj.PlanError) as info:
            cj.create_campaign(s, req)
        assert info.value.field == field
        assert says in info.value.detail
        assert repo.list_campaigns(s).total == 0  # nothing half-written


def test_a_fake_ur_cell_accepts_the_twins_sensor_device(factory) -> None:
    with factory() as s:
        robot = repo.create_device(s, kind="robot", name="r", backend="fake-ur", config={})
        sensor = repo.create_device(s, kind="sensor", name="s", backend="sim", config={})
        req = CampaignRequest(
            name="cell",
            preset="custom",
            speeds_deg_s=(4.0,),
            drifts_ma_s=(0.0,),
            repetitions=1,
            robot_device_id=robot.id,
            sensor_device_id=sensor.id,
        )
        camp = cj.create_campaign(s, req)
        assert all(r.physical for r in repo.list_runs(s, campaign_id=camp.id).items)
