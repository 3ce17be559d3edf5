"""Web-service benchmarks (run by hand): writes benchmarks/results/web.json.

(a) The whole paper-replication campaign (12 calibration runs → velocity net → gain tuning →
    24 evaluation runs) through the queue — SqliteHuey on its own file, a huey consumer with 2
    worker processes, the simulated devices — wall time from ``queue`` to ``done`` (target
    ≤ 30 s). The model's cross-validation runs as a separate task; its completion time is
    reported too.
(b) A 1 M-sample recording's series data load with downsampling through the API
    (``GET /api/v1/runs/{id}/series/{channel}?max_points=2000``: load, SHA-256 check, decode,
    MinMaxLTTB, JSON), median of repeated requests (target ≤ 300 ms).

    .venv/bin/python benchmarks/bench_web.py
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "web.json"


def _sign_in(client) -> None:
    """An admin token for the benchmark's client (every route but health needs one)."""
    from app.services.accounts import create_token, create_user

    with client.app.state.runtime.session_factory() as s:
        create_user(s, f"bench-{id(client)}", "admin", "benchmark passphrase")
        _, token = create_token(s, f"bench-{id(client)}", "admin")
    client.headers["Authorization"] = f"Bearer {token}"


def bench_campaign(tmp: Path) -> dict:
    from app.jobs import campaigns as cj
    from app.jobs.campaigns import CampaignRequest
    from app.jobs.queue import make_consumer, make_huey
    from app.jobs.system import make_job_system
    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    settings = get_settings(data_dir=tmp / "a")
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    huey = make_huey(settings)
    system = make_job_system(huey, factory)
    with factory() as s:
        cid = cj.create_campaign(s, CampaignRequest(name="paper replication (bench)")).id
    engine.dispose()  # worker processes open their own connections
    consumer = make_consumer(huey, workers=2, worker_type="process", embedded=True)
    consumer.start()
    try:
        t0 = time.perf_counter()
        cj.queue_campaign(system, cid)
        done_s = cv_s = None
        stages: dict[str, float] = {}
        while time.perf_counter() - t0 < 600:
            with factory() as s:
                c = repo.get_campaign(s, cid)
                stages.setdefault(c.status, round(time.perf_counter() - t0, 2))
                if c.status in ("done", "failed", "cancelled") and done_s is None:
                    done_s = time.perf_counter() - t0
                if c.model_id is not None and repo.get_velocity_model(s, c.model_id).cv_r2:
                    cv_s = cv_s or time.perf_counter() - t0
            if done_s is not None and cv_s is not None:
                break
            time.sleep(0.1)
        with factory() as s:
            prog = cj.progress(s, cid)
            model = repo.get_velocity_model(s, repo.get_campaign(s, cid).model_id)
    finally:
        consumer.stop(graceful=True)
        engine.dispose()
    return {
        "campaign_wall_s": done_s,
        "campaign_status": prog["status"],
        "runs_done": prog["counts"]["done"],
        "stage_entered_at_s": stages,
        "cv_scores_stored_at_s": cv_s,
        "cv_r2": model.cv_r2,
        "cv_mse_deg2": model.cv_mse_deg2,
        "target_s": 30.0,
        "queue": "SqliteHuey, consumer 2 worker processes",
    }


def bench_series(tmp: Path, n: int = 1_000_000, repeats: int = 15) -> dict:
    from fastapi.testclient import TestClient

    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import upgrade_database
    from app.storage.records import RunSpec
    from app.web.app import create_app

    settings = get_settings(data_dir=tmp / "b", allowed_hosts="testserver")
    upgrade_database(settings.database_url)
    app = create_app(settings, immediate_queue=True)
    rng = np.random.default_rng(0)
    t = np.arange(n) / 250.0
    force = 40.0 * (1 - np.exp(-t / 100.0)) + rng.normal(0, 0.3, n)
    with app.state.runtime.session_factory() as s:
        c = repo.create_campaign(s, name="1M", runs=[RunSpec(4.0, 0.0, False)])
        run = repo.list_runs(s, campaign_id=c.id).items[0]
        repo.save_series(s, run.id, {"sensor.force_n": (t, force, "N")})
    times = []
    with TestClient(app) as client:
        _sign_in(client)
        for i in range(repeats):
            params = {"max_points": 2000}
            if i % 3 == 2:  # zoomed x-ranges as well as the full view
                params |= {"t0_s": 1000.0 + i, "t1_s": 2000.0 + i}
            t0 = time.perf_counter()
            r = client.get(f"/api/v1/runs/{run.id}/series/sensor.force_n", params=params)
            times.append(time.perf_counter() - t0)
            assert r.status_code == 200 and r.json()["n_points"] <= 2000
    return {
        "n_samples": n,
        "max_points": 2000,
        "median_ms": 1e3 * statistics.median(times),
        "max_ms": 1e3 * max(times),
        "target_ms": 300.0,
    }


