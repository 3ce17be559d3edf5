"""Evidence nobody can alter unseen: seals, the audit chain and ``driftguard verify`` (#12
item 3)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text
from sqlalchemy.exc import DatabaseError
from typer.testing import CliRunner

from app.cli import app as cli_app
from app.core.calibration import (
    PAPER_DEFORMATION_SLOPE_MM_PER_COUNT,
    PAPER_FORCE_SLOPE_N_PER_COUNT,
)
from app.settings import get_settings
from app.storage import audit
from app.storage.db import upgrade_database
from app.storage.evidence import verify_store
from app.web.app import create_app
from tests.auth_helpers import make_token, sign_in

SHORT = {"preset": "custom", "speeds_deg_s": [8.0], "hold_s": 1.0, "repetitions": 2}


@pytest.fixture
def served(tmp_path: Path, monkeypatch) -> Iterator[tuple[TestClient, int]]:
    data = tmp_path / "data"
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(data))
    monkeypatch.delenv("DRIFTGUARD_DATABASE_URL", raising=False)
    settings = get_settings(data_dir=data)
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        sign_in(c, "admin")
        r = c.post("/api/v1/campaigns", json={**SHORT, "name": "sealed"})
        assert r.status_code == 201, r.text
        assert r.json()["status"] == "done"
        yield c, r.json()["id"]


def _sf(c: TestClient):
    return c.app.state.runtime.session_factory


def _sql(c: TestClient, stmt: str, **params) -> None:
    with _sf(c)() as s:
        s.execute(text(stmt), params)
        s.commit()


def _verify(c: TestClient):
    with _sf(c)() as s:
        return verify_store(s)


def test_finished_runs_and_campaigns_are_sealed_and_logged(served):
    c, _ = served
    rep = _verify(c)
    assert rep.ok, rep.problems
    n = c.get("/api/v1/runs", params={"limit": 1}).json()["total"]
    assert n >= 2 and rep.runs == n and rep.campaigns == 1 and rep.series >= 8 * n
    assert rep.audit_entries >= n + 2
    assert rep.unsealed_runs == []
    with _sf(c)() as s:
        actions = [a for (a,) in s.execute(text("SELECT action FROM audit_log ORDER BY id"))]
        seals = s.execute(text("SELECT evidence_sha256 FROM runs")).scalars().all()
    assert actions.count("run.done") == n and "campaign.done" in actions
    assert all(isinstance(x, str) and len(x) == 64 for x in seals)
    # the request that queued it is in the log: who, what, from where, with what outcome
    log = c.get("/api/v1/audit", params={"action": "http."}).json()
    entry = next(e for e in log["items"] if e["subject"] == "/api/v1/campaigns")
    assert entry["actor"] == "test-admin" and entry["action"] == "http.POST"
    assert entry["detail"]["status"] == 201 and entry["source"] == "testclient"
    csv = c.get("/api/v1/audit.csv")
    assert csv.status_code == 200 and csv.text.startswith("id,at_unix_s,actor,action")
    assert "run.done" in csv.text


def test_a_changed_verdict_is_named(served):
    c, _ = served
    _sql(c, "UPDATE runs SET verdict = json_set(verdict, '$.label', 'pass') WHERE id = 1")
    rep = _verify(c)
    assert not rep.ok
    assert any(p.startswith("run 1 ") and "changed after it was sealed" in p for p in rep.problems)
    # the campaign's own seal is over its runs' seals, which did not change: only the run
    assert not any(p.startswith("campaign") for p in rep.problems)


def test_content_and_seal_changed_together_are_caught_by_the_audit_log(served):
    c, _ = served
    from app.storage.evidence import seal_run
    from app.storage.models import RunRow

    with _sf(c)() as s:
        row = s.get(RunRow, 2)
        row.stop_time_s = (row.stop_time_s or 0.0) + 0.5  # a later stop, resealed to match
        seal_run(s, row)
        s.commit()
    rep = _verify(c)
    assert any(
        p.startswith("run 2:") and "differs from the one the audit log recorded" in p
        for p in rep.problems
    ), rep.problems
    assert any(p.startswith("campaign") for p in rep.problems)  # its runs' seals changed


def test_a_swapped_series_with_its_own_hash_is_caught_by_the_run_seal(served):
    c, _ = served
    _sql(
        c,
        "UPDATE series SET data = (SELECT data FROM series b WHERE b.run_id = 2 AND "
        "b.channel = series.channel), sha256 = (SELECT sha256 FROM series b WHERE b.run_id = 2 "
        "AND b.channel = series.channel) WHERE run_id = 1 AND channel = 'sensor.raw'",
    )
    rep = _verify(c)
    assert not any("series" in p for p in rep.problems)  # the blob matches its stored hash
    assert any(p.startswith("run 1 ") for p in rep.problems)


def test_the_audit_log_refuses_edits_and_a_forced_edit_breaks_the_chain(served):
    c, _ = served
    with pytest.raises(DatabaseError, match="append-only"):
        _sql(c, "UPDATE audit_log SET actor = 'someone else' WHERE id = 1")
    with pytest.raises(DatabaseError, match="append-only"):
        _sql(c, "DELETE FROM audit_log WHERE id = 2")
    # with the trigger dropped (someone with the database file), the chain still tells
    _sql(c, "DROP TRIGGER audit_log_no_update")
    _sql(c, "UPDATE audit_log SET actor = 'someone else' WHERE id = 1")
    rep = _verify(c)
    assert any(p.startswith("audit entry 1 ") and "altered" in p for p in rep.problems)


def test_a_changed_calibration_is_named(served):
    c, _ = served
    sensor = c.post("/api/v1/devices", json={"kind": "sensor", "name": "s", "backend": "sim"})
    did = sensor.json()["id"]
    body = {
        "name": "cal",
        "force_slope": PAPER_FORCE_SLOPE_N_PER_COUNT,
        "force_intercept": 0.0,
        "deformation_slope": PAPER_DEFORMATION_SLOPE_MM_PER_COUNT,
        "deformation_intercept": 0.0,
    }
    r = c.post(f"/api/v1/devices/{did}/calibrations", json=body)
    assert r.status_code == 201, r.text
    assert _verify(c).ok
    _sql(c, "UPDATE calibrations SET force_slope = force_slope * 2 WHERE id = :i", i=r.json()["id"])
    rep = _verify(c)
    assert any(p.startswith(f"calibration {r.json()['id']}:") for p in rep.problems)


def test_cli_verify_exits_non_zero_naming_what_changed(served):
    c, _ = served
    runner = CliRunner()
    ok = runner.invoke(cli_app, ["verify"])
    assert ok.exit_code == 0, ok.output
    assert "ok: nothing altered" in ok.output and "chain head" in ok.output
    _sql(c, "UPDATE runs SET speed_deg_s = speed_deg_s + 1 WHERE id = 2")
    bad = runner.invoke(cli_app, ["verify"])
    assert bad.exit_code == 1 and "MISMATCH run 2 " in bad.output
    js = runner.invoke(cli_app, ["verify", "--json"])
    assert js.exit_code == 1 and '"ok": false' in js.output


def test_only_admins_read_the_audit_log_and_sign_ins_are_recorded(served):
    c, _ = served
    eng = make_token(_sf(c), "engineer")
    r = c.get("/api/v1/audit", headers={"Authorization": f"Bearer {eng}"})
    assert r.status_code == 403
    # a refused change by a signed-in user is recorded too
    r = c.post(
        "/api/v1/devices",
        json={"kind": "sensor", "name": "x", "backend": "sim"},
        headers={"Authorization": f"Bearer {eng}"},
    )
    assert r.status_code == 403
    with _sf(c)() as s:
        audit.append(s, "probe", "probe", "x")
        s.commit()
    log = c.get("/api/v1/audit", params={"limit": 5}).json()["items"]
    assert log[0]["action"] == "probe"
    assert any(e["actor"] == "test-engineer" and e["detail"]["status"] == 403 for e in log)
    anon = TestClient(c.app)
    page = anon.get("/login")
    import re

    tok = re.search(r'name="csrf_token" value="([^"]+)"', page.text).group(1)
    anon.post(
        "/login", data={"username": "test-admin", "password": "nope nope nope", "csrf_token": tok}
    )
    failed = c.get("/api/v1/audit", params={"action": "login"}).json()["items"]
    assert failed and failed[0]["action"] == "login.failed" and failed[0]["actor"] == "test-admin"


def test_commands_on_the_machine_are_audited_as_cli(served, tmp_path):
    c, _ = served
    runner = CliRunner()
    out = tmp_path / "bundle"
    assert runner.invoke(cli_app, ["export", "1", str(out)]).exit_code == 0
    r = runner.invoke(cli_app, ["import", str(out)])
    assert r.exit_code == 0, r.output
    assert runner.invoke(cli_app, ["user", "add", "ops", "--role", "viewer"]).exit_code == 0
    log = c.get("/api/v1/audit", params={"limit": 10}).json()["items"]
    mine = {e["action"]: e for e in log if e["source"] == "cli"}
    assert {"cli.import", "user.added"} <= set(mine)
    assert mine["cli.import"]["actor"].startswith("cli:")
    assert any(e["action"] == "run.imported" for e in log)
    assert _verify(c).ok  # imported runs are sealed like the rest
