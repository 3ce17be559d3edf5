"""Verdicts with measurement uncertainty (issue #10, item 2): the calibration covariance, the
noise and repeatability components, the pass / fail / inconclusive rule per run and per
campaign, and a campaign of twin runs near the limit that comes out inconclusive on the API,
the campaign list and the PDF."""

from __future__ import annotations

import dataclasses
import io
import math
import re
from pathlib import Path

import numpy as np
import pypdf
import pytest
from fastapi.testclient import TestClient

from app.analysis.calibration_fit import fit_calibration
from app.analysis.campaign_verdict import RunVerdictInput, campaign_verdict
from app.analysis.scoring import score_recording
from app.analysis.uncertainty import (
    NO_REPEATABILITY,
    assess,
    mean_noise_u_n,
    pooled_repeatability,
    sample_noise_sd_n,
)
from app.analysis.validity import judged_verdict, reassess_verdict
from app.bundles.convert import recording_to_bundle
from app.bundles.format import write_case
from app.core.calibration import DeviceCalibration, LinearFit
from app.core.params import PlantParams
from app.core.twin import Conditions, simulate
from app.settings import get_settings
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in


def test_calibration_covariance_matches_numpy_polyfit() -> None:
    rng = np.random.default_rng(4)
    counts = np.linspace(2e4, 1.2e5, 9)
    force = 5.2e-4 * counts + 1.3 + rng.normal(0.0, 0.8, counts.size)
    cal = fit_calibration(counts, force, 1e-4 * counts, "t")
    _, cov = np.polyfit(counts, force, 1, cov="unscaled")
    resid = force - np.polyval(np.polyfit(counts, force, 1), counts)
    cov = cov * np.sum(resid**2) / (counts.size - 2)
    np.testing.assert_allclose(np.asarray(cal.force_fit.covariance), cov, rtol=1e-8)
    # the line's uncertainty is smallest at the centroid and grows away from it
    u = cal.force_fit.u_value(np.array([counts.mean(), counts.max() * 3]))
    assert u[0] < u[1]
    assert u[0] == pytest.approx(math.sqrt(np.sum(resid**2) / 7 / 9), rel=1e-6)


def test_covariance_survives_the_json_round_trip_and_rejects_garbage() -> None:
    fit = LinearFit(1e-3, 0.5, 0.99, covariance=((1e-12, -1e-9), (-1e-9, 1e-4)))
    cal = DeviceCalibration("x", fit, LinearFit(1e-4, 0.0))
    back = DeviceCalibration.from_dict(cal.to_dict())
    assert back.force_fit.covariance == fit.covariance
    with pytest.raises(ValueError, match="covariance must be a finite 2x2"):
        LinearFit(1.0, 0.0, covariance=((1.0, float("nan")), (0.0, 1.0)))


def test_noise_components() -> None:
    rng = np.random.default_rng(1)
    white = rng.normal(50.0, 0.3, 2500)
    assert mean_noise_u_n(white) == pytest.approx(0.3 / 50.0, rel=0.15)
    # an AR(1) series has fewer independent samples: a larger uncertainty of its mean
    ar = np.zeros(2500)
    for i in range(1, ar.size):
        ar[i] = 0.9 * ar[i - 1] + rng.normal(0.0, 0.3)
    assert mean_noise_u_n(ar) > 3 * (np.std(ar) / 50.0)
    t = np.linspace(0.0, 1.0, 250)
    assert sample_noise_sd_n(t, 40.0 + 5.0 * t + rng.normal(0, 0.2, t.size)) == pytest.approx(
        0.2, rel=0.15
    )


def test_pooled_repeatability_is_the_pooled_within_condition_sd() -> None:
    groups = [
        [(10.0, 12.0), (12.0, 13.0), (14.0, 15.0)],
        [(50.0, None), (51.0, None)],
        [(7.0, 8.0)],
    ]
    rep = pooled_repeatability(groups)
    assert rep.dof == 3 and rep.n_conditions == 2 and rep.n_runs == 5
    assert rep.quasi_static_sd_n == pytest.approx(math.sqrt((8.0 + 0.5) / 3))
    assert rep.transient_sd_n == pytest.approx(math.sqrt((14.0 / 3.0) / 2))
    assert pooled_repeatability([[(1.0, 1.0)]]) is NO_REPEATABILITY


