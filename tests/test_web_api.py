"""REST API: every endpoint, incl. bad input as problem+json naming the field (temp SQLite,
huey immediate mode)."""

from __future__ import annotations

import hashlib
import io
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.settings import get_settings
from app.storage import repository as repo
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

SHORT = {"preset": "custom", "speeds_deg_s": [8.0], "hold_s": 1.0, "repetitions": 1}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        sign_in(c)
        yield c


def _sim_sensor(client: TestClient) -> dict:
    """A new simulated sensor device (as JSON)."""
    body = {"kind": "sensor", "name": "arm", "backend": "sim"}
    return client.post("/api/v1/devices", json=body).json()


def _upload_calibration(client: TestClient, device_id: int, name: str, data: bytes, **form):
    """POST an indentation-test CSV to a sensor's calibration upload."""
    return client.post(
        f"/api/v1/devices/{device_id}/calibrations/upload",
        files={"file": (name, data, "text/csv")},
        data=form or None,
    )


def _problem(r, status: int, field: str | None = None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    for key in ("type", "title", "status", "detail", "instance"):
        assert key in body
    assert body["status"] == status
    if field is not None:
        assert field in body["detail"]
    return body


def _done_campaign(client: TestClient, **extra) -> dict:
    body = {"name": "short", **SHORT, "drifts_ma_s": [0.0, 60.0], "queue": True, **extra}
    r = client.post("/api/v1/campaigns", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["status"] == "done"
    return r.json()


def _runs(client: TestClient, cid: int) -> list[dict]:
    return client.get(f"/api/v1/campaigns/{cid}/runs").json()["items"]


def test_health_docs_and_assets(client: TestClient) -> None:
    assert client.get("/api/v1/health").json()["status"] == "ok"
    docs = client.get("/docs")
    assert docs.status_code == 200 and "cdn.jsdelivr" not in docs.text
    assert "/static-offline-docs/swagger-ui-bundle.js" in docs.text
    assert client.get("/static-offline-docs/swagger-ui-bundle.js").status_code == 200
    redoc = client.get("/redoc").text
    assert "fonts.googleapis" not in redoc and "cdn.jsdelivr" not in redoc
    doc = client.get("/openapi.json").json()
    paths = doc["paths"]
    assert "/api/v1/campaigns" in paths and "/api/v1/bundles" in paths
    # the errors the API really answers, as problem+json (not FastAPI's unused 422 schema)
    cancel = paths["/api/v1/runs/{run_id}/cancel"]["post"]["responses"]
    assert {"404", "409", "422", "500"} <= set(cancel)
    assert "application/problem+json" in cancel["404"]["content"]
    assert "413" in paths["/api/v1/bundles"]["post"]["responses"]
    assert "404" not in paths["/api/v1/campaigns"]["get"]["responses"]
    assert "HTTPValidationError" not in str(doc)
    js = client.get("/vendor/plotly.min.js")
    assert js.status_code == 200 and len(js.content) > 1_000_000
    htmx = client.get("/static/vendor/htmx.min.js")
    assert htmx.status_code == 200 and b"htmx" in htmx.content


def test_security_headers_and_trusted_hosts(client: TestClient, tmp_path: Path) -> None:
    """Every response carries a CSP without inline script and refuses framing; an unknown Host
    (DNS rebinding) gets 400 before any route runs; no page has an inline script."""
    for url in ("/campaigns", "/api/v1/health", "/static/js/boot.js"):
        r = client.get(url)
        csp = r.headers["content-security-policy"]
        assert "script-src 'self';" in csp and "frame-ancestors 'none'" in csp, url
        assert r.headers["x-frame-options"] == "DENY"
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "same-origin"
    assert "'unsafe-inline'" in client.get("/docs").headers["content-security-policy"]
    assert client.get("/campaigns/new").text.count("<script>") == 0
    rebound = client.get("/api/v1/campaigns", headers={"host": "evil.example"})
    assert rebound.status_code == 400
    # writes from another site's page are refused before any route runs; same-origin and
    # header-less clients (rigs, curl) go through
    body = {"name": "x", **SHORT, "drifts_ma_s": [0.0], "queue": False}
    for hdr in ({"origin": "http://evil.example"}, {"referer": "http://evil.example/page"},
                {"origin": "null"}):  # fmt: skip
        r = client.post("/api/v1/campaigns", json=body, headers=hdr)
        assert r.status_code == 403 and "header.origin" in r.json()["detail"], hdr
        assert client.post("/campaigns/1/cancel", headers=hdr).status_code == 403
    assert client.get("/api/v1/campaigns").json()["total"] == 0
    same = client.post("/api/v1/campaigns", json=body, headers={"origin": "http://testserver"})
    assert same.status_code == 201
    assert client.post("/api/v1/campaigns", json=body).status_code == 201
    settings = get_settings(data_dir=tmp_path / "d2", allowed_hosts="cell-a.lab", host="0.0.0.0")
    assert settings.allowed_host_list == ["cell-a.lab"]
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True), base_url="http://cell-a.lab") as c:
        sign_in(c)
        assert c.get("/api/v1/health").status_code == 200
        assert c.get("/api/v1/health", headers={"host": "127.0.0.1:8000"}).status_code == 400