def bench_run_page(tmp: Path, n: int = 1_000_000, repeats: int = 5) -> dict:
    """(c) The run page of a 1 M-sample-per-channel recording: the HTML (``GET /runs/{id}``)
    and the data its five charts fetch (10 series requests at ``max_points=2000``, sequential
    here; a browser issues them in parallel), median of repeated loads (target ≤ 300 ms)."""
    from fastapi.testclient import TestClient

    from app.core.params import twin_device_calibration
    from app.jobs.recordings import calibration_to_conditions
    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import upgrade_database
    from app.storage.records import RunSpec
    from app.web.app import create_app

    settings = get_settings(data_dir=tmp / "c", allowed_hosts="testserver")
    upgrade_database(settings.database_url)
    app = create_app(settings, immediate_queue=True)
    rng = np.random.default_rng(1)
    t = np.arange(n) / 100.0
    st = np.arange(n) / 250.0
    q = np.minimum(t, 5.0) * 0.07
    cur = 1.2 + rng.normal(0, 0.03, n)
    channels = {
        "robot.actual_q_0": (t, q, "rad"),
        "robot.actual_qd_0": (t, np.gradient(q, t), "rad/s"),
        "robot.actual_current_0": (t, cur, "A"),
        "controller.current_meas_a": (t, cur - 1e-5 * t, "A"),
        "controller.current_filtered_a": (t, cur, "A"),
        "controller.v_pred_deg_s": (t, np.full(n, np.nan), "deg/s"),
        "controller.v_cmd_deg_s": (t, np.full(n, 4.0), "deg/s"),
        "sensor.raw": (st, (4e7 + rng.normal(0, 500, n)).astype(np.int64), "counts"),
    }
    conditions = {"calibration": calibration_to_conditions(twin_device_calibration())}
    with app.state.runtime.session_factory() as s:
        c = repo.create_campaign(s, name="1M page", runs=[RunSpec(4.0, 0.0, False, 0, conditions)])
        run = repo.list_runs(s, campaign_id=c.id).items[0]
        repo.save_series(s, run.id, channels)
        repo.start_run(s, run.id)
        repo.finish_run(s, run.id, stop_time_s=5.0, stop_reason="bench")
    fetched = [*channels, "derived.force_n", "derived.deformation_mm"]
    html_times, total_times = [], []
    with TestClient(app) as client:
        _sign_in(client)
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = client.get(f"/runs/{run.id}")
            html_times.append(time.perf_counter() - t0)
            assert r.status_code == 200 and "chart-current" in r.text
            for ch in fetched:
                r = client.get(f"/api/v1/runs/{run.id}/series/{ch}", params={"max_points": 2000})
                assert r.status_code == 200, r.text
            total_times.append(time.perf_counter() - t0)
    return {
        "n_samples_per_channel": n,
        "series_requests": len(fetched),
        "html_median_ms": 1e3 * statistics.median(html_times),
        "page_and_data_sequential_median_ms": 1e3 * statistics.median(total_times),
        "target_ms": 300.0,
    }


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = {
            "series_1m": bench_series(Path(tmp)),
            "run_page_1m": bench_run_page(Path(tmp)),
            "paper_replication": bench_campaign(Path(tmp)),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "machine": platform.machine(),
            "threads_at_end": threading.active_count(),
        }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
