"""Load on the REST API while a campaign runs: ``python benchmarks/load_api.py [--clients 50]
[--seconds 60] [--warmup 5] [--web-processes 1] [--out FILE]``.

Starts ``driftguard serve --web-processes N`` (N = 1: one process, uvicorn and the embedded
queue worker; N > 1: N uvicorn processes and the queue worker in their supervisor) on a free
loopback port with a fresh store, an engineer token made beforehand, and one finished campaign
to read; queues a second campaign so that runs execute during the load; then ``--clients``
concurrent clients (httpx, one connection each) loop for ``--warmup`` + ``--seconds`` (only
requests started after the warm-up are counted) over the campaign list,
a campaign's progress, a run, a run's series list and a downsampled series. Writes
``benchmarks/results/load_api.json``: requests, errors (transport or status ≥ 500), requests
per second, p50/p99 per endpoint, and the machine it ran on.
"""

from __future__ import annotations

import argparse
import asyncio
import csv as csv_mod
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


async def _client(
    base: str, headers: dict, urls: list[tuple[str, str]], start: float, until: float, out
):
    async with httpx.AsyncClient(base_url=base, headers=headers, timeout=30) as c:
        i = 0
        while time.monotonic() < until:
            name, url = urls[i % len(urls)]
            i += 1
            t0 = time.perf_counter()
            measured = time.monotonic() >= start
            try:
                r = await c.get(url)
                ok = r.status_code < 500
            except httpx.HTTPError:
                ok = False
            if measured:
                out.append((name, time.perf_counter() - t0, ok))


def _run_httpx(args, base: str, headers: dict, urls) -> dict:
    """The clients as asyncio tasks of this process (httpx): simple, but at ≈ 1 ms of CPU a
    request the generator itself takes a core near 300 requests/s and its own queueing enters
    the latencies."""
    samples: list[tuple[str, float, bool]] = []
    t0 = time.monotonic() + args.warmup
    until = t0 + args.seconds

    async def run_all():
        await asyncio.gather(
            *(_client(base, headers, urls, t0, until, samples) for _ in range(args.clients))
        )

    asyncio.run(run_all())
    elapsed = time.monotonic() - t0
    by: dict[str, list[float]] = {}
    for name, dt, _ in samples:
        by.setdefault(name, []).append(dt)
    return {
        "seconds": elapsed,
        "requests": len(samples),
        "errors": sum(not ok for _, _, ok in samples),
        "requests_per_s": len(samples) / elapsed,
        "p50_ms": 1e3 * statistics.median(dt for _, dt, _ in samples),
        "p99_ms": 1e3 * _pct([dt for _, dt, _ in samples], 0.99),
        "by_endpoint": {
            k: {"n": len(v), "p50_ms": 1e3 * statistics.median(v), "p99_ms": 1e3 * _pct(v, 0.99)}
            for k, v in by.items()
        },
    }