#: page routes that name a row (the API's come from its OpenAPI document)
PAGE_ROUTES = (
    ("GET", "/campaigns/{campaign_id}"),
    ("GET", "/campaigns/{campaign_id}/summary"),
    ("GET", "/campaigns/{campaign_id}/allowable-drift"),
    ("GET", "/campaigns/{campaign_id}/allowable-drift/breach"),
    ("POST", "/campaigns/{campaign_id}/allowable-drift/breach"),
    ("GET", "/campaigns/{campaign_id}/mismatch"),
    ("GET", "/devices/{device_id}"),
    ("GET", "/models/{model_id}"),
    ("GET", "/runs/{run_id}"),
    ("GET", "/runs/{run_id}/mismatch"),
    ("POST", "/campaigns/{campaign_id}/cancel"),
    ("POST", "/campaigns/{campaign_id}/requeue"),
    ("POST", "/campaigns/{campaign_id}/mismatch"),
    ("POST", "/campaigns/{campaign_id}/allowable-drift/compute"),
    ("POST", "/devices/{device_id}/calibrations"),
    ("POST", "/runs/{run_id}/cancel"),
    ("POST", "/runs/{run_id}/requeue"),
    ("POST", "/runs/{run_id}/mismatch"),
)


def test_ids_and_offsets_beyond_64_bits_are_not_found_or_invalid(client: TestClient) -> None:
    """Every route that names a row by id answers 404 (or 405/409/422), never 500, for an id
    of 2⁶⁴; offsets and page numbers that large are 422."""
    import re

    big = str(2**64)
    routes = [
        (method.upper(), path)
        for path, item in client.get("/openapi.json").json()["paths"].items()
        if "{" in path
        for method in item
        if method in ("get", "post")
    ]
    assert len(routes) >= 25
    for method, path in [*routes, *PAGE_ROUTES]:
        url = re.sub(r"\{(\w+)\}", lambda m: big if m[1].endswith("_id") else "x", path)
        r = client.request(method, url)
        assert r.status_code in (404, 405, 409, 422), (method, url, r.status_code, r.text)
    for url in ("/api/v1/runs", "/api/v1/campaigns", "/api/v1/devices", "/api/v1/models"):
        _problem(client.get(f"{url}?offset={big}"), 422, "query.offset")
    assert client.get(f"/campaigns?page={big}").status_code == 422


