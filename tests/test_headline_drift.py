"""The headline allowable drift D* (issue #10, item 3): the Monte-Carlo search on a twin
calibrated to a campaign's runs, checked against the truth it was drawn from on noise it never
saw, lowered by a contradicting run, refused where it cannot be computed; and the same numbers
on the API, the web page and the PDF of a campaign the service ran."""

from __future__ import annotations

import dataclasses
import io
import re
from collections.abc import Iterator

import numpy as np
import pypdf
import pytest
from fastapi.testclient import TestClient

from app.analysis.drift_probability import (
    ObservedRun,
    apply_contradictions,
    headline_drift,
)
from app.campaigns import RunSpec, run_campaign
from app.core.params import PlantParams
from app.core.twin import Conditions, simulate
from app.settings import get_settings
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

LIMIT_N = 160.0


@pytest.fixture(scope="module")
def campaign_runs() -> list[ObservedRun]:
    """A no-compensation campaign of the baseline twin: 4 °/s × 0/30/60/90 mA/s × 3 runs."""
    specs = [RunSpec(4.0, d, False, r) for d in (0.0, 30.0, 60.0, 90.0) for r in range(3)]
    res = run_campaign(specs, PlantParams(), seed=21)
    return [
        ObservedRun(
            s.speed_deg_s,
            s.drift_ma_s,
            m.steady_state_force_n,
            stop_time_s=m.stop_time_s,
            run_duration_s=float(rec.t_s[-1]),
            run_id=i,
        )
        for i, (s, m, rec) in enumerate(zip(res.specs, res.metrics, res.recordings, strict=True))
    ]


@pytest.fixture(scope="module")
def headline(campaign_runs) -> dict:
    return headline_drift(
        campaign_runs, plant=PlantParams(), limit_n=LIMIT_N, compensation=False, n_runs=600
    )


def _true_exceedance(drift_ma_s: float, n: int = 600) -> float:
    """Fraction of the *true* plant's runs (fresh noise) above the limit at a drift rate."""
    cond = Conditions.paper_units(4.0, np.full(n, drift_ma_s), duration_s=12.0)
    res = simulate(PlantParams(), cond, seed=987_654, record=False)
    return float(np.mean(res.final_force_true_n > LIMIT_N))


def test_d_star_holds_on_the_truth(headline) -> None:
    h = headline
    d = h["d_star_ma_s"]
    assert h["confidence"] == 0.95 and h["probability"] == 0.01
    assert 90.0 < d < 2000.0 and h["extrapolated"] and not h["at_search_cap"]
    assert h["p_upper_at_d_star"] <= 0.01 and 10 <= h["n_parameter_draws"] <= 30
    draws = h["calibration"]["parameter_draws"]
    assert draws["drawn"] == 60 and draws["used"] == min(draws["consistent"], 30)
    assert h["cumulative_a"] == pytest.approx(d * 1e-3 * h["run_duration_s"])
    # on noise it never saw, the plant it was calibrated from breaches at most rarely at D*,
    # and often well above it
    assert _true_exceedance(d) <= 0.02
    assert _true_exceedance(1.5 * d) > 0.2
    cal = h["calibration"]
    assert cal["n_runs"] == 12 and cal["n_conditions"] == 4
    # the plant's torque constant (22.7 N·m/A) lies within 3 standard uncertainties of the fit
    kt, u_kt = (
        cal["parameters"]["torque_constant_nm_per_a"],
        cal["standard_uncertainty"]["torque_constant_nm_per_a"],
    )
    assert 0.0 < u_kt < 0.5 * kt and abs(kt - 22.7) <= 3.0 * u_kt, (kt, u_kt)