def _run_locust(args, base: str, token: str, cid: int, rid: int, data: Path) -> dict:
    """The clients as locust ``FastHttpUser`` users (``benchmarks/locustfile.py``) in one
    headless locust process: all spawned within a second, the statistics reset ``--warmup`` s
    after that, then ``--seconds`` counted; percentiles from locust's ``_stats.csv`` (its
    response-time histogram: 2 significant digits). Returns the figures."""
    env = {
        **os.environ,
        "DG_LOAD_TOKEN": token,
        "DG_LOAD_CAMPAIGN": str(cid),
        "DG_LOAD_RUN": str(rid),
        "DG_LOAD_WARMUP": str(args.warmup),
    }
    prefix = data / "locust"
    cmd = [
        *(sys.executable, "-m", "locust", "-f", str(ROOT / "benchmarks" / "locustfile.py")),
        *("--headless", "--host", base, "-u", str(args.clients), "-r", str(args.clients)),
        *("-t", f"{args.warmup + args.seconds + 1:g}s", "--only-summary"),
        *("--loglevel", "ERROR", "--csv", str(prefix)),
    ]
    subprocess.run(cmd, env=env, check=False, cwd=ROOT, stdout=subprocess.DEVNULL)
    with open(f"{prefix}_stats.csv", newline="") as fh:
        rows = {r["Name"]: r for r in csv_mod.DictReader(fh)}
    agg = rows.pop("Aggregated")
    return {
        "seconds": args.seconds,
        "requests": int(agg["Request Count"]),
        "errors": int(agg["Failure Count"]),
        "requests_per_s": float(agg["Requests/s"]),
        "p50_ms": float(agg["50%"]),
        "p99_ms": float(agg["99%"]),
        "by_endpoint": {
            k: {"n": int(r["Request Count"]), "p50_ms": float(r["50%"]), "p99_ms": float(r["99%"])}
            for k, r in rows.items()
        },
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument(
        "--warmup",
        type=float,
        default=5.0,
        help="seconds the clients run before requests are counted (their connections are "
        "opened then; all 50 clients' first requests otherwise land at once)",
    )
    ap.add_argument(
        "--client",
        choices=("locust", "httpx"),
        default="locust",
        help="load generator: locust FastHttpUser (pip install -e '.[bench]') or httpx tasks",
    )
    ap.add_argument(
        "--web-processes", type=int, default=1, help="driftguard serve --web-processes N"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "load_api.json")
    args = ap.parse_args()
    from tests.auth_helpers import sqlite_url_of, token_for_store

    data = Path(tempfile.mkdtemp(prefix="dg-load-"))
    token = token_for_store(sqlite_url_of(data), "engineer", "load")
    headers = {"Authorization": f"Bearer {token}"}
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "DRIFTGUARD_DATA_DIR": str(data), "DRIFTGUARD_HEADLINE_MC_RUNS": "0"}
    env.pop("DRIFTGUARD_DATABASE_URL", None)
    env.pop("DRIFTGUARD_QUEUE_URL", None)
    log = (data / "server.log").open("w")
    proc = subprocess.Popen(
        [
            *(sys.executable, "-c", "from app.cli import main; main()", "serve"),
            *("--port", str(port), "--web-processes", str(args.web_processes)),
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        cwd=ROOT,
    )
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                if httpx.get(base + "/api/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline or proc.poll() is not None:
                raise SystemExit("server did not start")
            time.sleep(0.3)
        body = {
            "name": "read me",
            "preset": "custom",
            "speeds_deg_s": [4.0],
            "drifts_ma_s": [0.0, 60.0],
            "repetitions": 1,
            "hold_s": 2.0,
        }
        cid = httpx.post(base + "/api/v1/campaigns", json=body, headers=headers).json()["id"]
        while (
            httpx.get(f"{base}/api/v1/campaigns/{cid}", headers=headers).json()["status"] != "done"
        ):
            time.sleep(0.5)
        runs = httpx.get(f"{base}/api/v1/campaigns/{cid}/runs", headers=headers).json()["items"]
        rid = runs[0]["id"]
        busy = {**body, "name": "runs during the load", "repetitions": 6, "drifts_ma_s": [0, 30]}
        httpx.post(base + "/api/v1/campaigns", json=busy, headers=headers)
        urls = [
            ("campaigns", "/api/v1/campaigns"),
            ("progress", f"/api/v1/campaigns/{cid}/progress"),
            ("run", f"/api/v1/runs/{rid}"),
            ("series list", f"/api/v1/runs/{rid}/series"),
            ("series", f"/api/v1/runs/{rid}/series/controller.current_meas_a?max_points=500"),
        ]
        if args.client == "locust":
            result = _run_locust(args, base, token, cid, rid, data)
        else:
            result = _run_httpx(args, base, headers, urls)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()
    result = {
        "command": f"python benchmarks/load_api.py --clients {args.clients} --seconds "
        f"{args.seconds:g} --warmup {args.warmup:g} --web-processes {args.web_processes} "
        f"--client {args.client}",
        "client": args.client,
        "warmup_s": args.warmup,
        "web_processes": args.web_processes,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "clients": args.clients,
        **result,
    }
    out = args.out
    out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
