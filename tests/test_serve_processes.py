"""``driftguard serve --web-processes 2``: two uvicorn processes answer, the queue consumer in
their supervisor runs a campaign to the end, and stopping the supervisor stops them all."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tests.test_kill_recovery import Server

pytestmark = pytest.mark.timeout(240)


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _web_workers(pid: int) -> list[int]:
    out = []
    for kid in _children(pid):
        try:
            cmd = (Path("/proc") / str(kid) / "cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmd:  # a uvicorn worker (multiprocessing spawn), not its tracker
            out.append(kid)
    return out


def test_two_web_processes_answer_and_the_supervisors_worker_runs_the_campaign(tmp_path):
    server = Server(tmp_path / "data")
    server.extra_args = ["--web-processes", "2"]
    try:
        server.start()
        assert server.proc is not None
        deadline = time.monotonic() + 60
        while len(_web_workers(server.proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = _web_workers(server.proc.pid)
        assert len(workers) == 2, server.tail()
        body = {
            "name": "two processes",
            "preset": "custom",
            "repetitions": 1,
            "hold_s": 2.0,
            "speeds_deg_s": [4.0],
            "drifts_ma_s": [0.0, 60.0],
        }
        r = server.api("POST", "/campaigns", json=body)
        assert r.status_code == 201, r.text
        cid = r.json()["id"]
        deadline = time.monotonic() + 120
        while server.api("GET", f"/campaigns/{cid}").json()["status"] != "done":
            assert time.monotonic() < deadline, server.tail()
            time.sleep(0.5)
        runs = server.api("GET", f"/campaigns/{cid}/runs").json()["items"]
        assert [r["status"] for r in runs] == ["done", "done"]
    finally:
        server.stop()
    assert server.proc.returncode is not None
    time.sleep(0.5)
    assert not [p for p in workers if Path(f"/proc/{p}").exists()]
