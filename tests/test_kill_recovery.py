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
- after every restart that found work left (every other kill comes 0.05–0.6 s after a new
  campaign was queued, so it lands mid-campaign), that work moved on — a run done or a
  campaign in its next status — within 10 s of the new process's start;
- every interrupted simulated run was re-queued by itself, once (a copy names it).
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
        self.extra_args: list[str] = []
        self.env = {**os.environ, "DRIFTGUARD_DATA_DIR": str(data)}
        self.env.pop("DRIFTGUARD_DATABASE_URL", None)
        self.env.pop("DRIFTGUARD_QUEUE_URL", None)
        # a rig's engineer token, made in the store before the first start
        self.headers = {
            "Authorization": "Bearer " + token_for_store(sqlite_url_of(data), "engineer")
        }

    def start(self) -> None:
        log = self.log_path.open("a")
        self.spawned_at = time.monotonic()
        cmd = [sys.executable, "-c", "from app.cli import main; main()", "serve"]
        cmd += ["--host", "127.0.0.1", "--port", str(self.port), "--workers", "2"]
        cmd += self.extra_args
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


#: The issue's bound (s): after a restart, the remaining runs go on within this.
RESUME_WITHIN_S = 10.0


FINAL_CAMPAIGN = ("done", "failed", "cancelled")


def _work(db_path: Path) -> tuple[int, dict[int, str]]:
    """(runs done, {campaign id: status} of the campaigns not yet finished)."""
    db = sqlite3.connect(db_path, timeout=10)
    try:
        done = db.execute("SELECT COUNT(*) FROM runs WHERE status = 'done'").fetchone()[0]
        active = dict(
            db.execute(
                "SELECT id, status FROM campaigns WHERE status NOT IN (?, ?, ?)", FINAL_CAMPAIGN
            ).fetchall()
        )
        return int(done), active
    finally:
        db.close()


def _resume_delay(db_path: Path, at_kill: tuple[int, dict[int, str]], t0: float) -> float:
    """Seconds from ``t0`` (the new process started) until the work left at the kill moves
    on: one more run done, or an unfinished campaign in another status (a next stage, or
    finished); ``RESUME_WITHIN_S`` + 1 when nothing moved in time."""
    done0, active0 = at_kill
    while time.monotonic() - t0 < RESUME_WITHIN_S + 1.0:
        done, active = _work(db_path)
        if done > done0 or any(active.get(c) != st for c, st in active0.items()):
            return time.monotonic() - t0
        time.sleep(0.1)
    return RESUME_WITHIN_S + 1.0


def test_killed_server_loses_nothing_and_leaves_nothing_stuck(tmp_path):
    rng = random.Random(20261219)
    server = Server(tmp_path)
    server.start()
    campaigns = [_campaign(server, i) for i in range(3)]
    delays: list[float] = []  # new process started → the work left at the kill moves on, s
    try:
        for k in range(KILLS):
            if k % 2 == 1:  # more work arrives between crashes, and is in flight at the kill
                campaigns.append(_campaign(server, len(campaigns)))
                time.sleep(rng.uniform(0.05, 0.6))
            else:
                time.sleep(rng.uniform(0.05, 2.5))
            server.kill()
            at_kill = _work(tmp_path / "driftguard.sqlite3")
            server.start()
            if at_kill[1]:  # work was left: it must go on, and soon
                delays.append(
                    _resume_delay(tmp_path / "driftguard.sqlite3", at_kill, server.spawned_at)
                )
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
        print(
            f"{KILLS} kills, {len(campaigns)} campaigns {outcome}, runs {status}; work resumed "
            f"after {len(delays)} restarts, at most {max(delays, default=0):.1f} s after the "
            "new process started"
        )
        assert delays and max(delays) <= RESUME_WITHIN_S, delays
        # every interrupted simulated run was re-queued by itself once (a copy names it)
        unretried = db.execute(
            "SELECT r.id FROM runs r WHERE r.status = 'interrupted' AND r.physical = 0"
            " AND json_extract(r.conditions, '$.requeued_by') IS NULL AND NOT EXISTS ("
            " SELECT 1 FROM runs c WHERE json_extract(c.conditions, '$.requeue_of') = r.id)"
        ).fetchall()
        assert unretried == [], unretried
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