def _point(force_n: float, peak_n: float = 100.0, limit_n: float = 160.0) -> dict:
    return {
        "quasi_static_force_n": force_n,
        "quasi_static_limit_n": limit_n,
        "peak_transient_force_n": peak_n,
        "transient_limit_n": 2 * limit_n,
        "contact": True,
        "passed": force_n <= limit_n and peak_n <= 2 * limit_n,
        "reasons": [],
    }


BUDGET = {
    "quasi_static": {"u_calibration_n": 1.5, "u_noise_n": 2.0},
    "transient": {"u_calibration_n": 1.5, "u_noise_n": 0.3},
}


@pytest.mark.parametrize(
    ("force", "label"),
    [
        (150.0, "pass"),
        (154.9, "pass"),
        (155.1, "inconclusive"),
        (164.9, "inconclusive"),
        (165.1, "fail"),
    ],
)
def test_pass_fail_inconclusive_band(force: float, label: str) -> None:
    # u_c = sqrt(1.5² + 2²) = 2.5 N, U = 5 N
    unc = assess(_point(force), BUDGET)
    assert unc["quasi_static"]["expanded_n"] == pytest.approx(5.0)
    assert unc["label"] == label
    judged = judged_verdict({**_point(force), "uncertainty": unc}, {"valid": True})
    assert judged["label"] == label
    assert judged["passed"] is {"pass": True, "fail": False, "inconclusive": None}[label]
    if label == "inconclusive":
        assert "straddles the 160 N limit" in judged["reasons"][0]


def test_repeatability_widens_the_band_and_an_invalid_run_stays_invalid() -> None:
    stored = judged_verdict(
        {
            **_point(152.0),
            "uncertainty_budget": BUDGET,
            "uncertainty": assess(_point(152.0), BUDGET),
        },
        {"valid": True},
    )
    assert stored["label"] == "pass"
    rep = pooled_repeatability([[(150.0, 1.0), (156.0, 1.0)], [(20.0, 1.0), (26.0, 1.0)]])
    again = reassess_verdict(stored, rep)
    assert again["label"] == "inconclusive"
    assert again["uncertainty"]["quasi_static"]["u_repeatability_n"] == pytest.approx(
        rep.quasi_static_sd_n
    )
    assert again["uncertainty"]["quasi_static"]["effective_dof"] is not None
    bad = judged_verdict(stored, {"valid": False, "reasons": [{"id": "no_stop", "message": "x"}]})
    assert reassess_verdict(bad, rep)["label"] == "invalid"


def _run(label: str | None, i: int = 0, done: bool = True) -> RunVerdictInput:
    verdict = None if label is None else {"label": label, "validity": {"valid": label != "invalid"}}
    return RunVerdictInput(run_id=i, condition=(4.0, 0.0, False), verdict=verdict, done=done)


@pytest.mark.parametrize(
    ("labels", "expected"),
    [
        (["pass", "pass"], "pass"),
        (["pass", "fail", "invalid"], "fail"),
        (["pass", "inconclusive"], "inconclusive"),
        (["pass", "invalid"], "inconclusive"),
        (["pass", None], "inconclusive"),
    ],
)
def test_campaign_rule(labels, expected) -> None:
    runs = [_run(lab, i, done=lab is not None) for i, lab in enumerate(labels)]
    out = campaign_verdict(runs)
    assert out["label"] == expected
    assert out["counts"]["total"] == len(labels)
    assert sum(
        out["counts"][k] for k in ("pass", "fail", "inconclusive", "invalid", "not_done")
    ) == len(labels)


# --- a twin campaign near the limit ----------------------------------------------------------


