"""Notes on runs and campaigns: kept in the audit log (hash-chained, never edited), read by
any signed-in user, added by engineers, refused with a 422 naming the field when empty, too
long or with control characters."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.settings import get_settings
from app.storage import audit
from app.storage.db import upgrade_database
from app.storage.evidence import verify_store
from app.web.app import create_app
from tests.auth_helpers import make_token, sign_in


@pytest.fixture
def client(web_client: TestClient) -> TestClient:
    sign_in(web_client, "engineer", "eng")
    return web_client


def _campaign(c: TestClient) -> tuple[int, int]:
    body = {"name": "notes", "preset": "custom", "speeds_deg_s": [4.0], "queue": False}
    cid = c.post("/api/v1/campaigns", json=body).json()["id"]
    rid = c.get(f"/api/v1/campaigns/{cid}/runs").json()["items"][0]["id"]
    return cid, rid


def test_notes_are_added_listed_and_kept_in_the_audit_chain(client):
    cid, rid = _campaign(client)
    r = client.post(
        f"/api/v1/runs/{rid}/notes", json={"text": "  surrogate re-seated\nafter run 3 "}
    )
    assert r.status_code == 201, r.text
    note = r.json()
    assert note["author"] == "eng" and note["text"] == "surrogate re-seated\nafter run 3"
    assert client.post(f"/api/v1/runs/{rid}/notes", json={"text": "second"}).status_code == 201
    assert client.post(f"/api/v1/campaigns/{cid}/notes", json={"text": "cell A"}).status_code == 201
    texts = [n["text"] for n in client.get(f"/api/v1/runs/{rid}/notes").json()]
    assert texts == ["surrogate re-seated\nafter run 3", "second"]  # oldest first
    assert [n["text"] for n in client.get(f"/api/v1/campaigns/{cid}/notes").json()] == ["cell A"]
    sf = client.app.state.runtime.session_factory
    with sf() as s:
        entries = audit.entries_for(s, [f"run:{rid}", f"campaign:{cid}"])
        assert sum(e.action == "note" for e in entries) == 3
        report = verify_store(s)
        assert report.ok and report.audit_entries >= 3, report.problems
    # a viewer reads them, and may not add one
    viewer = make_token(sf, "viewer", "reader")
    hdr = {"Authorization": f"Bearer {viewer}"}
    assert len(client.get(f"/api/v1/runs/{rid}/notes", headers=hdr).json()) == 2
    r = client.post(f"/api/v1/runs/{rid}/notes", json={"text": "x"}, headers=hdr)
    assert r.status_code == 403


@pytest.mark.parametrize(
    ("text", "named"),
    [("   ", "text"), ("x" * 2001, "text"), ("bell\x07", "text"), ("", "text")],
)
def test_a_bad_note_is_refused_naming_the_field_and_nothing_is_kept(client, text, named):
    _, rid = _campaign(client)
    r = client.post(f"/api/v1/runs/{rid}/notes", json={"text": text})
    assert r.status_code == 422, r.text
    assert named in (r.json().get("field", "") + r.json()["detail"])
    assert client.get(f"/api/v1/runs/{rid}/notes").json() == []


def test_a_note_on_a_missing_run_or_campaign_is_a_404(client):
    assert client.post("/api/v1/runs/999/notes", json={"text": "x"}).status_code == 404
    assert client.get("/api/v1/campaigns/999/notes").status_code == 404


def _csrf(page_html: str) -> str:
    import re

    return re.search(r'name="csrf_token" value="([^"]+)"', page_html).group(1)


def test_the_run_and_campaign_pages_show_notes_and_add_one_through_their_form(tmp_path):
    from tests.auth_helpers import TEST_PASSWORD, make_token

    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        sf = c.app.state.runtime.session_factory
        make_token(sf, "engineer", "eng")  # the user, with a password
        page = c.get("/login")
        form = {"username": "eng", "password": TEST_PASSWORD, "csrf_token": _csrf(page.text)}
        assert c.post("/login", data=form, follow_redirects=False).status_code == 303
        body = {"name": "notes", "preset": "custom", "speeds_deg_s": [4.0], "queue": False}
        page = c.get("/campaigns/new")
        hdr = {"X-CSRF-Token": _csrf(page.text)}
        cid = c.post("/api/v1/campaigns", json=body, headers=hdr).json()["id"]
        rid = c.get(f"/api/v1/campaigns/{cid}/runs").json()["items"][0]["id"]
        for path in (f"/runs/{rid}", f"/campaigns/{cid}"):
            page = c.get(path)
            assert "No notes yet." in page.text and "Add note" in page.text
            r = c.post(
                f"{path}/notes",
                data={"text": "a <b>bold</b> claim", "csrf_token": _csrf(page.text)},
                follow_redirects=False,
            )
            assert r.status_code == 303 and r.headers["location"] == f"{path}#notes"
            shown = c.get(path).text
            assert "a &lt;b&gt;bold&lt;/b&gt; claim" in shown and "eng ·" in shown  # escaped
            r = c.post(f"{path}/notes", data={"text": " ", "csrf_token": _csrf(page.text)})
            assert r.status_code == 422 and "text" in r.text


def test_the_campaign_pdf_prints_the_notes_on_the_campaign_and_its_runs(client):
    import io

    import pypdf

    body = {
        "name": "pdf notes",
        "preset": "custom",
        "speeds_deg_s": [4.0],
        "drifts_ma_s": [0.0],
        "repetitions": 1,
        "hold_s": 1.0,
    }
    cid = client.post("/api/v1/campaigns", json=body).json()["id"]
    rid = client.get(f"/api/v1/campaigns/{cid}/runs").json()["items"][0]["id"]
    client.post(f"/api/v1/runs/{rid}/notes", json={"text": "foam replaced before this run"})
    client.post(f"/api/v1/campaigns/{cid}/notes", json={"text": "cell B, 21 C"})
    r = client.get(f"/api/v1/campaigns/{cid}/report.pdf")
    assert r.status_code == 200
    text = "\n".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(r.content)).pages)
    assert "Notes (kept in the audit log" in text
    assert "foam replaced before this run" in text and "cell B, 21 C" in text
