"""PDF compliance export: parses, has every section, its numbers are the stored results, the
plots are vector graphics, unknown ids answer 404 (temp SQLite per test, immediate queue)."""

from __future__ import annotations

import io
import json
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pypdf
import pytest
from fastapi.testclient import TestClient
from pypdf.generic import IndirectObject

from app.reports.pdf import CAMPAIGN_SECTIONS
from app.settings import get_settings
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

#: A small paper-replication campaign: calibration → training (+ CV) → evaluation, 16 runs.
PAPER_MINI = {
    "name": "paper-mini",
    "preset": "paper-replication",
    "calibration_speeds_deg_s": [6.0, 8.0],
    "evaluation_speed_deg_s": 8.0,
    "drifts_ma_s": [0.0, 60.0, 120.0],
    "repetitions": 2,
    "hold_s": 1.0,
    "training": {"hidden_units": 4, "max_iter": 20, "cv_folds": 2},
    "gain_grid_kp": [0.05],
    "gain_grid_ki": [0.0],
    "queue": True,
}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        sign_in(c)
        yield c


def _campaign(client: TestClient, body: dict) -> dict:
    r = client.post("/api/v1/campaigns", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["status"] == "done"
    return r.json()


def _runs(client: TestClient, cid: int) -> list[dict]:
    return client.get(f"/api/v1/campaigns/{cid}/runs", params={"limit": 1000}).json()["items"]


def _pdf(client: TestClient, url: str) -> tuple[pypdf.PdfReader, str, dict]:
    r = client.get(url)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/pdf"
    assert r.content.startswith(b"%PDF-")
    reader = pypdf.PdfReader(io.BytesIO(r.content))
    text = "\n".join(page.extract_text() for page in reader.pages)
    return reader, text, dict(r.headers) | {"_bytes": r.content}


def _chain_head(client: TestClient) -> str:
    from sqlalchemy import text as sql

    with client.app.state.runtime.session_factory() as s:
        return s.execute(sql("SELECT sha256 FROM audit_log ORDER BY id DESC LIMIT 1")).scalar_one()


def _n(value: float, digits: int) -> str:
    """A number as the report prints it (typographic minus)."""
    return f"{value:.{digits}f}".replace("-", "−")


def _signed(value: float, digits: int = 1) -> str:
    return f"{value:+.{digits}f}".replace("-", "−")


def _image_xobjects(obj, seen: set[int] | None = None) -> list[tuple[int, int]]:
    """(width, height) of every image XObject reachable from a page's resources."""
    seen = set() if seen is None else seen
    found = []
    resources = obj.get("/Resources")
    if isinstance(resources, IndirectObject):
        resources = resources.get_object()
    xobjects = (resources or {}).get("/XObject") or {}
    for ref in xobjects.values():
        key = ref.idnum if isinstance(ref, IndirectObject) else id(ref)
        if key in seen:
            continue
        seen.add(key)
        x = ref.get_object()
        if x.get("/Subtype") == "/Image":
            found.append((int(x["/Width"]), int(x["/Height"])))
        elif x.get("/Subtype") == "/Form":
            found += _image_xobjects(x, seen)
    return found


def _head_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip()


def test_campaign_pdf_sections_and_numbers_match_the_store(client: TestClient) -> None:
    c = _campaign(client, PAPER_MINI)
    cid = c["id"]
    reader, text, headers = _pdf(client, f"/api/v1/campaigns/{cid}/report.pdf")
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "report_campaign_sample.pdf").write_bytes(headers["_bytes"])

    # structure: every section heading, page X of Y, document id, UTC timestamp, commit
    for heading in CAMPAIGN_SECTIONS:
        assert heading in text, heading
    n_pages = len(reader.pages)
    for i in range(1, n_pages + 1):
        assert f"Page {i} of {n_pages}" in reader.pages[i - 1].extract_text()
    doc_id = headers["x-document-id"]
    assert re.fullmatch(r"DG-C\d{5}-[0-9A-F]{8}", doc_id)
    assert doc_id in text and doc_id in reader.metadata["/Subject"]
    assert re.search(r"Generated at\s+\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", text)
    commit = _head_commit()
    assert commit in text.replace("\n", "")
    assert "Lower arm and wrist joint (forearm)" in text and "160 N" in text and "320 N" in text
    for section_word in ("Tester", "Reviewer", "Signature", "Stop threshold", "1.75 A"):
        assert section_word in text
    assert [o.title for o in reader.outline if not isinstance(o, list)] == list(CAMPAIGN_SECTIONS)

    # results: every condition's mean ± SD force and deformation, margins and verdict
    table = client.get(f"/api/v1/campaigns/{cid}/verdicts").json()["conditions"]
    assert len(table) == 6
    lines = text.splitlines()
    for row in table:
        force = f"{_n(row['force_mean_n'], 1)} ± {_n(row['force_sd_n'], 1)}"
        defo = f"{_n(row['deformation_mean_mm'], 2)} ± {_n(row['deformation_sd_mm'], 2)}"
        comp = "on" if row["compensation"] else "off"
        head = f"{row['speed_deg_s']:g} {row['drift_ma_s']:g} {comp} {row['n_runs']} "
        match = [ln for ln in lines if ln.startswith(head + force)]
        assert len(match) == 1, (head + force, lines)
        assert defo in match[0]
        assert _signed(row["quasi_static_margin_min_n"]) in match[0]
        assert match[0].endswith(row["verdict"].upper())

    # every run's verdict, steady-state force and margins on its own line
    runs = _runs(client, cid)
    assert len(runs) == 16 and all(r["status"] == "done" for r in runs)
    for run in runs:
        v = run["verdict"]
        row = [ln for ln in lines if ln.startswith(f"{run['id']} {run['conditions']['phase']} ")]
        assert len(row) == 1, run["id"]
        assert f" {_n(v['quasi_static_force_n'], 1)} " in row[0]
        assert (
            f" {_signed(v['quasi_static_margin_n'])} {_signed(v['quasi_static_margin_pct'])} "
            in (row[0])
        )
        assert row[0].endswith(v["label"].upper())
    labels = {r["verdict"]["label"] for r in runs if r["conditions"]["phase"] == "evaluation"}
    expected = (
        "FAIL"
        if "fail" in labels
        else "INCONCLUSIVE"
        if labels & {"inconclusive", "invalid"}
        else "PASS"
    )
    assert expected in text.split("Document id")[0]

    # data integrity: the SHA-256 of every channel of every run
    flat = text.replace("\n", " ")
    n_hashes = 0
    for run in runs:
        for s in client.get(f"/api/v1/runs/{run['id']}/series").json():
            if s.get("derived"):
                continue  # force/deformation are computed from sensor.raw, not stored
            assert s["sha256"] in flat, (run["id"], s["channel"])
            n_hashes += 1
    assert n_hashes == 16 * 8

    # model card: artefact and training-data hashes, CV scores
    model = client.get(f"/api/v1/models/{c['model_id']}").json()
    assert model["sha256"] in flat
    assert model["metadata"]["training_data_sha256"] in flat
    assert f"{model['cv_r2']:.4f}" in text
    assert "relu" in text and "t_s (s), q_rad (rad), i_filt_a (A)" in text

    # allowable drift numbers as served by the API
    drift = client.get(f"/api/v1/campaigns/{cid}/allowable-drift").json()
    assert f"{_n(drift['cumulative_drift_a'], 3)} A" in text
    assert f"{_n(drift['conservative_cumulative_drift_a'], 3)} A" in text

    # machine-readable copy attached; the document id is its digest
    attached = reader.attachments["results.json"][0]
    data = json.loads(attached)
    assert data["conditions"] == table
    assert {r["run_id"]: r["verdict"] for r in data["runs"]} == {
        r["id"]: r["verdict"] for r in runs
    }


