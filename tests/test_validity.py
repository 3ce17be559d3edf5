"""Test validity before any verdict (issue #10, items 1, 5, 6): twin runs for every invalid
reason, checked on the recording and shown as ``invalid`` — never pass — on every surface (API
JSON, run page HTML, run and campaign PDF text, campaign summaries)."""

from __future__ import annotations

import dataclasses
import io
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pypdf
import pytest
from fastapi.testclient import TestClient

from app.analysis.iso15066 import LIMIT_TABLE
from app.analysis.scoring import score_recording
from app.analysis.validity import (
    CONTACT_THRESHOLD_N,
    check_validity,
    verdict_label,
    verdict_view,
)
from app.bundles.convert import recording_to_bundle
from app.bundles.format import write_case
from app.core.calibration import PAPER_PRESET
from app.core.params import PlantParams, twin_device_calibration
from app.core.physics import FDC2214_MAX_COUNTS
from app.core.recording import RunRecording
from app.core.twin import Conditions, simulate
from app.settings import get_settings
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

REASONS = (
    "no_contact",
    "no_stop",
    "stopped_otherwise",
    "hold_too_short",
    "sensor_stalled",
    "sensor_saturated",
    "drift_mismatch",
)


def _cut(rec: RunRecording, t_end_s: float) -> RunRecording:
    """The run as if it had ended at ``t_end_s`` (the duration cut)."""
    k = rec.t_s <= t_end_s
    ks = rec.sensor_t_s <= t_end_s
    return dataclasses.replace(
        rec,
        t_s=rec.t_s[k],
        q_rad=rec.q_rad[k],
        qd_rad_s=rec.qd_rad_s[k],
        current_raw_a=rec.current_raw_a[k],
        current_meas_a=rec.current_meas_a[k],
        current_filt_a=rec.current_filt_a[k],
        v_pred_rad_s=rec.v_pred_rad_s[k],
        v_cmd_rad_s=rec.v_cmd_rad_s[k],
        sensor_t_s=rec.sensor_t_s[ks],
        sensor_raw=rec.sensor_raw[ks],
        stop_time_s=rec.stop_time_s if rec.stop_time_s <= t_end_s else float("nan"),
        force_true_n=None,
        conditions=dict(rec.conditions),
    )


@pytest.fixture(scope="module")
def twin_runs() -> dict[str, tuple[RunRecording, dict]]:
    """One batch of twin runs (4 °/s, 8 s): baseline, q_c beyond the travel, stop threshold
    at 20 A (the run ends first), 60 mA/s drift, sensor baseline just below the 28-bit cap;
    plus runs derived from them. Values: (recording, extra score_recording keywords)."""
    n = 5
    plant = PlantParams().broadcast(n)
    plant = dataclasses.replace(
        plant,
        contact_angle_rad=np.array([10.0, 80.0, 10.0, 10.0, 10.0]) * np.pi / 180,
        sensor_baseline_counts=np.array([4e7, 4e7, 4e7, 4e7, FDC2214_MAX_COUNTS - 60_000.0]),
    )
    cond = Conditions.paper_units(
        [4.0] * n,
        [0.0, 0.0, 0.0, 60.0, 0.0],
        duration_s=8.0,
        stop_threshold_a=np.array([1.75, 1.75, 20.0, 1.75, 1.75]),
    )
    batch = simulate(plant, cond, seed=3)
    base = batch.run(0)
    assert np.isfinite(base.stop_time_s)
    stalled_raw = base.sensor_raw.copy()
    k = int(np.searchsorted(base.sensor_t_s, 4.0))
    stalled_raw[k:] = stalled_raw[k]
    drifted = batch.run(3)
    # 60 mA/s applied, 30 mA/s commanded (its own condition, with no valid run in it)
    lying = dataclasses.replace(drifted, conditions={**drifted.conditions, "drift_a_per_s": 0.03})
    return {
        "valid": (base, {}),
        "no_contact": (batch.run(1), {}),
        "no_stop": (_cut(batch.run(2), 3.0), {}),  # before the 20 A stop (3.08 s)
        "stopped_otherwise": (base, {"stop_reason": "max_duration"}),
        "hold_too_short": (_cut(base, base.stop_time_s + 0.2), {}),
        "sensor_stalled": (dataclasses.replace(base, sensor_raw=stalled_raw), {}),
        "sensor_saturated": (batch.run(4), {}),
        "drift_mismatch": (lying, {}),
    }


# --- the domain check ------------------------------------------------------------------------


