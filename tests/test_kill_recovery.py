"""kill -9 of ``driftguard serve`` at random moments while campaigns run (issue #12 item 4).

The service runs in a subprocess on 127.0.0.1 with a temporary SQLite store and its embedded
worker (the twin as the robot). Campaigns are created and queued over the REST API; the server
is then killed with SIGKILL at a random moment, restarted, and killed again, ``KILLS`` times
(``DRIFTGUARD_KILL_TEST_KILLS`` overrides the count; the bounded CI figure is 20). After the
last restart it must finish every campaign on its own within a bounded time. Checked:

- the database passes ``PRAGMA integrity_check`` and ``foreign_key_check``;
- no run stays ``queued`` or ``running``, no campaign stays in an active stage with nothing
  running — every campaign ends ``done`` or ``failed``;
- every ``done`` run kept its recording: the channels it was stored with, each with its
  samples (what was committed is never lost);
"""

from __future__ import annotations

import os
import random
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.auth_helpers import sqlite_url_of, token_for_store

KILLS = int(os.environ.get("DRIFTGUARD_KILL_TEST_KILLS", "20"))
#: Seconds to wait for the server to answer after a (re)start.
START_TIMEOUT_S = 90.0
#: Seconds the last server gets to finish every campaign.
FINISH_TIMEOUT_S = 240.0

pytestmark = pytest.mark.timeout(60 + KILLS * 60 + int(FINISH_TIMEOUT_S))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    def __init__(self, data: Path):
        self.data = data
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.log_path = data / "server.log"
        self.proc: subprocess.Popen | None = None
        self.env = {**os.environ, "DRIFTGUARD_DATA_DIR": str(data)}
        self.env.pop("DRIFTGUARD_DATABASE_URL", None)
        self.env.pop("DRIFTGUARD_QUEUE_URL", None)
        # a rig's engineer token, made in the store before the first start
        self.headers = {
            "Authorization": "Bearer " + token_for_store(sqlite_url_of(data), "engineer")
        }

    def start(self) -> None:
        log = self.log_path.open("a")
        cmd = [sys.executable, "-c", "from app.cli import main; main()", "serve"]
        cmd += ["--host", "127.0.0.1", "--port", str(self.port), "--workers", "2"]
        self.proc = subprocess.Popen(
            cmd,
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=Path(__file__).parents[1],
            start_new_session=True,  # its own process group: SIGKILL reaches every worker
        )
        log.close()
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if self.proc.poll() is not None:
                pytest.fail(f"server exited ({self.proc.returncode}):\n{self.tail()}")
            try:
                if httpx.get(self.base + "/api/v1/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"server did not answer within {START_TIMEOUT_S:g} s:\n{self.tail()}")
            time.sleep(0.2)

    def kill(self) -> None:
        assert self.proc is not None
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill()

    def tail(self) -> str:
        return self.log_path.read_text()[-4000:] if self.log_path.exists() else ""

    def api(self, method: str, path: str, **kw) -> httpx.Response:
        headers = {**self.headers, **kw.pop("headers", {})}
        return httpx.request(
            method, self.base + "/api/v1" + path, timeout=30, headers=headers, **kw
        )


def _campaign(server: Server, i: int) -> int:
    body = {
        "name": f"kill-{i}",
        "preset": "custom",
        "seed": i,
        "repetitions": 2,
        "hold_s": 2.0,
        "speeds_deg_s": [4.0, 6.0],
        "drifts_ma_s": [0.0, 60.0],
    }
    r = server.api("POST", "/campaigns", json=body)
    assert r.status_code == 201, r.text
    cid = int(r.json()["id"])
    if r.json()["status"] == "created":  # a service that does not queue on creation
        r = server.api("POST", f"/campaigns/{cid}/queue")
        assert r.status_code in (200, 202), r.text
    return cid


def test_killed_server_loses_nothing_and_leaves_nothing_stuck(tmp_path):
    rng = random.Random(20261219)
    server = Server(tmp_path)
    server.start()
    campaigns = [_campaign(server, i) for i in range(3)]
    try:
        for k in range(KILLS):
            if k % 7 == 3:  # more work arrives between crashes
                campaigns.append(_campaign(server, len(campaigns)))
            time.sleep(rng.uniform(0.05, 2.5))
            server.kill()
            server.start()
        deadline = time.monotonic() + FINISH_TIMEOUT_S
        while True:
            states = {cid: server.api("GET", f"/campaigns/{cid}").json() for cid in campaigns}
            if all(s["status"] in ("done", "failed") for s in states.values()):
                break
            if time.monotonic() > deadline:
                pytest.fail(
                    "campaigns still active after the last restart: "
                    + ", ".join(f"{c}: {s['status']}" for c, s in states.items())
                    + "\n"
                    + server.tail()
                )
            time.sleep(1.0)
    finally:
        server.stop()

    db = sqlite3.connect(tmp_path / "driftguard.sqlite3")
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert db.execute("PRAGMA foreign_key_check").fetchall() == []
        stuck = db.execute(
            "SELECT id, status FROM runs WHERE status IN ('queued', 'running')"
        ).fetchall()
        assert stuck == [], f"runs left active: {stuck}"
        status = dict(db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall())
        outcome = dict(
            db.execute("SELECT status, COUNT(*) FROM campaigns GROUP BY status").fetchall()
        )
        print(f"{KILLS} kills, {len(campaigns)} campaigns {outcome}, runs {status}")
        assert status.get("done", 0) >= 8 * len(campaigns) // 2, status
        done = [r[0] for r in db.execute("SELECT id FROM runs WHERE status = 'done'")]
        for run_id in done:
            channels = db.execute(
                "SELECT channel, n_samples FROM series WHERE run_id = ?", (run_id,)
            ).fetchall()
            assert len(channels) >= 4, f"run {run_id}: {channels}"
            assert all(n > 0 for _, n in channels), f"run {run_id}: {channels}"
    finally:
        db.close()