def test_campaign_create_list_get_and_bad_input(client: TestClient) -> None:
    unqueued = {"name": "c", **SHORT, "drifts_ma_s": [0.0], "queue": False}
    r = client.post("/api/v1/campaigns", json=unqueued)
    assert r.status_code == 201 and r.json()["status"] == "created"
    cid = r.json()["id"]
    assert r.headers["location"] == f"/api/v1/campaigns/{cid}"
    assert client.get(r.headers["location"]).json()["name"] == "c"
    # status filters take the known values only
    assert client.get("/api/v1/campaigns?status=created").json()["total"] == 1
    assert client.get("/api/v1/campaigns?status=done").json()["total"] == 0
    _problem(client.get("/api/v1/campaigns?status=bogus"), 422, "query.status")
    assert client.get(f"/api/v1/campaigns/{cid}/runs?status=queued").json()["total"] == 1
    _problem(client.get(f"/api/v1/campaigns/{cid}/runs?status=finished"), 422, "query.status")
    assert client.get("/api/v1/runs?status=queued").json()["total"] == 1
    _problem(client.get("/api/v1/runs?status=bogus"), 422, "query.status")
    page = client.get("/api/v1/campaigns?limit=1&offset=0").json()
    assert page["total"] == 1 and page["limit"] == 1 and len(page["items"]) == 1
    assert client.get(f"/api/v1/campaigns/{cid}/progress").json()["counts"]["queued"] == 1
    _problem(client.post("/api/v1/campaigns", json={"name": ""}), 422, "body.name")
    bad_speed = {"name": "x", **SHORT, "speeds_deg_s": [500.0]}
    _problem(client.post("/api/v1/campaigns", json=bad_speed), 422, "body.speeds_deg_s")
    bad_region = {"name": "x", **SHORT, "body_region": "elbowx"}
    _problem(client.post("/api/v1/campaigns", json=bad_region), 422, "body.body_region")
    no_model = {"name": "x", **SHORT, "compensation": [True]}
    _problem(client.post("/api/v1/campaigns", json=no_model), 422, "body.model_id")
    bad_dev = {"name": "x", **SHORT, "robot_device_id": 99}
    _problem(client.post("/api/v1/campaigns", json=bad_dev), 422, "body.robot_device_id")
    _problem(client.post("/api/v1/campaigns", json={"name": "x", "bogus": 1}), 422, "body.bogus")
    flood = {"name": "x", **SHORT, "speeds_deg_s": [4.0] * 50, "drifts_ma_s": [0.0] * 50}
    before = client.get("/api/v1/runs").json()["total"]
    r = client.post("/api/v1/campaigns", json={**flood, "repetitions": 50, "queue": False})
    assert "at most 2000" in _problem(r, 422, "body.repetitions")["detail"]
    assert client.get("/api/v1/runs").json()["total"] == before
    _problem(client.get("/api/v1/campaigns?limit=0"), 422, "query.limit")
    _problem(client.get("/api/v1/campaigns/999"), 404)
    # without "queue" a campaign is queued at once, as the web form does (here: run to done)
    queued = client.post("/api/v1/campaigns", json={"name": "q", **SHORT, "drifts_ma_s": [0.0]})
    assert queued.status_code == 201 and queued.json()["status"] != "created"
    assert client.get(f"/api/v1/campaigns/{queued.json()['id']}").json()["status"] == "done"


def test_queue_to_done_with_verified_series(client: TestClient) -> None:
    campaign = _done_campaign(client)
    cid = campaign["id"]
    prog = client.get(f"/api/v1/campaigns/{cid}/progress").json()
    assert prog["counts"]["done"] == 2 and prog["fraction_done"] == 1.0 and not prog["active"]
    _problem(client.post(f"/api/v1/campaigns/{cid}/queue"), 409)
    runs = _runs(client, cid)
    assert all(r["status"] == "done" and r["metrics"] and r["verdict"] for r in runs)
    rid = runs[0]["id"]
    assert client.get(f"/api/v1/runs/{rid}").json()["id"] == rid
    assert client.get(f"/api/v1/runs?campaign_id={cid}").json()["total"] == 2
    channels = {s["channel"]: s for s in client.get(f"/api/v1/runs/{rid}/series").json()}
    assert channels["robot.actual_q_0"]["rate_hz"] == pytest.approx(100.0)
    assert channels["sensor.raw"]["rate_hz"] == pytest.approx(250.0)
    for name in ("robot.actual_q_0", "sensor.raw", "controller.current_meas_a"):
        info = channels[name]
        csv = client.get(f"/api/v1/runs/{rid}/series/{name}.csv").text.splitlines()[1:]
        values = np.array([float(line.split(",")[1]) for line in csv])
        dtype = np.int64 if info["dtype"] == "int64" else np.float64
        raw = values.astype(dtype).tobytes()
        assert hashlib.sha256(raw).hexdigest() == info["sha256"]
    verdict = client.get(f"/api/v1/runs/{rid}/verdict").json()["verdict"]
    assert verdict["label"] in ("pass", "fail") and "quasi_static_margin_n" in verdict
    table = client.get(f"/api/v1/campaigns/{cid}/verdicts").json()["conditions"]
    assert {row["drift_ma_s"] for row in table} == {0.0, 60.0}
    _problem(client.get(f"/api/v1/runs/{rid}/series/nope"), 404)
    _problem(client.get("/api/v1/runs/999/verdict"), 404)