@pytest.fixture(scope="module")
def near_limit_runs():
    """Twin runs at 4 °/s: three repetitions at 0 mA/s (far below 160 N) and six at the drift
    rate whose mean steady-state force is 160 N (found by bisection on the same noise)."""
    plant = PlantParams()

    def batch(drift_ma_s: float, record: bool = False):
        drifts = [0.0] * 3 + [drift_ma_s] * 6
        cond = Conditions.paper_units(4.0, drifts, duration_s=9.0)
        return simulate(plant, cond, seed=11, record=record)

    lo, hi = 400.0, 700.0
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        if batch(mid).final_force_true_n[3:].mean() < 160.0:
            lo = mid
        else:
            hi = mid
    res = batch(0.5 * (lo + hi), record=True)
    recs = [res.run(i) for i in range(9)]
    forces = [score_recording(r, body_region=None)["verdict"]["quasi_static_force_n"] for r in recs]
    # the stop latches on 10 ms cycles: near the limit the forces come in ≈ 13 N steps, so the
    # six runs mix the levels either side of 160 N
    assert min(forces[3:]) < 160.0 < max(forces[3:]), forces
    return recs


def test_a_campaign_within_u_of_the_limit_is_inconclusive(near_limit_runs, tmp_path: Path) -> None:
    bundles = [recording_to_bundle(r, name=f"r{i}") for i, r in enumerate(near_limit_runs)]
    zpath = write_case(bundles, tmp_path / "case.zip")
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        up = client.post(
            "/api/v1/bundles",
            files={"file": ("case.zip", Path(zpath).read_bytes(), "application/zip")},
        )
        assert up.status_code == 201, up.text
        cid = up.json()["campaign"]["id"]
        verdicts = client.get(f"/api/v1/campaigns/{cid}/verdicts").json()
        runs = verdicts["runs"]
        labels = [r["verdict"]["label"] for r in runs]
        # the far runs pass with their band; some near run straddles the limit
        assert labels[:3] == ["pass"] * 3
        near = [r["verdict"] for r in runs[3:]]
        assert "inconclusive" in labels[3:], [(v["quasi_static_force_n"], v["label"]) for v in near]
        for v in near:
            qs = v["uncertainty"]["quasi_static"]
            f, u = qs["force_n"], qs["expanded_n"]
            assert u > 0 and qs["u_repeatability_n"] > 0
            expect = "pass" if f + u <= 160 else "fail" if f - u > 160 else "inconclusive"
            assert v["label"] == expect
        cv = verdicts["campaign_verdict"]
        assert cv["label"] in ("inconclusive", "fail")
        if "fail" not in labels:
            assert cv["label"] == "inconclusive"
        assert cv["counts"]["inconclusive"] == labels.count("inconclusive")
        # the same on the campaign resource and the list page's badge
        assert client.get(f"/api/v1/campaigns/{cid}").json()["verdict"]["label"] == cv["label"]
        page = client.get("/campaigns").text
        assert f'data-verdict="{cv["label"]}"' in page
        # a run page and the campaign PDF
        rid = runs[3 + labels[3:].index("inconclusive")]["run_id"]
        assert "Verdict: INCONCLUSIVE" in client.get(f"/runs/{rid}").text
        pdf = client.get(f"/api/v1/campaigns/{cid}/report.pdf")
        assert pdf.status_code == 200
        text = re.sub(
            r"\s+",
            " ",
            "\n".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(pdf.content)).pages),
        )
        assert cv["label"].upper() in text.split("Results")[0]
        assert "INCONCLUSIVE" in text


def test_twin_calibration_has_zero_covariance_and_bundles_keep_it(near_limit_runs) -> None:
    rec = near_limit_runs[0]
    scored = score_recording(rec, body_region=None)
    unc = scored["verdict"]["uncertainty"]
    assert unc["calibration_covariance"] == "known"
    assert unc["quasi_static"]["u_calibration_n"] == 0.0
    assert unc["quasi_static"]["u_noise_n"] > 0.0
    b = recording_to_bundle(dataclasses.replace(rec), name="x")
    assert b.meta.sensor_extra["force_fit_covariance"] == [[0.0, 0.0], [0.0, 0.0]]
