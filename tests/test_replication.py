"""The replication targets of issue #2, measured on the twin (one full replication, seed 0)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.core.units import deg_to_rad
from app.nn.artefact import load_model
from app.replication import paper_table, replicate, write_outputs
from tests.auth_helpers import sign_in

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def rep():
    return replicate(seed=0)


@pytest.fixture(scope="module")
def cond(rep):
    return {(c["drift_ma_s"], c["compensation"]): c for c in rep.conditions}


def test_no_drift_steady_state_force_current_and_deformation(cond):
    c = cond[(0.0, False)]
    assert c["force_mean_n"] == pytest.approx(47.0, rel=0.15)
    assert c["current_ss_mean_a"] == pytest.approx(1.21, rel=0.10)
    assert c["deformation_mean_mm"] == pytest.approx(8.47, rel=0.10)


def test_deformation_at_90_ma_s_without_compensation(cond):
    assert cond[(90.0, False)]["deformation_mean_mm"] == pytest.approx(10.03, rel=0.10)


def test_force_increases_strictly_with_drift_without_compensation(cond):
    f = [cond[(d, False)]["force_mean_n"] for d in (0.0, 30.0, 60.0, 90.0)]
    assert np.all(np.diff(f) > 0)


def test_cv_scores(rep):
    assert rep.cv.r2 >= 0.97
    assert len(rep.cv.fold_r2) == 5
    assert rep.cv.curve_mse_deg2[0] > rep.cv.curve_mse_deg2[-1]


def test_cv_mse_within_tolerance(rep):
    # issue #2: ≤ 0.03 (deg/s)² (the paper's own 0.0027 is inconsistent with its R² of 0.97)
    assert 0.0 < rep.cv.mse_deg2 <= 0.03


def test_slope_of_steady_state_current_vs_force(rep):
    slope = rep.allowable["slope_a_per_n"]
    assert slope < 0 and slope == pytest.approx(-0.0296, rel=0.5)


def test_paper_allowable_drift_numbers_are_reported(rep):
    paper = rep.allowable["paper_fit"]
    assert paper["current_at_limit_a"] == pytest.approx(-2.13, abs=0.01)
    assert paper["cumulative_drift_a"] == pytest.approx(3.34, abs=0.01)
    assert rep.allowable["conservative_cumulative_drift_a"] <= rep.allowable["cumulative_drift_a"]


def test_compensated_robot_slows_under_drift(rep):
    ev = rep.evaluation
    v_set = float(deg_to_rad(4.0))

    def slowdown(drift):
        i = next(k for k, s in enumerate(ev.specs) if s.compensation and s.drift_ma_s == drift)
        rec = ev.recordings[i]
        approach = (rec.t_s > 1.5) & (rec.t_s < 2.4)  # engaged, before contact (≈ 2.5 s)
        error = rec.v_pred_rad_s[approach] - rec.qd_rad_s[approach]
        return v_set - float(np.mean(rec.v_cmd_rad_s[approach])), float(np.mean(error))

    slow90, err90 = slowdown(90.0)
    slow0, _ = slowdown(0.0)
    assert err90 < 0  # the net reads the drifted current as "slower"
    assert slow90 > 0 and slow90 > slow0  # so the PID slows the robot, more with more drift


def test_compensation_shrinks_the_force_rise_across_drift(cond):
    """With compensation the force rises less over 0–90 mA/s than without. Not "flat within
    10 %": that held for seed 0's net on the machine it was tuned on (39.8–40.4 N, 5.4 %) and
    not on an AMD EPYC VM with the same code and seed (37.6–44.2 N, 15.6 %: torch's CPU
    kernels train a different net; the twin's uncompensated forces are identical). Over seeds
    0–9 the paper structure's spread is 2.5–34 % (README "Compensator"); the flat-force claim
    is tested where it holds, on held-out seeds of the drift-observer variant
    (tests/test_compensator_variant.py)."""
    drifts = (0.0, 30.0, 60.0, 90.0)
    on = [cond[(d, True)]["force_mean_n"] for d in drifts]
    off = [cond[(d, False)]["force_mean_n"] for d in drifts]
    assert max(on) - min(on) < max(off) - min(off)


def test_compensation_lowers_the_force_at_90_ma_s(cond):
    assert cond[(90.0, True)]["force_mean_n"] < cond[(90.0, False)]["force_mean_n"]


def test_verdicts_against_the_forearm_limit(cond):
    for c in cond.values():
        assert c["body_region"] == "lower_arm_wrist"
        assert c["verdict"] == ("pass" if c["force_mean_n"] < 160.0 else "fail")


def test_outputs_written_and_model_artefact_loads(rep, tmp_path):
    paths = write_outputs(rep, tmp_path)
    data = json.loads(paths["json"].read_text())
    for key in ("cv_mse", "cv_r2", "conditions", "allowable_drift"):
        assert key in data
    c0 = data["conditions"][0]
    for key in (
        "drift_ma_s",
        "compensation",
        "force_mean_n",
        "force_sd_n",
        "deformation_mean_mm",
        "deformation_sd_mm",
        "current_ss_mean_a",
        "verdict",
    ):
        assert key in c0
    for key in ("slope_a_per_n", "intercept_a", "r2", "current_at_limit_a", "cumulative_drift_a"):
        assert key in data["allowable_drift"]
    for fig in ("fig8", "fig9", "fig10"):
        assert paths[fig].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mlp, meta = load_model(paths["model"])
    assert meta["training"]["cv"]["r2"] == pytest.approx(rep.cv.r2)
    x = np.array([[3.0, 0.2, 0.8]])
    assert mlp.predict(x) == pytest.approx(rep.net.predict(x))
    table = paper_table(rep)
    assert len(table) == 12
    # issue #10 item 4 on the variant, on the 10-repetition comparison noise
    variant = [row for row in table if "drift-observer" in row[0]]
    assert len(variant) == 2 and all(row[3] == "ok" for row in variant), variant


def test_replication_json_adds_the_headline_and_per_run_validity(rep):
    data = json.loads(json.dumps(rep.to_json(), default=float))
    headline = data["allowable_drift"]["headline"]
    assert set(headline) == {"off", "on", "drift-observer"}
    for mode, h in headline.items():
        for key in ("d_star_ma_s", "cumulative_a", "confidence", "probability"):
            assert h[key] is not None, (mode, key)
        assert h["confidence"] == 0.95 and h["probability"] == 0.01
        assert h["cumulative_a"] == pytest.approx(h["d_star_ma_s"] * 1e-3 * h["run_duration_s"])
    # without compensation the twin breaches well beyond the tested 90 mA/s, below the cap
    off = headline["off"]
    assert 90.0 < off["d_star_ma_s"] < off["search_cap_ma_s"] and off["limited_by"] == "exceedance"
    # the old keys stay
    for key in ("slope_a_per_n", "cumulative_drift_a", "conservative_cumulative_drift_a"):
        assert key in data["allowable_drift"]
    for phase in ("calibration", "evaluation"):
        rows = data["runs"][phase]
        assert rows and all("steady_state_force_n" in r for r in rows)  # old keys kept
        for r in rows:
            assert r["validity"]["valid"] in (True, False)
            assert r["verdict"] in ("pass", "fail", "inconclusive", "invalid")
            assert r["uncertainty"]["quasi_static"]["expanded_n"] > 0.0
    cv = data["campaign_verdict"]
    assert cv["counts"]["total"] == len(data["runs"]["evaluation"])
    labels = [r["verdict"] for r in data["runs"]["evaluation"]]
    assert cv["counts"]["pass"] == labels.count("pass")


def test_both_compensators_are_reported_and_the_variant_holds(rep):
    data = rep.to_json()
    comps = data["compensators"]
    assert {"nn-pid", "drift-observer", "comparison"} <= set(comps)
    assert data["gain_rule"]["tuning_seed"] == 1 and data["gain_rule"]["evaluation_seed"] == 2
    assert comps["nn-pid"]["evaluation"]["spread"] == pytest.approx(
        flatness_of(rep.conditions), abs=1e-12
    )
    variant = comps["comparison"]["drift-observer"]
    assert comps["comparison"]["repetitions"] == 10
    assert variant["spread"] <= 0.10
    assert variant["no_drift_ratio"] == pytest.approx(1.0, abs=0.10)
    assert len(comps["drift-observer"]["conditions"]) == 4
    assert {"free_current_a", "free_current_a_s_per_rad"} <= set(
        comps["drift-observer"]["parameters"]
    )


def flatness_of(conditions):
    on = [c["force_mean_n"] for c in conditions if c["compensation"]]
    return (max(on) - min(on)) / np.mean(on)


def test_replication_names_its_preset_and_states_the_presets_conflict(rep):
    data = rep.to_json()
    assert data["preset"] == "paper-fit"
    bp = data["baseline_presets"]
    assert bp["paper-fit"]["force_at_paper_hold_current_n"] == pytest.approx(47.0, rel=0.01)
    assert bp["ur10-identified"]["current_for_paper_force_a"] > bp["paper"]["stop_threshold_a"]


def test_the_web_service_tunes_the_same_gains_as_the_cli(rep, tmp_path):
    """Issue #10 item 4: a paper-replication campaign through the web service with seed 0
    stores the gains ``driftguard replicate --seed 0`` tunes (same data, net and rule)."""
    from fastapi.testclient import TestClient

    from app.settings import get_settings
    from app.storage.db import upgrade_database
    from app.web.app import create_app

    settings = get_settings(data_dir=tmp_path / "data", headline_mc_runs=0)
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        sign_in(client)
        r = client.post(
            "/api/v1/campaigns",
            json={"name": "paper", "preset": "paper-replication", "seed": 0, "queue": True},
        )
        assert r.status_code == 201 and r.json()["status"] == "done", r.text
        gains = client.get(f"/api/v1/campaigns/{r.json()['id']}").json()["config"]["gains"]
    assert gains["kp"] == pytest.approx(rep.gains.kp) and gains["ki"] == pytest.approx(rep.gains.ki)
