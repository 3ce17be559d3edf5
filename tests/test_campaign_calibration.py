"""A campaign names the calibration it converts counts with: no silent "newest" (#12 item 2)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.core.calibration import (
    PAPER_DEFORMATION_SLOPE_MM_PER_COUNT,
    PAPER_FORCE_SLOPE_N_PER_COUNT,
)
from app.settings import get_settings
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

SHORT = {
    "preset": "custom",
    "speeds_deg_s": [8.0],
    "drifts_ma_s": [0.0],
    "hold_s": 1.0,
    "repetitions": 1,
    "queue": False,
}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        sign_in(c)
        yield c


def _sensor(c: TestClient, name: str) -> int:
    r = c.post("/api/v1/devices", json={"kind": "sensor", "name": name, "backend": "sim"})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _calibration(c: TestClient, device_id: int, name: str, scale: float = 1.0) -> int:
    body = {
        "name": name,
        "force_slope": PAPER_FORCE_SLOPE_N_PER_COUNT * scale,
        "force_intercept": 0.0,
        "deformation_slope": PAPER_DEFORMATION_SLOPE_MM_PER_COUNT,
        "deformation_intercept": 0.0,
    }
    r = c.post(f"/api/v1/devices/{device_id}/calibrations", json=body)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _conditions(c: TestClient, campaign_id: int) -> list[dict]:
    runs = c.get(f"/api/v1/campaigns/{campaign_id}/runs").json()["items"]
    assert runs
    return [r["conditions"] for r in runs]


def test_a_sensor_with_several_calibrations_must_be_told_which(client):
    s = _sensor(client, "arm")
    old = _calibration(client, s, "march")
    new = _calibration(client, s, "april", scale=1.5)  # newer: never taken silently
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "x", "sensor_device_id": s})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "calibration_id" in detail and str(old) in detail and str(new) in detail
    assert client.get("/api/v1/campaigns").json()["total"] == 0  # nothing half-made
    body = {**SHORT, "name": "named", "sensor_device_id": s, "calibration_id": old}
    r = client.post("/api/v1/campaigns", json=body)
    assert r.status_code == 201, r.text
    for cond in _conditions(client, r.json()["id"]):
        assert cond["calibration"]["calibration_id"] == old
        assert cond["calibration"]["force_fit"][0] == pytest.approx(PAPER_FORCE_SLOPE_N_PER_COUNT)


def test_a_calibration_must_belong_to_the_campaigns_sensor(client):
    a, b = _sensor(client, "a"), _sensor(client, "b")
    cal_b = _calibration(client, b, "b-cal")
    body = {**SHORT, "name": "x", "sensor_device_id": a, "calibration_id": cal_b}
    r = client.post("/api/v1/campaigns", json=body)
    assert r.status_code == 422 and f"belongs to device {b}" in r.json()["detail"]
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "x", "calibration_id": cal_b})
    assert r.status_code == 422 and "sensor_device_id" in r.json()["detail"]
    r = client.post(
        "/api/v1/campaigns",
        json={**SHORT, "name": "x", "sensor_device_id": b, "calibration_id": 999},
    )
    assert r.status_code == 422 and "does not exist" in r.json()["detail"]
    # the only calibration of a sensor needs no naming
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "only", "sensor_device_id": b})
    assert r.status_code == 201, r.text
    assert all(
        c["calibration"]["calibration_id"] == cal_b for c in _conditions(client, r.json()["id"])
    )


def test_the_campaign_form_offers_each_sensors_calibrations(client):
    s = _sensor(client, "lab arm")
    _calibration(client, s, "march")
    _calibration(client, s, "april")
    page = client.get("/campaigns/new").text
    assert 'name="calibration_id"' in page and 'optgroup label="lab arm (sim)"' in page
    assert "march · calibration" in page and "april · calibration" in page