def test_campaign_plots_are_vector_graphics(client: TestClient) -> None:
    c = _campaign(client, PAPER_MINI)
    reader, _, _ = _pdf(client, f"/api/v1/campaigns/{c['id']}/report.pdf")
    images = [im for page in reader.pages for im in _image_xobjects(page)]
    assert not [im for im in images if im[0] * im[1] > 64 * 64], images
    plot_pages = [p for p in reader.pages if "Figure 1 (cf. paper Fig. 10)" in p.extract_text()]
    assert len(plot_pages) == 1
    content = plot_pages[0].get_contents().get_data().decode("latin-1")
    # thousands of path segments (line-to / curve-to) and stroke/fill operators: drawn, not pasted
    assert len(re.findall(r" l\b", content)) > 2000
    assert len(re.findall(r"\b[SfB]\*?\b", content)) > 100


def test_run_pdf_has_its_numbers_and_hashes_only(client: TestClient) -> None:
    c = _campaign(client, PAPER_MINI)
    runs = _runs(client, c["id"])
    run = next(r for r in runs if r["compensation"] and r["drift_ma_s"] == 60.0)
    head = _chain_head(client)  # the PDF's own download is audited after it is made
    reader, text, headers = _pdf(client, f"/api/v1/runs/{run['id']}/report.pdf")
    assert re.fullmatch(rf"DG-R{run['id']:05d}-[0-9A-F]{{8}}", headers["x-document-id"])
    for heading in CAMPAIGN_SECTIONS:
        assert heading in text, heading
    m, v = run["metrics"], run["verdict"]
    assert f"Steady-state force F_ss {_n(m['steady_state_force_n'], 2)} N" in text
    assert f"Peak transient force {_n(v['peak_transient_force_n'], 2)} N" in text
    assert f"Steady-state current (measured) {_n(m['steady_state_current_a'], 4)} A" in text
    qs_n, qs_pct = _signed(v["quasi_static_margin_n"]), _signed(v["quasi_static_margin_pct"])
    qs = f"margin {qs_n} N ({qs_pct} %)"
    assert qs in text
    assert f"Verdict {v['label'].upper()}" in text
    assert "Repetition of this run" in text
    flat = text.replace("\n", " ")
    for s in client.get(f"/api/v1/runs/{run['id']}/series").json():
        if not s.get("derived"):
            assert s["sha256"] in flat
    other = next(r for r in runs if r["id"] != run["id"] and r["drift_ma_s"] != 60.0)
    for s in client.get(f"/api/v1/runs/{other['id']}/series").json():
        if s["channel"] == "sensor.raw":
            assert s["sha256"] not in flat
    model = client.get(f"/api/v1/models/{c['model_id']}").json()
    assert model["sha256"] in flat  # compensated run: the model card is there
    assert "see the report of campaign" in flat
    images = [im for page in reader.pages for im in _image_xobjects(page)]
    assert not images
    # the run's seal and the audit chain head are printed; a tampered run is flagged first
    from sqlalchemy import text as sql

    sf = client.app.state.runtime.session_factory
    with sf() as s:
        seal = s.execute(sql("SELECT evidence_sha256 FROM runs WHERE id = :i"), {"i": run["id"]})
        seal = seal.scalar_one()
    assert seal and seal in flat and head in flat and "Audit entries" in flat
    assert "EVIDENCE CHECK FAILED" not in flat
    with sf() as s:
        s.execute(
            sql("UPDATE runs SET stop_time_s = stop_time_s + 1 WHERE id = :i"), {"i": run["id"]}
        )
        s.commit()
    reader, text, _ = _pdf(client, f"/api/v1/runs/{run['id']}/report.pdf")
    first = reader.pages[0].extract_text().replace("\n", " ")
    assert "EVIDENCE CHECK FAILED" in first and f"run {run['id']}" in first


