"""HTML pages (Jinja2 + htmx): every page renders with its headings and units, the progress
view's two renders (full page vs htmx fragment), the fragment stops polling when the campaign
is finished, forms, and the HTML 404 page. Temp SQLite per test, huey in immediate mode."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.jobs.devices import ensure_sim_devices
from app.settings import get_settings
from app.storage import repository as repo
from app.storage.db import upgrade_database
from app.vocabulary import CHANNELS
from app.web.app import create_app
from tests.auth_helpers import sign_in

SHORT = {"preset": "custom", "speeds_deg_s": [8.0], "hold_s": 1.0, "repetitions": 1}
FAST_TRAINING = {"max_iter": 30, "cv_folds": 2}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    app = create_app(settings, immediate_queue=True)
    with app.state.runtime.session_factory() as s:
        ensure_sim_devices(s)
    with TestClient(app) as c:
        sign_in(c)
        yield c


def _campaign(client: TestClient, *, queue: bool = True, **extra) -> dict:
    body = {
        "name": "short",
        **SHORT,
        "drifts_ma_s": [0.0, 30.0, 60.0],
        "training": FAST_TRAINING,
        "queue": queue,
        **extra,
    }
    r = client.post("/api/v1/campaigns", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def _runs(client: TestClient, cid: int) -> list[dict]:
    return client.get(f"/api/v1/campaigns/{cid}/runs").json()["items"]


def _html(r, status: int = 200) -> str:
    assert r.status_code == status, r.text[:2000]
    assert r.headers["content-type"].startswith("text/html")
    return r.text


def _h1(text: str) -> str:
    m = re.search(r"<h1[^>]*>(.*?)</h1>", text, re.S)
    assert m, "page has no <h1>"
    return re.sub(r"<[^>]+>", "", m.group(1)).strip()


def _sessions(client: TestClient):
    return client.app.state.runtime.session_factory


def _train_model(client: TestClient, cid: int) -> int:
    r = client.post("/models", data={"campaign_id": str(cid), "name": "net A"})
    assert "was queued" in _html(r)
    models = client.get("/api/v1/models").json()["items"]
    assert models and models[0]["name"] == "net A"
    return models[0]["id"]


def test_every_page_renders_with_headings_and_units(client: TestClient) -> None:
    campaign = _campaign(client, name="drift sweep")
    cid = campaign["id"]
    assert campaign["status"] == "done"
    model_id = _train_model(client, cid)
    comp = _campaign(
        client,
        name="compensated",
        drifts_ma_s=[0.0, 60.0],
        compensation=[False, True],
        model_id=model_id,
    )
    rid = _runs(client, cid)[0]["id"]

    assert client.get("/", follow_redirects=False).headers["location"] == "/campaigns"

    page = _html(client.get("/campaigns"))
    assert _h1(page) == "Campaigns" and "drift sweep" in page and "compensated" in page
    assert "runs" in page and "%" in page and 'href="/campaigns/new"' in page

    page = _html(client.get("/campaigns/new"))
    assert _h1(page) == "New campaign"
    assert "Paper replication" in page and "Custom" in page
    assert "Speeds (deg/s" in page and "Drift rates (mA/s" in page and "(A)" in page
    assert "160 N quasi-static" in page and "(unconfirmed)" in page  # ISO table, flags
    assert "UR10 twin" in page and "FDC2214" in page and "net A" in page

    page = _html(client.get(f"/campaigns/{cid}"))
    assert _h1(page) == f"Campaign {cid}: drift sweep"
    assert "Progress" in page and "runs done" in page and "Speed (deg/s)" in page
    assert "Drift (mA/s)" in page and "(N)" in page and f'href="/runs/{rid}"' in page
    assert "/static/vendor/htmx.min.js" in page

    page = _html(client.get(f"/campaigns/{comp['id']}/summary"))
    assert _h1(page) == "Campaign summary: compensated"
    assert "Fig. 10" in page and "Fig. 9" in page and "/vendor/plotly.min.js" in page
    for unit in ("(N)", "(mm)", "(A)", "(mA/s)", "%"):
        assert unit in page
    assert "Quasi-static force limit" in page and "160 N" in page and "320 N" in page
    assert f'href="/api/v1/campaigns/{comp["id"]}/report.pdf"' in page
    table = page[page.index('id="results-table"') :]
    assert table.count("<tr>") == 1 + 4  # header + 2 drifts × compensation off/on
    assert "pass" in table or "fail" in table

    page = _html(client.get(f"/campaigns/{cid}/allowable-drift"))
    assert _h1(page) == "Allowable current drift"
    assert "A/N" in page and "mA/s" in page and "prediction bound" in page
    assert "Paper (published fit)" in page and "3.34 A" in page
    assert f'hx-get="/campaigns/{cid}/allowable-drift/breach"' in page
    # the breach search is a background job, never work inside the GET
    frag = _html(client.get(f"/campaigns/{cid}/allowable-drift/breach"))
    assert "<html" not in frag and 'id="breach-run"' in frag and "Breaching" not in frag
    frag = _html(
        client.post(f"/campaigns/{cid}/allowable-drift/breach", headers={"HX-Request": "true"})
    )  # the immediate queue of the tests runs it at once
    assert "<html" not in frag and "Breaching drift rate" in frag and "mA/s" in frag
    again = _html(client.get(f"/campaigns/{cid}/allowable-drift/breach"))
    assert "Breaching drift rate" in again  # stored on the campaign
    r = client.post(f"/campaigns/{cid}/allowable-drift/breach", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"].endswith("/allowable-drift")

    page = _html(client.get(f"/runs/{rid}"))
    assert _h1(page).startswith(f"Run {rid}")
    assert "Verdict:" in page and "Quasi-static" in page and "Margin" in page
    assert "Steady-state force F_ss" in page and " N<" in page and " A<" in page
    for chart in ("chart-current", "chart-velocity", "chart-position", "chart-counts"):
        assert f'id="{chart}"' in page
    assert 'id="chart-force"' in page
    assert f"/api/v1/runs/{rid}/series/controller.current_meas_a.csv" in page
    assert f"/api/v1/runs/{rid}/bundle.zip" in page
    assert '"stop_current_a": 1.75' in page
    # the legends' words are the vocabulary's, the same as the PDF's
    cfg = json.loads(re.search(r'id="chart-config">(.*?)</script>', page, re.S).group(1))
    assert cfg["labels"] == {k: c.label for k, c in CHANNELS.items()}
    assert cfg["labels"]["controller.current_meas_a"] == "measured current (drift injected)"

    page = _html(client.get("/models"))
    assert _h1(page) == "Velocity-net models" and "net A" in page and "(deg/s)²" in page
    page = _html(client.get(f"/models/{model_id}"))
    assert _h1(page) == f"Velocity net #{model_id}: net A"
    assert "CV MSE" in page and "(deg/s)²" in page and "Fig. 8" in page
    assert 'id="chart-cv"' in page and "hidden units" in page
    assert f'href="/campaigns/{comp["id"]}"' in page  # used by
    assert "Fold" in page

    page = _html(client.get("/devices"))
    assert _h1(page) == "Devices" and "UR10 twin" in page and "R²" in page
    sensor = client.get("/api/v1/devices?kind=sensor").json()["items"][0]
    page = _html(client.get(f"/devices/{sensor['id']}"))
    assert "Calibrations" in page and "N/count" in page and "mm/count" in page
    assert "Upload a calibration CSV" in page and 'id="chart-calibration"' in page


def test_progress_is_one_view_with_two_renders(client: TestClient) -> None:
    cid = _campaign(client)["id"]
    full = _html(client.get(f"/campaigns/{cid}"))
    frag = _html(client.get(f"/campaigns/{cid}", headers={"HX-Request": "true"}))
    assert full.lstrip().startswith("<!doctype html>") and "<nav" in full
    assert "<html" not in frag and "<nav" not in frag
    assert frag.lstrip().startswith('<section id="campaign-progress"')
    assert 'id="campaign-progress"' in full
    assert "HX-Request" in client.get(f"/campaigns/{cid}").headers["vary"]


def test_progress_fragment_polls_while_active_and_stops_when_done(client: TestClient) -> None:
    created = _campaign(client, queue=False)
    cid = created["id"]
    frag = client.get(f"/campaigns/{cid}", headers={"HX-Request": "true"}).text
    assert "hx-trigger" not in frag  # not queued: nothing to watch
    with _sessions(client)() as s:
        repo.set_campaign_status_if(s, cid, ["created"], "running")
    frag = client.get(f"/campaigns/{cid}", headers={"HX-Request": "true"}).text
    assert 'hx-trigger="every 1s"' in frag and f'hx-get="/campaigns/{cid}"' in frag
    assert 'hx-swap="outerHTML"' in frag and "Cancel campaign" in frag
    assert ">0</strong> of 3 runs done" in frag

    done = _campaign(client)["id"]
    frag = client.get(f"/campaigns/{done}", headers={"HX-Request": "true"}).text
    assert 'data-status="done"' in frag and "hx-trigger" not in frag
    assert ">3</strong> of 3 runs done (100 %)" in frag
    assert f'href="/campaigns/{done}/summary"' in frag and "Cancel campaign" not in frag


def test_cancel_and_requeue_buttons(client: TestClient) -> None:
    cid = _campaign(client, queue=False)["id"]
    page = client.get(f"/campaigns/{cid}").text
    assert f'hx-post="/campaigns/{cid}/cancel"' in page
    frag = _html(client.post(f"/campaigns/{cid}/cancel", headers={"HX-Request": "true"}))
    assert 'data-status="cancelled"' in frag and "hx-trigger" not in frag
    assert f'hx-post="/campaigns/{cid}/requeue"' in frag and "Re-queue 3" in frag
    frag = _html(client.post(f"/campaigns/{cid}/requeue", headers={"HX-Request": "true"}))
    assert "Re-queued 3 run(s)." in frag and 'data-status="done"' in frag
    # without htmx: a redirect back to the page; a second cancel explains why not
    r = client.post(f"/campaigns/{cid}/cancel", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/campaigns/{cid}"
    frag = client.post(f"/campaigns/{cid}/cancel", headers={"HX-Request": "true"}).text
    assert "Not possible" in frag and "already" in frag


def test_new_campaign_form_creates_queues_and_reports_errors(client: TestClient) -> None:
    form = {
        "name": "abdomen check",
        "preset": "custom",
        "body_region": "abdomen",
        "speeds_deg_s": "8",
        "drifts_ma_s": "0, 60",
        "compensation": "off",
        "repetitions": "1",
        "hold_s": "1",
        "seed": "0",
        "stop_current_a": "1.75",
    }
    r = client.post("/campaigns", data=form, follow_redirects=False)
    assert r.status_code == 303, r.text
    cid = int(r.headers["location"].rsplit("/", 1)[1])
    campaign = client.get(f"/api/v1/campaigns/{cid}").json()
    assert campaign["status"] == "done" and campaign["body_region"] == "abdomen"
    assert len(_runs(client, cid)) == 2
    summary = _html(client.get(f"/campaigns/{cid}/summary"))
    assert "Abdomen" in summary and "unconfirmed" in summary  # flagged ISO limit

    bad = _html(client.post("/campaigns", data={**form, "speeds_deg_s": "500"}), 422)
    assert "The campaign was not created" in bad and "field-error" in bad
    assert "500" in bad  # the form keeps what was typed
    bad = _html(client.post("/campaigns", data={**form, "drifts_ma_s": "abc"}), 422)
    assert "not a number" in bad
    bad = _html(client.post("/campaigns", data={**form, "compensation": "on"}), 422)
    assert "velocity model" in bad
    assert client.get("/api/v1/campaigns").json()["total"] == 1


def test_bad_ids_answer_the_html_404_page(client: TestClient) -> None:
    for url in (
        "/campaigns/999",
        "/campaigns/999/summary",
        "/campaigns/999/allowable-drift",
        "/runs/999",
        "/models/999",
        "/devices/999",
        "/campaigns/abc",
        "/runs/x1",
    ):
        page = _html(client.get(url), 404)
        assert _h1(page) == "Not found", url
        assert "Back to the campaigns" in page
    assert "campaign 999 not found" in client.get("/campaigns/999").text
    r = client.post("/campaigns/999/cancel", headers={"HX-Request": "true"})
    assert r.status_code == 404
    # the API keeps answering problem+json
    api = client.get("/api/v1/campaigns/999")
    assert api.headers["content-type"].startswith("application/problem+json")


def test_summary_and_allowable_drift_before_results(client: TestClient) -> None:
    cid = _campaign(client, queue=False)["id"]
    assert "No results yet" in _html(client.get(f"/campaigns/{cid}/summary"))
    assert "Not enough results" in _html(client.get(f"/campaigns/{cid}/allowable-drift"))
    run = _runs(client, cid)[0]
    page = _html(client.get(f"/runs/{run['id']}"))
    assert "No metrics: the run is queued" in page and "chart-current" not in page


def test_calibration_upload_form(client: TestClient) -> None:
    sensor = client.get("/api/v1/devices?kind=sensor").json()["items"][0]
    csv = (
        "delta_counts,force_n,deformation_mm\n"
        "0,0,0\n20000,10.5,1.1\n40000,21.1,2.3\n60000,31.4,3.2\n"
    )
    r = client.post(
        f"/devices/{sensor['id']}/calibrations",
        files={"file": ("bench-2026.csv", csv.encode(), "text/csv")},
        data={"name": "bench 2026", "date": "2026-03-01"},
        follow_redirects=False,
    )
    assert r.status_code == 303, r.text
    page = _html(client.get(f"/devices/{sensor['id']}"))
    assert "bench 2026" in page and "2026-03-01" in page and "4 points" in page
    assert '"counts": [0.0, 20000.0, 40000.0, 60000.0]' in page  # the points are plotted
    bad = "delta_counts,force_n\n0,0\n1,1\n2,2\n"
    r = client.post(
        f"/devices/{sensor['id']}/calibrations",
        files={"file": ("bad.csv", bad.encode(), "text/csv")},
    )
    page = _html(r, 422)
    assert "deformation_mm" in page and 'class="alert bad"' in page
    robot = client.get("/api/v1/devices?kind=robot").json()["items"][0]
    page = _html(client.get(f"/devices/{robot['id']}"))
    assert "Upload a calibration CSV" not in page and "Configuration" in page


def test_train_form_rejects_bad_input(client: TestClient) -> None:
    page = _html(client.post("/models", data={"campaign_id": "", "name": "x"}), 422)
    assert "field-error" in page
    page = _html(client.post("/models", data={"campaign_id": "42", "name": "x"}), 422)
    assert "campaign 42 does not exist" in page
    page = _html(client.post("/models", data={"campaign_id": "1", "name": ""}), 422)
    assert "field-error" in page