def test_a_failing_run_below_d_star_lowers_it(campaign_runs) -> None:
    runs = list(campaign_runs)
    bad = runs[7]  # a 60 mA/s run
    runs[7] = dataclasses.replace(bad, force_n=170.0, failed=True, run_id=99)
    # the rule: lowered to the largest tested drift below the failing one with no failure
    d, contradictions = apply_contradictions(runs, 400.0)
    assert d == 30.0 and [c["run_id"] for c in contradictions] == [99]
    assert apply_contradictions(runs, 50.0) == (50.0, [])
    first = dataclasses.replace(runs[0], failed=True, run_id=98)  # a failure at 0 mA/s
    assert apply_contradictions([first, *runs[1:]], 400.0)[0] == 0.0
    # end to end: the failing run is in the fit too (it widens the spread), and whichever way
    # D* comes out, it lies below the drift rate at which a valid run failed
    h = headline_drift(runs, plant=PlantParams(), limit_n=LIMIT_N, compensation=False, n_runs=600)
    assert h["d_star_ma_s"] < 60.0
    assert h["lowered_by_contradiction"] == (h["monte_carlo_d_star_ma_s"] >= 60.0)


def test_what_cannot_be_computed_says_why(campaign_runs) -> None:
    plant = PlantParams()
    h = headline_drift(campaign_runs, plant=plant, limit_n=LIMIT_N, compensation=True)
    assert h["d_star_ma_s"] is None and "compensator" in h["reason"]
    one = [r for r in campaign_runs if r.drift_ma_s == 0.0]
    h = headline_drift(one, plant=plant, limit_n=LIMIT_N, compensation=False)
    assert h["d_star_ma_s"] is None and "two or more drift rates" in h["reason"]
    h = headline_drift([], plant=plant, limit_n=LIMIT_N, compensation=False)
    assert h["d_star_ma_s"] is None


# --- the service: computed when done, the same numbers everywhere ---------------------------


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[tuple[TestClient, int]]:
    tmp = tmp_path_factory.mktemp("headline")
    settings = get_settings(data_dir=tmp / "data", headline_mc_runs=400)
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        body = {
            "name": "d-star",
            "preset": "custom",
            "speeds_deg_s": [4.0],
            "drifts_ma_s": [0.0, 60.0, 120.0],
            "repetitions": 2,
            "queue": True,
        }
        r = client.post("/api/v1/campaigns", json=body)
        assert r.status_code == 201, r.text
        assert r.json()["status"] == "done"
        yield client, r.json()["id"]


def test_web_pdf_and_api_give_the_same_d_star(served) -> None:
    client, cid = served
    camp = client.get(f"/api/v1/campaigns/{cid}").json()
    assert camp["headline"]["status"] == "done", camp["headline"]
    api = client.get(f"/api/v1/campaigns/{cid}/allowable-drift").json()
    h = api["headline"]["modes"]["off"]
    assert 200 <= h["n_monte_carlo"] <= 400 and 120.0 < h["d_star_ma_s"] < 2000.0
    assert api["role"].startswith("secondary")  # the paper's linear method comes second
    d_txt = f"{h['d_star_ma_s']:.0f}"
    page = client.get(f"/campaigns/{cid}/allowable-drift").text
    cell = re.search(r'data-mode="off">.*?class="num d-star"><strong>([^<]+)</strong>', page, re.S)
    assert cell and cell.group(1).strip() == d_txt
    assert page.index('id="headline"') < page.index("Paper's linear method")
    pdf = client.get(f"/api/v1/campaigns/{cid}/report.pdf")
    assert pdf.status_code == 200
    text = re.sub(
        r"\s+",
        " ",
        "\n".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(pdf.content)).pages),
    )
    assert "Allowable drift D* (headline)" in text
    assert f"{d_txt} mA/s" in text
    assert text.index("Allowable drift D* (headline)") < text.index("Paper's linear method")


def test_recompute_is_queued_only_for_a_done_campaign(served) -> None:
    client, cid = served
    r = client.post(f"/api/v1/campaigns/{cid}/allowable-drift", params={"n_runs": 300})
    assert r.status_code == 202 and r.json()["headline"]["status"] == "done"
    assert r.json()["headline"]["modes"]["off"]["n_monte_carlo"] <= 300
    new = client.post(
        "/api/v1/campaigns",
        json={
            "name": "x",
            "preset": "custom",
            "speeds_deg_s": [4.0],
            "drifts_ma_s": [0.0],
            "queue": False,
        },
    ).json()
    r = client.post(f"/api/v1/campaigns/{new['id']}/allowable-drift")
    assert r.status_code == 409 and "done" in r.json()["detail"]
    assert (
        client.post(f"/api/v1/campaigns/{cid}/allowable-drift", params={"n_runs": 10}).status_code
        == 422
    )