def test_series_downsampling_respects_budget_and_range(client: TestClient) -> None:
    rid = _runs(client, _done_campaign(client)["id"])[0]["id"]
    url = f"/api/v1/runs/{rid}/series/derived.force_n"
    full = client.get(url, params={"max_points": 100_000}).json()
    assert not full["downsampled"] and full["n_points"] == full["n_samples"]
    small = client.get(url, params={"max_points": 100}).json()
    assert small["n_points"] <= 100 and small["downsampled"]
    assert max(v for v in small["values"] if v is not None) == pytest.approx(
        max(v for v in full["values"] if v is not None)
    )
    part = client.get(url, params={"max_points": 50, "t0_s": 1.0, "t1_s": 2.0}).json()
    assert part["n_points"] <= 50 and min(part["t_s"]) >= 1.0 and max(part["t_s"]) <= 2.0
    assert part["n_in_range"] == 251
    _problem(client.get(url, params={"max_points": 1}), 422, "query.max_points")
    _problem(client.get(url, params={"t0_s": 2.0, "t1_s": 1.0}), 422, "query.t1_s")
    vpred = client.get(f"/api/v1/runs/{rid}/series/controller.v_pred_deg_s").json()
    assert vpred["n_points"] == 0  # compensation off: NaN everywhere → nothing to draw


def test_bundle_download_upload_round_trip_and_errors(client: TestClient) -> None:
    cid = _done_campaign(client)["id"]
    rid = _runs(client, cid)[0]["id"]
    z = client.get(f"/api/v1/runs/{rid}/bundle.zip")
    assert z.status_code == 200 and z.headers["content-type"] == "application/zip"
    up = client.post("/api/v1/bundles", files={"file": ("run.zip", z.content, "application/zip")})
    assert up.status_code == 201, up.text
    new = up.json()["runs"][0]
    assert new["status"] == "done" and new["metrics"]["steady_state_force_n"] is not None
    assert up.json()["campaign"]["preset"] == "upload"
    again = client.get(f"/api/v1/runs/{new['id']}/bundle.zip")
    assert again.content == z.content
    case = client.get(f"/api/v1/campaigns/{cid}/bundle.zip")
    assert len(zipfile.ZipFile(io.BytesIO(case.content)).namelist()) == 8

    # corrupt one cell of robot.csv: 422 naming file, line and column; nothing stored
    src = zipfile.ZipFile(io.BytesIO(z.content))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as out:
        for name in src.namelist():
            data = src.read(name)
            if name.endswith("robot.csv"):
                lines = data.decode().split("\n")
                cells = lines[5].split(" ")
                cells[7] = "abc"
                lines[5] = " ".join(cells)
                data = "\n".join(lines).encode()
            out.writestr(name, data)
    before = client.get("/api/v1/runs").json()["total"]
    bad = client.post(
        "/api/v1/bundles",
        files={"file": ("bad.zip", buf.getvalue(), "application/zip")},
        data={"campaign_id": str(cid)},
    )
    body = _problem(bad, 422, "robot.csv")
    assert body["line"] == 6 and body["column"] == "actual_qd_0"
    assert client.get("/api/v1/runs").json()["total"] == before
    _problem(client.post("/api/v1/bundles", files={"file": ("x.txt", b"hi", "text/plain")}), 422)
    _problem(
        client.post(
            "/api/v1/bundles",
            files={"file": ("r.zip", z.content, "application/zip")},
            data={"campaign_id": "999"},
        ),
        422,
        "body.campaign_id",
    )
    _problem(client.post("/api/v1/bundles"), 422, "body.file")
    # recordings from elsewhere never join a campaign DriftGuard ran (its mean force and
    # verdicts are evidence); they may join an imported one
    forged = client.post(
        "/api/v1/bundles",
        files={"file": ("r.zip", z.content, "application/zip")},
        data={"campaign_id": str(cid)},
    )
    assert "was run by DriftGuard" in _problem(forged, 422, "body.campaign_id")["detail"]
    assert client.get("/api/v1/runs").json()["total"] == before
    joined = client.post(
        "/api/v1/bundles",
        files={"file": ("r.zip", z.content, "application/zip")},
        data={"campaign_id": str(up.json()["campaign"]["id"])},
    )
    assert joined.status_code == 201 and joined.json()["campaign"]["preset"] == "upload"