def test_unconfirmed_limits_flagged_and_missing_analyses_explained(client: TestClient) -> None:
    body = {
        "name": "abdomen",
        "preset": "custom",
        "body_region": "abdomen",
        "speeds_deg_s": [8.0],
        "drifts_ma_s": [0.0, 60.0],
        "repetitions": 1,
        "hold_s": 1.0,
        "queue": True,
    }
    c = _campaign(client, body)
    _, text, _ = _pdf(client, f"/api/v1/campaigns/{c['id']}/report.pdf")
    assert "110 N UNCONFIRMED" in text and "220 N UNCONFIRMED" in text
    assert "Unconfirmed limit values" in text
    assert "Limit values of Abdomen are UNCONFIRMED" in text
    assert "No velocity network: compensation is off" in text
    assert "Allowable drift" in text and "Not available for this campaign" in text
    rid = _runs(client, c["id"])[0]["id"]
    _, run_text, _ = _pdf(client, f"/api/v1/runs/{rid}/report.pdf")
    assert "110 N UNCONFIRMED" in run_text


def test_the_stored_twin_breach_search_is_printed(client: TestClient) -> None:
    """The breach search job stores its state as an analyses row (kind ``"breach"``); the
    report prints its result once done, and says when none is stored."""
    from app.jobs import breach
    from app.services.analyses import request_breach_search

    body = {"name": "b", "preset": "custom", "speeds_deg_s": [8.0], "drifts_ma_s": [0.0],
            "repetitions": 1, "hold_s": 1.0, "queue": True}  # fmt: skip
    cid = _campaign(client, body)["id"]
    _, before, _ = _pdf(client, f"/api/v1/campaigns/{cid}/report.pdf")
    assert "No twin breach search is stored for this campaign" in before
    request_breach_search(client.app.state.runtime.jobs, cid)  # immediate queue: computed now
    with client.app.state.runtime.session_factory() as s:
        state = breach.stored(s, cid)
    assert state["status"] == "done", state
    _, text, _ = _pdf(client, f"/api/v1/campaigns/{cid}/report.pdf")
    section = text[text.rindex("Twin breach search") :]
    assert f"{_n(state['result']['breach_drift_ma_s'], 1)} mA/s" in section
    assert f"{_n(state['result']['force_at_breach_n'], 1)} N" in section
    assert "No twin breach search is stored" not in text


def test_unknown_ids_answer_404_problem_json(client: TestClient) -> None:
    for url in ("/api/v1/campaigns/999/report.pdf", "/api/v1/runs/999/report.pdf"):
        r = client.get(url)
        assert r.status_code == 404, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        body = r.json()
        assert body["status"] == 404 and "999" in body["detail"] and body["instance"] == url
    r = client.get("/api/v1/campaigns/abc/report.pdf")
    assert r.status_code == 422
    assert r.headers["content-type"].startswith("application/problem+json")
