"""A sweep through a Redis queue: two `driftguard worker` processes share its chunks, the last
one merges them in the store, and the result is the in-process sweep bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from app.analysis.sweep import SweepSpec, run_sweep
from app.cli import app as cli_app
from app.jobs import sweeps
from app.jobs.queue import make_huey
from app.jobs.system import make_job_system
from app.settings import get_settings
from app.storage import sweeps as store
from app.storage.db import make_engine, make_session_factory, upgrade_database

ROOT = Path(__file__).resolve().parents[1]
SPEC = SweepSpec(drift_ma_s=(0.0, 90.0, 180.0), runs_per_point=400, seed=77)
CHUNK = 300  # 8 chunks of 2,400 runs


def _start_worker(env: dict, log: Path) -> subprocess.Popen:
    f = log.open("w")
    return subprocess.Popen(
        [sys.executable, "-m", "app.cli", "worker", "--workers", "1", "--worker-type", "thread"],
        cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT,
    )  # fmt: skip


def _wait_started(logs: list[Path], procs: list[subprocess.Popen], timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all("consumer started" in p.read_text().lower() for p in logs):
            return
        for proc, p in zip(procs, logs, strict=True):
            if proc.poll() is not None:
                pytest.fail(f"worker exited early:\n{p.read_text()[-2000:]}")
        time.sleep(0.2)
    pytest.fail("workers did not start: " + " | ".join(p.read_text()[-500:] for p in logs))


@pytest.fixture
def queue_env(redis_server_url: str, tmp_path: Path):
    env = {
        **os.environ,
        "DRIFTGUARD_DATA_DIR": str(tmp_path / "data"),
        "DRIFTGUARD_QUEUE_URL": redis_server_url,
    }
    settings = get_settings(data_dir=tmp_path / "data", queue_url=redis_server_url)
    upgrade_database(settings.database_url)
    huey = make_huey(settings)
    huey.flush()
    logs = [tmp_path / f"worker{i}.log" for i in range(2)]
    procs = [_start_worker(env, p) for p in logs]
    try:
        _wait_started(logs, procs)
        yield settings, env
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_two_workers_share_the_sweep_and_it_equals_the_in_process_one(queue_env) -> None:
    settings, _ = queue_env
    engine = make_engine(settings.database_url)
    try:
        system = make_job_system(make_huey(settings), make_session_factory(engine))
        sweep_id = sweeps.submit(system, SPEC, chunk_runs=CHUNK)
        info = sweeps.wait(system.session_factory, sweep_id, timeout_s=300)
        assert info["status"] == "done", info["error"]
        assert info["chunks"] == {"queued": 0, "done": 8, "failed": 0}
        assert len(info["workers"]) == 2, info["workers"]  # both workers took chunks
        queued = sweeps.per_run(system.session_factory, sweep_id)
    finally:
        engine.dispose()
    summary, local = run_sweep(SPEC, chunk_runs=5_000)
    for key in ("peak_force_n", "stop_time_s"):
        assert np.array_equal(queued[key], local[key], equal_nan=True), key
    assert info["summary"] == json.loads(json.dumps(summary))


def test_the_command_goes_through_the_queue_when_one_is_set(queue_env, tmp_path, monkeypatch):
    _settings, env = queue_env
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", env["DRIFTGUARD_DATA_DIR"])
    monkeypatch.setenv("DRIFTGUARD_QUEUE_URL", env["DRIFTGUARD_QUEUE_URL"])
    args = ["--runs-per-point", "150", "--drift", "0,200", "--seed", "5", "--chunk-runs", "100"]
    r = CliRunner().invoke(cli_app, ["sweep", "--out", str(tmp_path / "q"), *args])
    assert r.exit_code == 0, r.output
    assert "queued in chunks of 100" in r.output
    r2 = CliRunner().invoke(cli_app, ["sweep", "--out", str(tmp_path / "l"), "--in-process", *args])
    assert r2.exit_code == 0, r2.output
    q = json.loads((tmp_path / "q" / "sweep.json").read_text())
    loc = json.loads((tmp_path / "l" / "sweep.json").read_text())
    assert q["workers"] == "queue" and isinstance(q["sweep_id"], int)
    for k in ("wall_s", "workers", "sweep_id"):
        q.pop(k, None)
        loc.pop(k, None)
    assert q == loc


def test_a_failing_chunk_fails_the_sweep_with_the_reason(factory) -> None:
    with factory() as s:
        sid, starts = store.create_sweep(s, SPEC.to_dict(), SPEC.n_runs, 1000)
        assert starts == [0, 1000, 2000]
        with pytest.raises(ValueError, match="has 3 runs, expected 1000"):
            store.put_chunk(s, sid, 0, np.zeros(3), np.zeros(3))
        store.fail_sweep(s, sid, "chunk at run 1000: boom", 1000)
        info = store.get_sweep(s, sid)
    assert info["status"] == "failed" and "boom" in info["error"]
    assert info["chunks"] == {"queued": 2, "done": 0, "failed": 1}


def test_a_sweep_over_rest_is_queued_merged_and_read_back(web_client) -> None:
    from tests.auth_helpers import sign_in

    sign_in(web_client)
    body = {"drift_ma_s": [0, 200], "compensation": ["none"], "runs_per_point": 40, "seed": 9}
    r = web_client.post("/api/v1/sweeps", json=body)
    assert r.status_code == 202, r.text
    url = r.headers["Location"]
    got = web_client.get(url).json()  # the test app's queue runs tasks at once
    assert got["status"] == "done" and got["chunks"]["done"] == 1
    spec = SweepSpec(drift_ma_s=(0.0, 200.0), compensation=("none",), runs_per_point=40, seed=9)
    summary, _ = run_sweep(spec)
    assert got["points"] == json.loads(json.dumps(summary["points"]))
    assert got["limit_n"] == 160.0
    listed = web_client.get("/api/v1/sweeps").json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == got["id"]
    bad = web_client.post("/api/v1/sweeps", json={**body, "region": "elbow"})
    assert bad.status_code == 422 and "region" in bad.json()["detail"]
    big = web_client.post("/api/v1/sweeps", json={**body, "runs_per_point": 100_000,
                                                  "drift_ma_s": list(range(20))})  # fmt: skip
    assert big.status_code == 422 and "at most 1,000,000" in big.json()["detail"]
    extra = web_client.post("/api/v1/sweeps", json={**body, "runs": 5})
    assert extra.status_code == 422
    assert web_client.get("/api/v1/sweeps/999").status_code == 404


def test_the_sweep_pages_queue_one_and_show_its_curve(web_client) -> None:
    from tests.auth_helpers import sign_in

    sign_in(web_client)
    page = web_client.get("/sweeps")
    assert page.status_code == 200 and "No sweep yet" in page.text
    form = {"drift_ma_s": "0, 200", "speeds_deg_s": "4", "runs_per_point": "30",
            "compensation": ["none", "drift-observer"], "seed": "4"}  # fmt: skip
    r = web_client.post("/sweeps", data=form, follow_redirects=False)
    assert r.status_code == 303, r.text
    detail = web_client.get(r.headers["location"])
    assert detail.status_code == 200
    assert 'id="chart-sweep"' in detail.text and '"fn": "sweep"' in detail.text
    assert detail.text.count("<tr><td>") == 4  # 2 drift rates × 2 modes
    assert "Largest drift rate with P(exceed) ≤ 1 %" in detail.text
    assert "<strong>without compensation</strong>:" in detail.text
    bad = web_client.post("/sweeps", data={**form, "speeds_deg_s": "4, 90"})
    assert bad.status_code == 422 and "field-error" in bad.text
    bad = web_client.post("/sweeps", data={**form, "runs_per_point": "x"})
    assert bad.status_code == 422 and "numbers only" in bad.text
    listed = web_client.get("/sweeps")
    assert f'href="/sweeps/{r.headers["location"].rsplit("/", 1)[1]}"' in listed.text
    assert web_client.get("/sweeps/4242").status_code == 404
