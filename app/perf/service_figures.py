"""Figures of the service around the core: the store, the API, the command line, the server,
the run page in a real browser, the campaign PDF and the front end's plotly bundle. Servers
listen on 127.0.0.1 only; every subprocess is bounded in time."""

from __future__ import annotations

import gzip
import os
import resource
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

#: Where Debian's chromium lives (the browser figures need it; never ``playwright install``).
CHROMIUM = Path("/usr/bin/chromium")
_ROOT = Path(__file__).resolve().parents[2]


def _env(data_dir: Path) -> dict[str, str]:
    env = {**os.environ, "DRIFTGUARD_DATA_DIR": str(data_dir)}
    for key in ("DRIFTGUARD_DATABASE_URL", "DRIFTGUARD_QUEUE_URL", "DRIFTGUARD_ADMIN_PASSWORD"):
        env.pop(key, None)
    return env


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from app.cli import main; main()", *args]


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def cli_startup(work: Path, repeats: int = 5) -> dict[str, Any]:
    """``driftguard --help`` wall time, median of ``repeats`` fresh processes."""
    work.mkdir(parents=True, exist_ok=True)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(_cli("--help"), env=_env(work), cwd=_ROOT, capture_output=True,
                       check=True, timeout=60)  # fmt: skip
        times.append(time.perf_counter() - t0)
    return {"cli_help_s": statistics.median(times), "cli_help_s.reference": {"max_s": max(times)}}


