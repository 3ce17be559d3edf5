"""The campaign PDF as a background job (#11 item 2, #13): queued over the API or from the
summary page, its state polled, the stored PDF downloaded; failures stored, a lost task
queued again at a worker start; the synchronous ``report.pdf`` stays as it was."""

from __future__ import annotations

import hashlib
import io
import time

import pypdf
from huey import MemoryHuey

from app.jobs import campaigns as cj
from app.jobs import report as report_jobs
from app.jobs.campaigns import CampaignRequest
from app.jobs.recovery import recover_orphaned_runs
from app.jobs.system import make_job_system
from app.storage import analyses
from tests.auth_helpers import sign_in

SHORT = {"preset": "custom", "speeds_deg_s": [8.0], "drifts_ma_s": [0.0, 60.0],
         "hold_s": 1.0, "repetitions": 1}  # fmt: skip


def _campaign(client) -> int:
    r = client.post("/api/v1/campaigns", json={"name": "pdf", **SHORT})
    assert r.status_code == 201 and r.json()["status"] == "done", r.text
    return r.json()["id"]


def test_the_report_job_over_the_api(web_client) -> None:
    client = web_client
    sign_in(client)
    cid = _campaign(client)
    assert client.get(f"/api/v1/campaigns/{cid}/report").json()["status"] == "not computed"
    missing = client.get(f"/api/v1/campaigns/{cid}/report/latest.pdf")
    assert missing.status_code == 404 and "/problems/no-report" in missing.json()["type"]
    r = client.post(f"/api/v1/campaigns/{cid}/report", params={"overlay_runs": "1,2"})
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/api/v1/campaigns/{cid}/report"
    job = r.json()  # the queue runs at once here: already done
    assert job["status"] == "done" and job["parameters"]["overlay_runs"] == [1, 2]
    assert job["finished_at_utc"].endswith("+00:00")
    pdf = client.get(job["download_url"])
    assert pdf.status_code == 200 and pdf.content[:5] == b"%PDF-"
    assert pdf.headers["x-document-id"] == job["result"]["document_id"]
    assert hashlib.sha256(pdf.content).hexdigest() == job["result"]["sha256"]
    assert job["result"]["size_bytes"] == len(pdf.content)
    reader = pypdf.PdfReader(io.BytesIO(pdf.content))
    outline = [o.title for o in reader.outline if not isinstance(o, list)]
    assert "9 Overlaid runs" in outline  # the parameters reached the report
    # bad input names the parameter and queues nothing; unknown campaigns are 404
    bad = client.post(f"/api/v1/campaigns/{cid}/report", params={"overlay_align": "middle"})
    assert bad.status_code == 422 and "query.overlay_align" in bad.json()["detail"]
    assert client.get(f"/api/v1/campaigns/{cid}/report").json()["status"] == "done"
    assert client.post("/api/v1/campaigns/999/report").status_code == 404
    unknown = client.post(f"/api/v1/campaigns/{cid}/report", params={"overlay_runs": "99999"})
    assert unknown.status_code == 422 and "query.overlay_runs" in unknown.json()["detail"]
    assert (
        client.post(f"/api/v1/campaigns/{cid}/report", params={"compare_with": 999}).status_code
        == 404
    )
    # one in progress: a second request is 409
    factory = client.app.state.runtime.session_factory
    with factory() as s:
        analyses.put(s, "report", "campaign", cid, status="queued", queued_at=time.time())
    busy = client.post(f"/api/v1/campaigns/{cid}/report")
    assert busy.status_code == 409 and "/problems/report-in-progress" in busy.json()["type"]


def test_a_failed_report_is_stored_and_the_page_offers_it_again(web_client, monkeypatch) -> None:
    client = web_client
    sign_in(client)
    cid = _campaign(client)
    frag = client.get(f"/campaigns/{cid}/report-job", headers={"HX-Request": "true"}).text
    assert 'id="report-prepare"' in frag and "report-ready" not in frag
    summary = client.get(f"/campaigns/{cid}/summary").text
    assert f'hx-get="/campaigns/{cid}/report-job"' in summary

    def boom(*args, **kwargs):
        raise RuntimeError("figure exploded")

    monkeypatch.setattr("app.reports.campaign_report_pdf", boom)
    failed = client.post(f"/api/v1/campaigns/{cid}/report").json()
    assert failed["status"] == "failed" and "figure exploded" in failed["error"]
    assert failed["download_url"] is None
    frag = client.get(f"/campaigns/{cid}/report-job", headers={"HX-Request": "true"}).text
    assert 'id="report-error"' in frag and "figure exploded" in frag
    monkeypatch.undo()
    done = client.post(f"/api/v1/campaigns/{cid}/report").json()
    assert done["status"] == "done"
    frag = client.get(f"/campaigns/{cid}/report-job", headers={"HX-Request": "true"}).text
    assert 'id="report-ready"' in frag and done["result"]["document_id"] in frag


def test_a_report_whose_worker_died_is_made_at_the_next_start(factory) -> None:
    huey = MemoryHuey(immediate=False)
    system = make_job_system(huey, factory, headline_mc_runs=0)
    req = CampaignRequest(name="r", preset="custom", speeds_deg_s=(8.0,), drifts_ma_s=(0.0,),
                          repetitions=1, hold_s=1.0)  # fmt: skip
    with factory() as s:
        cid = cj.create_campaign(s, req).id
    cj.queue_campaign(system, cid)
    while huey.pending_count():
        huey.execute(huey.dequeue())
    with factory() as s:
        analyses.put(s, "report", "campaign", cid, status="running", started_at=time.time())
    recovery = recover_orphaned_runs(system)
    assert (cid, "report") in recovery.requeued_analyses
    huey.execute(huey.dequeue())
    with factory() as s:
        state = report_jobs.status(s, cid)
        stored = report_jobs.stored_pdf(s, cid)
    assert state["status"] == "done", state
    assert stored is not None and stored[1][:5] == b"%PDF-"
