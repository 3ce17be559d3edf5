"""The console script: every command answers --help and names its options."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from app.cli import app


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ([], ["replicate", "fake-ur", "simulate", "export", "import", "serve", "worker"]),
        (["mismatch"], ["CASE", "--json", "--html"]),
        (["bench", "mismatch"], ["--cases", "--seed", "--out"]),
        (["replicate"], ["--out", "--seed"]),
        (["fake-ur"], ["--host", "--rtde-port", "--script-port", "--model"]),
        (["simulate"], ["--speed", "--drift", "--out"]),
        (["export"], ["RUN_ID"]),
        (["import"], ["PATH"]),
        (["devices", "check"], ["--sensor", "--move-deg-s", "--json"]),
    ],
)
def test_help(args, expected):
    result = CliRunner().invoke(app, [*args, "--help"])
    assert result.exit_code == 0, result.output
    for word in expected:
        assert word in result.output


def test_replicate_requires_out():
    result = CliRunner().invoke(app, ["replicate"])
    assert result.exit_code != 0
    assert "--out" in result.output


def test_simulate_import_export_round_trip_bit_exact(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("DRIFTGUARD_DATABASE_URL", raising=False)
    runner = CliRunner()
    sim = tmp_path / "sim"
    r = runner.invoke(app, ["simulate", "--speed", "4", "--drift", "30", "--out", str(sim)])
    assert r.exit_code == 0, r.output
    meta = json.loads((sim / "run.json").read_text())
    assert meta["format"] == "driftguard-run/1"
    assert meta["speed_deg_s"] == 4.0 and meta["drift_ma_s"] == 30.0
    assert meta["stop_time_s"] is not None

    r = runner.invoke(app, ["import", str(sim)])
    assert r.exit_code == 0, r.output
    run_id = int(r.output.strip().split("runs ")[-1])

    out = tmp_path / "export"
    r = runner.invoke(app, ["export", str(run_id), str(out)])
    assert r.exit_code == 0, r.output
    for name in ("run.json", "robot.csv", "sensor.csv", "controller.csv"):
        assert (out / name).read_bytes() == (sim / name).read_bytes(), name


def test_import_rejects_a_bad_bundle_and_stores_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("DRIFTGUARD_DATABASE_URL", raising=False)
    runner = CliRunner()
    sim = tmp_path / "sim"
    assert runner.invoke(app, ["simulate", "--out", str(sim)]).exit_code == 0
    lines = (sim / "robot.csv").read_text().splitlines()
    cells = lines[5].split(" ")
    cells[7] = "abc"  # actual_qd_0
    lines[5] = " ".join(cells)
    (sim / "robot.csv").write_text("\n".join(lines) + "\n")
    r = runner.invoke(app, ["import", str(sim)])
    assert r.exit_code == 2
    assert "robot.csv line 6" in r.output and "actual_qd_0" in r.output
    r = runner.invoke(app, ["export", "1", str(tmp_path / "x")])
    assert r.exit_code != 0 and "not found" in r.output


def test_devices_check_a_stored_fake_cell_and_refuse_the_twin(tmp_path, monkeypatch):
    """``driftguard devices check ID``: the device check on a stored fake-ur cell passes (with a
    slow joint-1 motion), exit 0 and one line per check; the twin (no driver) is refused with
    exit 2 naming why; an unknown id is exit 2 too."""
    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("DRIFTGUARD_DATABASE_URL", raising=False)
    url = get_settings().database_url
    upgrade_database(url)
    engine = make_engine(url)
    with make_session_factory(engine)() as session:
        fake = repo.create_device(session, kind="robot", name="cell", backend="fake-ur")
        twin = repo.create_device(session, kind="robot", name="twin", backend="sim")
    engine.dispose()
    runner = CliRunner()
    r = runner.invoke(app, ["devices", "check", str(fake.id), "--move-deg-s", "4", "--json"])
    assert r.exit_code == 0, r.output
    report = json.loads(r.output)
    assert report["ok"] and report["n_joints"] == 6
    assert [c["name"] for c in report["checks"]][-1] == "motion"
    text = runner.invoke(app, ["devices", "check", str(fake.id)])
    assert text.exit_code == 0 and "PASS  sensor_stream" in text.output, text.output
    # a cell whose lock a worker holds (a run on it) is not touched
    from app.jobs.queue import make_huey

    lock = make_huey(get_settings()).lock_task(f"cell:robot-{fake.id}")
    lock.acquire()
    try:
        busy = runner.invoke(app, ["devices", "check", str(fake.id)])
    finally:
        lock.release()
    assert busy.exit_code == 2 and "cell busy" in busy.output, busy.output
    r = runner.invoke(app, ["devices", "check", str(twin.id)])
    assert r.exit_code == 2 and "does not run through the executor" in r.output
    r = runner.invoke(app, ["devices", "check", "999"])
    assert r.exit_code == 2 and "999" in r.output