def import_recording(work: Path, duration_s: float = 10.0) -> dict[str, Any]:
    """CPU seconds of ``driftguard import`` of a ``duration_s`` recording (a fresh process on
    a fresh store: validation, scoring, storing every channel), without the simulation that
    made the bundle."""
    work.mkdir(parents=True, exist_ok=True)
    bundle = work / "run"
    subprocess.run(
        _cli("simulate", "--speed", "4", "--drift", "30", "--duration", f"{duration_s:g}",
             "--out", str(bundle)),
        env=_env(work), cwd=_ROOT, capture_output=True, check=True, timeout=300,
    )  # fmt: skip
    before = _children_cpu_s()
    t0 = time.perf_counter()
    done = subprocess.run(_cli("import", str(bundle)), env=_env(work / "store"), cwd=_ROOT,
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"driftguard import failed: {done.stderr[-500:]}")
    return {
        "import_10s_cpu_s": _children_cpu_s() - before,
        "import_10s_cpu_s.reference": {"wall_s": wall, "recording_s": duration_s},
    }


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def served(data_dir: Path, timeout_s: float = 120.0) -> Iterator[tuple[str, float]]:
    """``driftguard serve`` on 127.0.0.1 (an ephemeral port) over ``data_dir``: yields (base
    URL, seconds from the process start to the first answer of ``/api/v1/health``)."""
    import httpx

    data_dir.mkdir(parents=True, exist_ok=True)
    port = _free_port()
    log = (data_dir / "server.log").open("w")
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        _cli("serve", "--host", "127.0.0.1", "--port", str(port), "--workers", "1"),
        env=_env(data_dir), cwd=_ROOT, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"server exited with {proc.returncode}")
            try:
                if httpx.get(base + "/api/v1/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.perf_counter() - t0 > timeout_s:
                raise TimeoutError(f"server did not answer within {timeout_s:g} s")
            time.sleep(0.02)
        yield base, time.perf_counter() - t0
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def _store_with_run(data_dir: Path, n: int) -> tuple[int, str]:
    """A store holding one done run of ``n`` samples per channel and an admin API token."""
    from app.core.params import twin_device_calibration
    from app.jobs.recordings import calibration_to_conditions
    from app.services.accounts import create_token, create_user
    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import make_engine, make_session_factory, upgrade_database
    from app.storage.records import RunSpec

    settings = get_settings(data_dir=data_dir)
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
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
    try:
        with make_session_factory(engine)() as s:
            c = repo.create_campaign(s, name="perf", runs=[RunSpec(4.0, 0.0, False, 0, conditions)])
            run = repo.list_runs(s, campaign_id=c.id).items[0]
            repo.save_series(s, run.id, channels)
            repo.start_run(s, run.id)
            repo.finish_run(s, run.id, stop_time_s=5.0, stop_reason="perf")
            create_user(s, "perf", "admin", "perf harness passphrase")
            _, token = create_token(s, "perf", "admin")
    finally:
        engine.dispose()
    return run.id, token


def server_and_run_page(work: Path, n: int = 1_000_000, warm_loads: int = 3) -> dict[str, Any]:
    """Server start to first answer, then the run page of a 1 M-sample recording in headless
    chromium until its five charts are drawn (every chart ``data-loaded``): cold (a fresh
    browser profile, nothing cached) and warm (the same profile again, median)."""
    from playwright.sync_api import sync_playwright

    if not CHROMIUM.exists():
        raise RuntimeError(f"{CHROMIUM} is missing (apt-get install chromium)")
    data = work / "store"
    run_id, token = _store_with_run(data, n)
    out: dict[str, Any] = {}
    with served(data) as (base, start_s), sync_playwright() as p:
        out["server_first_answer_s"] = start_s
        browser = p.chromium.launch(
            executable_path=str(CHROMIUM),
            headless=True,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        try:
            ctx = browser.new_context(extra_http_headers={"Authorization": f"Bearer {token}"})
            page = ctx.new_page()
            ready = (
                "() => { const c = document.querySelectorAll('.chart[id^=chart-]');"
                " return c.length > 0 && [...c].every(e => e.getAttribute('data-loaded')); }"
            )
            times = []
            for _ in range(1 + warm_loads):
                t0 = time.perf_counter()
                page.goto(f"{base}/runs/{run_id}")
                page.wait_for_function(ready, timeout=60_000)
                times.append(time.perf_counter() - t0)
            charts = page.evaluate("document.querySelectorAll('.chart[id^=chart-]').length")
        finally:
            browser.close()
    out["run_page_cold_s"] = times[0]
    out["run_page_cold_s.reference"] = {"charts": int(charts), "samples_per_channel": n}
    out["run_page_warm_s"] = statistics.median(times[1:])
    return out


def series_endpoint(work: Path, n: int = 1_000_000, repeats: int = 15) -> dict[str, Any]:
    """``GET /api/v1/runs/{id}/series/{channel}?max_points=2000`` of a 1 M-sample channel
    (load, SHA-256 check, decode, MinMaxLTTB, JSON) in process, median of ``repeats``."""
    from fastapi.testclient import TestClient

    from app.settings import get_settings
    from app.web.app import create_app

    data = work / "store"
    run_id, token = _store_with_run(data, n)
    settings = get_settings(data_dir=data, allowed_hosts="testserver")
    app = create_app(settings, immediate_queue=True)
    times = []
    with TestClient(app) as client:
        client.headers["Authorization"] = f"Bearer {token}"
        for i in range(repeats):
            params: dict[str, Any] = {"max_points": 2000}
            if i % 3 == 2:  # zoomed ranges as well as the full view
                params |= {"t0_s": 1000.0 + i, "t1_s": 2000.0 + i}
            t0 = time.perf_counter()
            r = client.get(f"/api/v1/runs/{run_id}/series/sensor.raw", params=params)
            times.append(time.perf_counter() - t0)
            if r.status_code != 200:
                raise RuntimeError(f"series endpoint answered {r.status_code}: {r.text[:200]}")
    return {"series_1m_ms": 1e3 * statistics.median(times),
            "series_1m_ms.reference": {"max_ms": 1e3 * max(times)}}  # fmt: skip


def store_ingest(work: Path, n_runs: int = 5, duration_s: float = 20.0) -> dict[str, Any]:
    """Storing realistic runs (8 channels of a 20 s run, 3-significant-digit sensor data) in
    SQLite through the repository: samples/s and stored bytes per sample."""
    from app.storage import repository as repo
    from app.storage.db import make_engine, make_session_factory, upgrade_database
    from app.storage.records import RunSpec

    work.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{work / 'ingest.sqlite3'}"
    upgrade_database(url)
    engine = make_engine(url)
    rng = np.random.default_rng(0)
    n = int(duration_s * 125)
    t = np.arange(n) / 125.0
    st = np.arange(int(duration_s * 250)) / 250.0
    try:
        with make_session_factory(engine)() as s:
            c = repo.create_campaign(s, name="ingest", runs=[RunSpec(4.0, 5.0, True)] * n_runs)
            runs = repo.list_runs(s, campaign_id=c.id).items
            total, wall = 0, 0.0
            for run in runs:
                cur = np.round(1.2 + rng.normal(0, 0.03, n), 3)
                channels = {
                    "robot.actual_q_0": (t, 0.07 * t, "rad"),
                    "robot.actual_qd_0": (t, np.full(n, 0.07), "rad/s"),
                    "robot.actual_current_0": (t, cur, "A"),
                    "controller.current_meas_a": (t, cur + 5e-3 * t, "A"),
                    "controller.current_filtered_a": (t, cur, "A"),
                    "controller.v_pred_deg_s": (t, np.round(rng.normal(4, 0.1, n), 3), "deg/s"),
                    "controller.v_cmd_deg_s": (t, np.full(n, 4.0), "deg/s"),
                    "sensor.raw": (st, (4e7 + rng.normal(0, 500, st.size)).astype(np.int64),
                                   "counts"),
                }  # fmt: skip
                t0 = time.perf_counter()
                repo.save_series(s, run.id, channels)
                wall += time.perf_counter() - t0
                total += sum(v[1].size for v in channels.values())
            stored = sum(i.stored_bytes for r in runs for i in repo.list_series(s, r.id))
    finally:
        engine.dispose()
    return {
        "store_ingest_samples_per_s": total / wall,
        "store_bytes_per_sample": stored / total,
        "store_bytes_per_sample.reference": {"raw_float64_bytes": 8, "samples": total},
    }


def paper_campaign_queue(work: Path) -> dict[str, Any]:
    """The paper-replication campaign (12 calibration runs → net → gains → 24 evaluation
    runs) through the queue: SqliteHuey, a consumer with 2 worker processes; seconds from
    queueing to done and to the model's stored cross-validation."""
    from app.jobs import campaigns as cj
    from app.jobs.campaigns import CampaignRequest
    from app.jobs.queue import make_consumer, make_huey
    from app.jobs.system import make_job_system
    from app.settings import get_settings
    from app.storage import repository as repo
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    settings = get_settings(data_dir=work)
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    huey = make_huey(settings)
    system = make_job_system(huey, factory)
    with factory() as s:
        cid = cj.create_campaign(s, CampaignRequest(name="paper replication (perf)")).id
    engine.dispose()  # worker processes open their own connections
    consumer = make_consumer(huey, workers=2, worker_type="process", embedded=True)
    consumer.start()
    done_s = cv_s = None
    try:
        t0 = time.perf_counter()
        cj.queue_campaign(system, cid)
        while time.perf_counter() - t0 < 400 and (done_s is None or cv_s is None):
            with factory() as s:
                c = repo.get_campaign(s, cid)
                if c.status in ("done", "failed", "cancelled") and done_s is None:
                    done_s = time.perf_counter() - t0
                    if c.status != "done":
                        raise RuntimeError(f"the campaign ended {c.status!r}")
                if c.model_id is not None and repo.get_velocity_model(s, c.model_id).cv_r2:
                    cv_s = cv_s or time.perf_counter() - t0
            time.sleep(0.1)
    finally:
        consumer.stop(graceful=True)
        engine.dispose()
    if done_s is None:
        raise TimeoutError("the paper campaign was not done within 400 s")
    return {
        "paper_campaign_queue_s": done_s,
        "paper_campaign_queue_s.reference": {"cv_stored_s": cv_s, "workers": 2},
    }


def campaign_pdf(work: Path) -> dict[str, Any]:
    """The campaign PDF (every section, its vector figures) of a done 24-run campaign, drawn
    in process from the store: seconds, median of 3 (the first draw included in the max)."""
    from huey import MemoryHuey

    from app.jobs import campaigns as cj
    from app.jobs.campaigns import CampaignRequest
    from app.jobs.system import make_job_system
    from app.reports import campaign_report_pdf
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    settings = get_settings(data_dir=work)
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    system = make_job_system(MemoryHuey(immediate=True), factory, headline_mc_runs=0)
    req = CampaignRequest(name="pdf", preset="custom", speeds_deg_s=(4.0,),
                          drifts_ma_s=(0.0, 30.0, 60.0, 90.0), compensation=(False,),
                          repetitions=6, hold_s=3.0)  # fmt: skip
    try:
        with factory() as s:
            cid = cj.create_campaign(s, req).id
        cj.queue_campaign(system, cid)
        times, size = [], 0
        for _ in range(3):
            with factory() as s:
                t0 = time.perf_counter()
                _, pdf = campaign_report_pdf(s, cid)
                times.append(time.perf_counter() - t0)
                size = len(pdf)
    finally:
        engine.dispose()
    return {
        "campaign_pdf_s": statistics.median(times),
        "campaign_pdf_s.reference": {"runs": 24, "bytes": size, "first_s": times[0]},
    }


def plotly_bundle(work: Path) -> dict[str, Any]:
    """The plotly.js the pages load: bytes on the wire (brotli) and uncompressed, against the
    full bundle of the installed plotly package."""
    from importlib.resources import files

    from app.web.routes.assets import _plotly

    basic = _plotly("basic")
    full = (files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    return {
        "plotly_wire_kb": len(basic.br) / 1024,
        "plotly_wire_kb.reference": {
            "uncompressed_kb": len(basic.plain) / 1024,
            "gzip_kb": len(basic.gzip) / 1024,
            "full_bundle_gzip_kb": len(gzip.compress(full, 6)) / 1024,
        },
    }


__all__ = [
    "campaign_pdf",
    "cli_startup",
    "import_recording",
    "paper_campaign_queue",
    "plotly_bundle",
    "series_endpoint",
    "server_and_run_page",
    "store_ingest",
]