@pytest.mark.parametrize("reason", ("valid", *REASONS))
def test_each_twin_run_gets_its_reason(twin_runs, reason: str) -> None:
    rec, kw = twin_runs[reason]
    scored = score_recording(rec, body_region=None, **kw)
    v, validity = scored["verdict"], scored["validity"]
    ids = [r["id"] for r in validity["reasons"]]
    if reason == "valid":
        assert validity["valid"] and ids == [] and v["label"] == "pass" and v["passed"] is True
        return
    assert reason in ids, (reason, ids)
    assert validity["valid"] is False
    assert v["label"] == "invalid" and v["passed"] is None
    assert v["validity"] == validity
    for r in validity["reasons"]:
        assert r["message"] and isinstance(r["details"], dict)


def test_primary_reasons_are_not_confused(twin_runs) -> None:
    """The baseline-derived faults name their own fault and not the others'."""
    for reason in ("no_stop", "hold_too_short", "sensor_stalled", "drift_mismatch"):
        rec, kw = twin_runs[reason]
        ids = {r["id"] for r in score_recording(rec, body_region=None, **kw)["validity"]["reasons"]}
        assert "no_contact" not in ids and "sensor_saturated" not in ids, (reason, ids)
    sat = score_recording(twin_runs["sensor_saturated"][0], body_region=None)["validity"]
    assert sat["reasons"][0]["id"] == "sensor_saturated"
    assert "sensor_stalled" not in {r["id"] for r in sat["reasons"]}  # clipped ≠ flat-lined


def test_thresholds_are_stated_and_small_slopes_pass() -> None:
    t = np.arange(0, 6, 0.01)
    st = np.arange(0, 6, 0.004)
    rng = np.random.default_rng(0)
    raw = (4e7 + 1900 * 40 * (st > 2) + rng.normal(0, 500, st.size)).astype(np.int64)
    force = (raw - raw[0]) / 1900
    common = dict(t_s=t, sensor_t_s=st, sensor_raw=raw, stop_time_s=2.5, force_range_n=(20, 60))
    ok = check_validity(force_n=force, **common)
    assert ok.valid, [r.message for r in ok.reasons]
    c = ok.criteria
    assert c["contact_threshold_n"] == CONTACT_THRESHOLD_N == 5.0
    assert c["hold_window_s"] == 1.0 and c["hold_max_slope_n_per_s"] == 1.0
    assert c["sensor_cap_counts"] == 2**28 - 1
    creeping = force + 3.0 * np.clip(st - 4.0, 0, None)  # 3 N/s over the last second
    bad = check_validity(force_n=creeping, **common)
    assert [r.id for r in bad.reasons] == ["hold_too_short"]
    assert bad.reasons[0].details["slope_n_per_s"] == pytest.approx(3.0, abs=0.3)
    tiny = check_validity(force_n=np.full(st.size, 4.9), **common)
    assert "no_contact" in {r.id for r in tiny.reasons}


def test_extrapolation_is_a_flag_with_how_far(twin_runs) -> None:
    rec, _ = twin_runs["valid"]
    scale = 175.0 / float(np.max(rec.force_n))  # as the 7 °/s calibration runs reach
    loud = dataclasses.replace(
        rec,
        sensor_raw=(rec.sensor_raw[0] + (rec.sensor_raw - rec.sensor_raw[0]) * scale).astype(
            np.int64
        ),
    )
    scored = score_recording(loud, body_region=None)
    validity = scored["validity"]
    assert validity["valid"] and scored["verdict"]["label"] in ("pass", "fail")
    (flag,) = validity["flags"]
    assert flag["id"] == "extrapolated"
    assert flag["details"]["fit_range_n"] == [20.0, 60.0]
    assert flag["details"]["max_over_fit_top"] == pytest.approx(175.0 / 60.0, rel=0.02)
    assert score_recording(rec, body_region=None)["validity"]["flags"] == []
    unknown = dataclasses.replace(rec, calibration=dataclasses.replace(PAPER_PRESET))
    (flag,) = score_recording(unknown, body_region=None)["validity"]["flags"]
    assert flag["id"] == "extrapolated" and flag["details"]["range_known"] is False


def test_every_verdict_names_the_limit_table_and_what_was_assessed(twin_runs) -> None:
    v = score_recording(twin_runs["valid"][0], body_region=None)["verdict"]
    assert v["limit_table"]["name"] == (
        "ISO/TS 15066:2016 Annex A values, as used by ISO 10218-2:2025"
    )
    assert v["limit_table"] == dict(LIMIT_TABLE) and v["limit_table"]["version"]
    assert v["assessed"]["pressure"] is False
    assert "pressure not assessed" in v["assessed"]["note"]