def test_devices_calibrations_and_csv_upload(client: TestClient) -> None:
    dev = _sim_sensor(client)
    robot = client.post(
        "/api/v1/devices", json={"kind": "robot", "name": "ur", "backend": "sim"}
    ).json()
    assert client.get(f"/api/v1/devices/{dev['id']}").json()["name"] == "arm"
    assert client.get("/api/v1/devices?kind=sensor").json()["total"] == 1
    _problem(client.post("/api/v1/devices", json={"kind": "lamp", "name": "x"}), 422, "body.kind")
    cal = {
        "name": "paper",
        "force_slope": 0.00052,
        "force_intercept": 20.56,
        "deformation_slope": 3.67e-5,
        "deformation_intercept": 11.13,
    }
    r = client.post(f"/api/v1/devices/{dev['id']}/calibrations", json=cal)
    assert r.status_code == 201 and r.json()["force_r2"] is None
    _problem(client.post(f"/api/v1/devices/{robot['id']}/calibrations", json=cal), 422)
    csv = "delta_counts,force_n,deformation_mm\n0,0,0\n19000,10,2\n38000,20,4.1\n57000,30,6\n"
    up = _upload_calibration(client, dev["id"], "indent.csv", csv.encode(), date="2024-05-01")
    assert up.status_code == 201, up.text
    assert up.json()["force_r2"] == pytest.approx(1.0) and up.json()["date"] == "2024-05-01"
    cid = up.json()["id"]
    assert client.get(f"/api/v1/calibrations/{cid}").json()["name"] == "indent"
    assert client.get(f"/api/v1/devices/{dev['id']}/calibrations").json()["total"] == 2
    bad = "delta_counts,force_n,deformation_mm\n0,0,0\n1,x,2\n2,2,3\n"
    body = _problem(_upload_calibration(client, dev["id"], "bad.csv", bad.encode()), 422, "bad.csv")
    assert body["line"] == 3 and body["column"] == "force_n"
    # a campaign on this sensor (two calibrations now) must name the one it uses
    body = {"name": "s", **SHORT, "drifts_ma_s": [0.0], "sensor_device_id": dev["id"]}
    _problem(client.post("/api/v1/campaigns", json=body), 422, "calibration_id")
    c = client.post("/api/v1/campaigns", json={**body, "calibration_id": cid}).json()
    run = _runs(client, c["id"])[0]
    assert run["conditions"]["calibration"]["calibration_id"] == cid


@pytest.mark.parametrize(
    ("field", "value"),
    [("force_slope", 0.0), ("force_slope", -0.00052), ("force_slope", 0.5),
     ("deformation_slope", 0.0)],
)  # fmt: skip
def test_an_implausible_calibration_is_refused_naming_the_slope(
    client: TestClient, field: str, value: float
) -> None:
    """A force slope of 0 would store a 200 N collision as a pass at 0 N: refused, nothing
    stored, and a campaign on the sensor keeps its last plausible calibration."""
    dev = _sim_sensor(client)
    good = {
        "name": "paper",
        "force_slope": 0.00052,
        "force_intercept": 20.56,
        "deformation_slope": 3.67e-5,
        "deformation_intercept": 11.13,
    }
    assert client.post(f"/api/v1/devices/{dev['id']}/calibrations", json=good).status_code == 201
    body = _problem(
        client.post(
            f"/api/v1/devices/{dev['id']}/calibrations", json={**good, field: value, "name": "x"}
        ),
        422,
        field,
    )
    assert body["field"] == f"body.{field}" and body["type"] == "/problems/implausible-calibration"
    listed = client.get(f"/api/v1/devices/{dev['id']}/calibrations").json()
    assert [c["name"] for c in listed["items"]] == ["paper"]


def test_an_uploaded_calibration_with_a_falling_force_line_is_refused(client: TestClient) -> None:
    dev = _sim_sensor(client)
    csv = "delta_counts,force_n,deformation_mm\n0,30,6\n19000,20,4\n38000,10,2\n57000,0,0\n"
    up = _upload_calibration(client, dev["id"], "falling.csv", csv.encode())
    body = _problem(up, 422, "force_slope")
    assert "accepted" in body["detail"]
    assert client.get(f"/api/v1/devices/{dev['id']}/calibrations").json()["total"] == 0


def test_hostile_uploads_get_a_clean_422(client: TestClient, tmp_path: Path) -> None:
    """A non-UTF-8 calibration CSV names its line; a file named '..' is just a name; a bundle
    whose entry leaves the archive is refused naming the upload, never a server path."""
    dev = _sim_sensor(client)
    latin = "delta_counts,force_n,deformation_mm\n0,0,0\n19000,10,2\n1,\xb5,2\n".encode("latin-1")
    body = _problem(_upload_calibration(client, dev["id"], "cal.csv", latin), 422)
    assert body["line"] == 4 and "UTF-8" in body["detail"]
    good = b"delta_counts,force_n,deformation_mm\n0,0,0\n19000,10,2\n38000,20,4.1\n"
    assert _upload_calibration(client, dev["id"], "..", good).status_code == 201
    z = tmp_path / "evil.zip"
    with zipfile.ZipFile(z, "w") as out:
        out.writestr("../run.json", b"{}")
    up = client.post("/api/v1/bundles", files={"file": ("evil.zip", z.read_bytes(), "x/zip")})
    body = _problem(up, 422)
    assert "outside the archive" in body["detail"] and "evil.zip" in body["detail"]
    assert "/tmp" not in body["detail"]