def test_a_legacy_verdict_without_validity_is_not_a_pass() -> None:
    old = {"label": "pass", "passed": True, "contact": False, "reasons": []}
    view = verdict_view(old, {"stopped": False, "peak_force_n": 0.3})
    assert view["label"] == "invalid" and view["passed"] is None
    assert [r["id"] for r in view["validity"]["reasons"]] == ["no_contact", "no_stop"]
    assert view["validity"]["checked"].startswith("partial")
    assert verdict_label({"label": "pass", "passed": True, "contact": True}, {}) == "pass"
    assert verdict_label(None) == ""


# --- deformation from contact ----------------------------------------------------------------


def test_deformation_is_zero_without_load_and_never_the_intercept() -> None:
    cal = twin_device_calibration()
    gain = 1.0 / cal.force_fit.slope
    assert cal.deformation_fit.intercept > 3.0  # the intercept the issue saw (3.4 mm)
    counts = gain * np.array([-2.0, 0.0, 1.0, 10.0, 20.0, 47.0, 60.0, 120.0])
    d = cal.deformation_mm(counts)
    assert d[0] == 0.0 and d[1] == 0.0
    at20 = float(cal.deformation_fit(gain * 20.0))
    assert d[2] == pytest.approx(at20 / 20.0) and d[3] == pytest.approx(at20 / 2.0)
    assert d[4:] == pytest.approx(cal.deformation_fit(counts[4:]))  # in range and above: the fit
    assert np.all(np.diff(d) >= 0)
    # a calibration without a recorded range: fit minus its value at zero force
    zero = PAPER_PRESET.force_fit.inverse(0.0)
    assert PAPER_PRESET.deformation_mm(zero) == pytest.approx(0.0, abs=1e-12)
    assert PAPER_PRESET.deformation_mm(zero + 1e4) == pytest.approx(3.67e-5 * 1e4)


def test_a_run_without_contact_has_zero_deformation(twin_runs) -> None:
    m = score_recording(twin_runs["no_contact"][0], body_region=None)["metrics"]
    assert m["steady_state_deformation_mm"] == 0.0
    m = score_recording(twin_runs["valid"][0], body_region=None)["metrics"]
    assert 7.0 < m["steady_state_deformation_mm"] < 10.0  # unchanged inside the fitted range


# --- every surface ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def uploaded(twin_runs, tmp_path_factory) -> Iterator[tuple[TestClient, dict[str, dict]]]:
    """The twin runs uploaded as one case through the REST API; yields the client and the
    stored runs by reason."""
    tmp = tmp_path_factory.mktemp("validity")
    bundles = []
    for name, (rec, kw) in twin_runs.items():
        b = recording_to_bundle(rec, name=name, body_region="lower_arm_wrist")
        if "stop_reason" in kw:  # as the run executor's bundle records it
            b = dataclasses.replace(
                b, meta=dataclasses.replace(b.meta, extra={"stop_reason": kw["stop_reason"]})
            )
        bundles.append(b)
    zpath = write_case(bundles, tmp / "case.zip")
    settings = get_settings(data_dir=tmp / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        up = client.post(
            "/api/v1/bundles",
            files={"file": ("case.zip", Path(zpath).read_bytes(), "application/zip")},
        )
        assert up.status_code == 201, up.text
        runs = up.json()["runs"]
        by_name = {r["conditions"]["bundle"]["name"]: r for r in runs}
        assert set(by_name) == set(twin_runs)
        yield client, by_name


def _pdf_text(client: TestClient, url: str) -> str:
    r = client.get(url)
    assert r.status_code == 200, r.text
    reader = pypdf.PdfReader(io.BytesIO(r.content))
    return "\n".join(page.extract_text() for page in reader.pages)


@pytest.mark.parametrize("reason", REASONS)
def test_invalid_on_every_run_surface(uploaded, reason: str) -> None:
    client, runs = uploaded
    rid = runs[reason]["id"]
    # API: the verdict endpoint, the run, the run list
    body = client.get(f"/api/v1/runs/{rid}/verdict").json()
    assert body["label"] == "invalid" and body["verdict"]["label"] == "invalid"
    assert body["validity"]["valid"] is False
    assert reason in [r["id"] for r in body["validity"]["reasons"]]
    assert body["verdict"]["passed"] is None
    assert body["limit_table"]["name"] == LIMIT_TABLE["name"]
    assert client.get(f"/api/v1/runs/{rid}").json()["verdict"]["label"] == "invalid"
    listed = client.get("/api/v1/runs", params={"limit": 100}).json()["items"]
    assert next(r for r in listed if r["id"] == rid)["verdict"]["label"] == "invalid"
    # run page
    page = client.get(f"/runs/{rid}").text
    assert "Verdict: INVALID" in page and f'data-reason="{reason}"' in page
    assert "Verdict: PASS" not in page and 'badge-ok">pass' not in page
    assert LIMIT_TABLE["name"] in page and "pressure not assessed" in page.lower()
    # run PDF
    text = _pdf_text(client, f"/api/v1/runs/{rid}/report.pdf")
    flat = re.sub(r"\s+", " ", text)
    assert "Verdict INVALID" in flat and reason in flat
    assert "Verdict PASS" not in flat and "Verdict FAIL" not in flat
    assert "PASS " not in flat.split("Results")[0]  # the cover's overall result
    assert LIMIT_TABLE["name"] in flat
    assert "NOT an ISO/PAS 5672 measuring device" in flat
    assert "pressure not assessed" in flat


def test_the_valid_run_passes_and_names_what_was_assessed(uploaded) -> None:
    client, runs = uploaded
    rid = runs["valid"]["id"]
    body = client.get(f"/api/v1/runs/{rid}/verdict").json()
    assert body["label"] == "pass" and body["validity"] == {
        **body["validity"],
        "valid": True,
        "reasons": [],
    }
    page = client.get(f"/runs/{rid}").text
    assert "Verdict: PASS" in page and LIMIT_TABLE["name"] in page
    flat = re.sub(r"\s+", " ", _pdf_text(client, f"/api/v1/runs/{rid}/report.pdf"))
    assert "Verdict PASS" in flat and "valid (contact, stop rule" in flat


def test_campaign_results_exclude_invalid_runs_and_say_how_many(uploaded) -> None:
    client, runs = uploaded
    cid = runs["valid"]["campaign_id"]
    invalid_ids = {runs[r]["id"] for r in REASONS}
    table = client.get(f"/api/v1/campaigns/{cid}/verdicts").json()
    assert table["n_invalid_excluded"] == len(REASONS)
    assert table["limit_table"]["name"] == LIMIT_TABLE["name"]
    excluded = sum(row["n_invalid_excluded"] for row in table["conditions"])
    assert excluded == len(REASONS)
    for row in table["conditions"]:
        assert not set(row["run_ids"]) & invalid_ids
        assert row["verdict"] in ("pass", "fail", "invalid")
        if row["n_runs"] == 0:
            assert row["verdict"] == "invalid" and row["force_mean_n"] is None
    empty = [row for row in table["conditions"] if row["n_runs"] == 0]
    assert [row["drift_ma_s"] for row in empty] == [30.0]  # the drift-mismatch run's condition
    labels = {r["run_id"]: r["verdict"]["label"] for r in table["runs"]}
    assert {labels[i] for i in invalid_ids} == {"invalid"}
    assert labels[runs["valid"]["id"]] == "pass"
    summary = client.get(f"/campaigns/{cid}/summary").text
    assert "invalid, excluded" in summary and f"({len(REASONS)} excluded)" in summary
    assert 'badge-warn">invalid' in summary  # the condition without a valid run
    progress = client.get(f"/campaigns/{cid}").text
    assert progress.count('badge-warn">invalid') >= len(REASONS)
    flat = re.sub(r"\s+", " ", _pdf_text(client, f"/api/v1/campaigns/{cid}/report.pdf"))
    assert f"{len(REASONS)} invalid run(s) excluded from the evaluation" in flat
    assert flat.count("INVALID") >= len(REASONS)
    for reason in REASONS:
        assert reason in flat


def test_the_measuring_device_statement_follows_its_record() -> None:
    from app.reports.data import DeviceInfo
    from app.reports.pdf import _assessed_statement, _pas_5672_statement

    plain = DeviceInfo(role="sensor", device_id=1, name="surrogate", backend="sim")
    assert "NOT an ISO/PAS 5672" in _pas_5672_statement(plain)[0]
    assert "pressure not assessed" in _assessed_statement(plain)[0]
    pfmd = dataclasses.replace(
        plain, details=(("Config: iso_pas_5672", "True"), ("Config: measures_pressure", "true"))
    )
    assert _pas_5672_statement(pfmd).startswith("the device record states an ISO/PAS 5672")
    assert _assessed_statement(pfmd) == "force and pressure"