def test_a_server_error_names_a_request_id_not_the_exception(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A 500 body carries no exception text or server path; the log has both under its id."""
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    app = create_app(settings, immediate_queue=True)

    @app.get("/api/v1/_boom")
    def boom() -> None:
        raise RuntimeError("cannot open /srv/driftguard/secret.db")

    with TestClient(app, raise_server_exceptions=False) as c, caplog.at_level("ERROR"):
        sign_in(c)
        body = _problem(c.get("/api/v1/_boom"), 500)
    assert "secret" not in body["detail"] and "RuntimeError" not in body["detail"]
    assert body["request_id"] in body["detail"]
    logged = [r for r in caplog.records if body["request_id"] in r.getMessage()]
    assert logged and "secret.db" in str(logged[0].exc_info[1])


def test_reports_are_pdfs(client: TestClient) -> None:
    cid = _done_campaign(client)["id"]
    rid = _runs(client, cid)[0]["id"]
    for url in (f"/api/v1/campaigns/{cid}/report.pdf", f"/api/v1/runs/{rid}/report.pdf"):
        r = client.get(url)
        assert r.status_code == 200 and r.headers["content-type"] == "application/pdf"
        assert r.content.startswith(b"%PDF-")
    _problem(client.get("/api/v1/runs/999/report.pdf"), 404)


def test_paper_replication_preset_models_and_allowable_drift(client: TestClient) -> None:
    body = {
        "name": "paper-mini",
        "preset": "paper-replication",
        "calibration_speeds_deg_s": [6.0, 8.0],
        "evaluation_speed_deg_s": 8.0,
        "drifts_ma_s": [0.0, 60.0, 120.0],
        "repetitions": 1,
        "hold_s": 1.0,
        "training": {"hidden_units": 4, "max_iter": 20, "cv_folds": 2},
        "gain_grid_kp": [0.05],
        "gain_grid_ki": [0.0],
        "queue": True,
    }
    c = client.post("/api/v1/campaigns", json=body).json()
    assert c["status"] == "done" and c["model_id"] is not None
    assert client.get(f"/api/v1/campaigns/{c['id']}/progress").json()["counts"]["done"] == 8
    model = client.get(f"/api/v1/models/{c['model_id']}").json()
    assert model["training_campaign_id"] == c["id"] and model["cv_r2"] is not None
    art = client.get(f"/api/v1/models/{c['model_id']}/artefact")
    assert hashlib.sha256(art.content).hexdigest() == model["sha256"]
    assert client.get("/api/v1/models").json()["total"] == 1
    comp = [r for r in _runs(client, c["id"]) if r["compensation"]]
    assert comp and all(r["status"] == "done" for r in comp)
    # calibration runs are labelled as training data on the web, with the reason they may fail
    calib = [r for r in _runs(client, c["id"]) if r["conditions"].get("phase") == "calibration"]
    fails = [r["id"] for r in calib if (r["verdict"] or {}).get("label") == "fail"]
    assert len(calib) == 2 and fails  # 8 °/s without compensation breaches 160 N on the twin
    page = client.get(f"/campaigns/{c['id']}").text
    assert page.count("training run, not counted") == sum(1 for r in calib if r["verdict"])
    note = page[page.index('id="calibration-fail-note"') :]
    note = note[: note.index("</p>")]
    assert all(str(i) in note for i in fails) and "only the evaluation runs" in note
    run_page = client.get(f"/runs/{fails[0]}").text
    assert 'id="calibration-run-note"' in run_page
    ev = next(r for r in _runs(client, c["id"]) if r["conditions"].get("phase") != "calibration")
    assert 'id="calibration-run-note"' not in client.get(f"/runs/{ev['id']}").text
    drift = client.get(f"/api/v1/campaigns/{c['id']}/allowable-drift").json()
    assert drift["n_points"] == 3 and "conservative_cumulative_drift_a" in drift
    r = client.post("/api/v1/models", json={"campaign_id": c["id"], "name": "again"})
    assert r.status_code == 202
    assert client.get("/api/v1/models").json()["total"] == 2
    _problem(client.post("/api/v1/models", json={"campaign_id": 999, "name": "x"}), 422)
    _problem(client.get("/api/v1/models/999"), 404)


def test_repository_untouched_by_handlers_smoke(client: TestClient, tmp_path: Path) -> None:
    """The app's sessions come from its own engine on the temp file, not the user's database."""
    runtime = client.app.state.runtime  # type: ignore[attr-defined]
    assert str(tmp_path) in runtime.settings.database_url
    with runtime.session_factory() as s:
        assert repo.list_campaigns(s).total == 0


def test_the_verdict_table_exports_as_csv(client: TestClient) -> None:
    import csv
    import io

    c = _done_campaign(client)
    runs = _runs(client, c["id"])
    r = client.get(f"/api/v1/campaigns/{c['id']}/verdicts.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == len(runs)
    by_id = {int(row["run_id"]): row for row in rows}
    for run in runs:
        row, v = by_id[run["id"]], run["verdict"]
        assert row["verdict"] == v["label"] and row["status"] == run["status"]
        assert float(row["quasi_static_force_n"]) == pytest.approx(v["quasi_static_force_n"])
        assert float(row["speed_deg_s"]) == run["speed_deg_s"]
        assert len(row["seal_sha256"]) == 64 and row["latest_attempt"] == "true"
    assert client.get("/api/v1/campaigns/999/verdicts.csv").status_code == 404
    page = client.get(f"/campaigns/{c['id']}/summary").text
    assert f'href="/api/v1/campaigns/{c["id"]}/verdicts.csv"' in page
    # the condition table too: the same rows and numbers as the JSON's
    assert f'href="/api/v1/campaigns/{c["id"]}/conditions.csv"' in page
    r = client.get(f"/api/v1/campaigns/{c['id']}/conditions.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    table = client.get(f"/api/v1/campaigns/{c['id']}/verdicts").json()["conditions"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == len(table) == 2
    for row, cond in zip(rows, table, strict=True):
        assert float(row["drift_ma_s"]) == cond["drift_ma_s"]
        assert float(row["force_mean_n"]) == cond["force_mean_n"]  # exact (repr)
        assert row["verdict"] == cond["verdict"] and row["compensation"] == "false"
        assert [int(x) for x in row["run_ids"].split()] == cond["run_ids"]
        assert list(row) == list(cond)  # every key of the JSON row, in its order
    assert client.get("/api/v1/campaigns/999/conditions.csv").status_code == 404


def test_the_papers_published_calibration_is_a_preset_a_sensor_can_take(client: TestClient):
    sensor = _sim_sensor(client)
    r = client.post(f"/api/v1/devices/{sensor['id']}/calibrations/presets/paper-2023-fig7")
    assert r.status_code == 201, r.text
    cal = r.json()
    assert cal["name"] == "paper-2023-fig7"
    assert cal["force_slope"] == 0.00052 and cal["force_intercept"] == 20.56
    assert cal["deformation_slope"] == 3.67e-5 and cal["deformation_intercept"] == 11.13
    assert "Fig. 10" in cal["source"]  # the known inconsistency travels with it
    listed = client.get(f"/api/v1/devices/{sensor['id']}/calibrations").json()["items"]
    assert [c["id"] for c in listed] == [cal["id"]]
    bad = client.post(f"/api/v1/devices/{sensor['id']}/calibrations/presets/nonsense")
    _problem(bad, 422, "preset")
    robot = client.post(
        "/api/v1/devices", json={"kind": "robot", "name": "r", "backend": "sim"}
    ).json()
    _problem(
        client.post(f"/api/v1/devices/{robot['id']}/calibrations/presets/paper-2023-fig7"),
        422,
        "not a sensor",
    )
    assert client.get(f"/api/v1/devices/{robot['id']}/calibrations").json()["total"] == 0


def test_a_malformed_multipart_body_is_a_422_naming_the_body(client: TestClient) -> None:
    """Found by the stateful fuzzing: a part without headers was Starlette's bare 400."""
    sensor = _sim_sensor(client)
    r = client.post(
        f"/api/v1/devices/{sensor['id']}/calibrations/upload",
        content=b"--xyz\r\n#n\\--xyz--\r\n",
        headers={"Content-Type": "multipart/form-data; boundary=xyz"},
    )
    body = _problem(r, 422, "body:")
    assert body["type"] == "/problems/invalid-body"
    assert client.get(f"/api/v1/devices/{sensor['id']}/calibrations").json()["total"] == 0


def test_every_timestamp_has_an_iso_8601_utc_companion(client: TestClient) -> None:
    """Each ``*_at`` float (Unix s) of a JSON record sits beside ``*_at_utc``: the same
    instant as ISO 8601 with its UTC offset; the OpenAPI schema lists the companions too."""
    from datetime import datetime

    campaign = _done_campaign(client)
    run = _runs(client, campaign["id"])[0]
    note = client.post(f"/api/v1/runs/{run['id']}/notes", json={"text": "seen"}).json()
    audit = client.get("/api/v1/audit?limit=1").json()["items"][0]
    device = _sim_sensor(client)
    pairs = [
        (campaign, "created_at"),
        (campaign, "updated_at"),
        (run, "queued_at"),
        (run, "started_at"),
        (run, "finished_at"),
        (device, "created_at"),
        (note, "at_s"),
        (audit, "at"),
    ]
    for record, key in pairs:
        companion = key.removesuffix("_s") + "_utc" if key == "at_s" else key + "_utc"
        text = record[companion]
        assert text.endswith("+00:00"), (key, text)
        assert datetime.fromisoformat(text).timestamp() == pytest.approx(record[key], abs=1e-6)
    unqueued = client.post(
        "/api/v1/campaigns", json={"name": "u", **SHORT, "drifts_ma_s": [0.0], "queue": False}
    ).json()
    idle = _runs(client, unqueued["id"])[0]
    assert idle["started_at"] is None and idle["started_at_utc"] is None
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    for name, schema in schemas.items():
        props = schema.get("properties", {})
        for key in props:
            if key.endswith("_at"):
                assert key + "_utc" in props, f"{name}.{key} has no ISO 8601 companion"


def test_plotly_is_the_basic_bundle_sent_brotli_or_gzip_with_an_etag(client: TestClient) -> None:
    """/vendor/plotly.min.js is plotly.js's basic partial bundle (1.2 MB, the same plotly.js
    version as the installed plotly package's full one, which /vendor/plotly-full.min.js
    serves): brotli to a browser that accepts it, else gzip, else plain, and a revalidation
    with its ETag is a 304 without a body."""
    import gzip
    import re
    from importlib.resources import files

    import brotli

    from app.web.app import STATIC_DIR

    raw = (STATIC_DIR / "vendor" / "plotly-basic.min.js").read_bytes()
    full = (files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    version = re.compile(rb"plotly\.js[^\n]* v(\d+\.\d+\.\d+)")
    assert version.search(raw[:200]).group(1) == version.search(full[:200]).group(1)
    assert len(raw) < 0.3 * len(full)
    stream = client.stream  # the raw bytes on the wire, not httpx's decoded ones

    def wire(path: str, accept: str) -> tuple[bytes, dict]:
        with stream("GET", path, headers={"Accept-Encoding": accept}) as r:
            return b"".join(r.iter_raw()), dict(r.headers)

    br, headers = wire("/vendor/plotly.min.js", "gzip, deflate, br")
    assert headers["content-encoding"] == "br" and headers["vary"] == "Accept-Encoding"
    assert brotli.decompress(br) == raw and len(br) < 0.35 * len(raw)
    gz, gz_headers = wire("/vendor/plotly.min.js", "gzip")
    assert gz_headers["content-encoding"] == "gzip" and gzip.decompress(gz) == raw
    assert len(br) < len(gz)
    plain, plain_headers = wire("/vendor/plotly.min.js", "identity")
    assert plain == raw and "content-encoding" not in plain_headers
    assert len({headers["etag"], gz_headers["etag"], plain_headers["etag"]}) == 3
    refused = client.get("/vendor/plotly.min.js", headers={"Accept-Encoding": "gzip;q=0"})
    assert "content-encoding" not in refused.headers
    again = client.get("/vendor/plotly.min.js", headers={"If-None-Match": headers["etag"]})
    assert again.status_code == 304 and again.content == b""
    # odd headers never fail the request
    for header, coding in (("gzip;q=abc", None), ("*;q=1, gzip;q=0, br;q=0", None),
                           ("*", "br"), ("br;q=0, gzip;q=0.5", "gzip"),
                           ("br, gzip;q=0.5", "br")):  # fmt: skip
        got = client.get("/vendor/plotly.min.js", headers={"Accept-Encoding": header})
        assert got.status_code == 200 and got.headers.get("content-encoding") == coding, header
    star = client.get("/vendor/plotly.min.js", headers={"If-None-Match": "*"})
    assert star.status_code == 304
    whole, _ = wire("/vendor/plotly-full.min.js", "br")
    assert brotli.decompress(whole) == full
