"""PySINDy side by side (app.mismatch.sindy_compare): term → effect mapping, gate, scoring."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pysindy")

from app.core.params import PlantParams
from app.core.units import deg_to_rad
from app.mismatch.bench import score
from app.mismatch.replay import CHANNELS, replay, run_data_from_bundle
from app.mismatch.simulate import simulate_case
from app.mismatch.sindy_compare import (
    _lowpass,
    library_names,
    sindy_analyse,
    sindy_explain,
)

PLANT = PlantParams(
    inertia_kg_m2=7.5,
    coulomb_friction_nm=12.0,
    viscous_friction_nm_s_per_rad=40.0,
    torque_constant_nm_per_a=24.0,
    contact_angle_rad=float(deg_to_rad(21.0)),
    stiffness_a_n=9.0,
    stiffness_b_per_m=215.0,
    stop_decel_rad_s2=2.5,
    sensor_gain_counts_per_n=1800.0,
)
BASE = {
    "inertia_kg_m2": 7.5,
    "coulomb_friction_nm": 12.0,
    "viscous_friction_nm_s_per_rad": 40.0,
    "torque_constant_nm_per_a": 24.0,
    "contact_angle_rad": float(deg_to_rad(21.0)),
    "stiffness_a_n": 9.0,
    "stiffness_b_per_m": 215.0,
    "sensor_gain_counts_per_n": 1800.0,
    "stop_decel_rad_s2": 2.5,
    "current_offset_a": 0.0,
}
NOISE = {"current": 0.03, "position": 2e-5, "velocity": 2e-4, "sensor": 500.0}


@pytest.fixture(scope="module")
def runs():
    bundles = simulate_case(PLANT, [3.0, 6.0], [0.0, 60.0], seed=3, hold_s=2.5)
    return [run_data_from_bundle(b) for b in bundles]


@pytest.fixture(scope="module")
def pred(runs):
    return replay(runs, BASE)


def _residuals(runs, pred, seed=0, **extra):
    """White noise at NOISE plus ``extra[channel](run, prediction)`` (channel units)."""
    rng = np.random.default_rng(seed)
    out = []
    for run, p in zip(runs, pred, strict=True):
        d = {}
        for ch in CHANNELS:
            n = run.times(ch).size
            d[ch] = rng.normal(0.0, NOISE[ch], n)
            if ch in extra:
                d[ch] = d[ch] + extra[ch](run, p)
        out.append(d)
    return out


def _explain(runs, pred, **extra):
    return sindy_explain(runs, _residuals(runs, pred, **extra), pred, BASE, NOISE)


def test_ripple_on_the_current_maps_to_cogging(runs, pred):
    amp_nm = 1.0
    got = _explain(
        runs,
        pred,
        current=lambda r, p: (
            amp_nm * np.sin(200.0 * p["position"]) / BASE["torque_constant_nm_per_a"]
        ),
    )
    assert got["verdict"] == "explained"
    top = got["effects"][0]
    assert top["id"] == "cogging_ripple"
    assert any("200q" in t for t in top["terms"])
    assert top["magnitude"] == pytest.approx(amp_nm, rel=0.3)
    assert got["rms_after"]["current"] < 1.1 * NOISE["current"]


def test_time_ramp_on_the_current_maps_to_offset_drift(runs, pred):
    rate = 0.008
    got = _explain(runs, pred, current=lambda r, p: rate * r.t_s)
    assert got["effects"][0]["id"] == "current_offset_drift"
    # the ramp splits between t and the (collinear) 1 − e^(−t/τ) terms: the 8 s value is coarse
    assert got["effects"][0]["magnitude"] == pytest.approx(rate * 8.0, rel=0.6)


def test_lowpass_force_on_the_sensor_only_is_creep_on_both_is_relaxation(runs, pred):
    def lp(r, p, t):
        dt = float(np.median(np.diff(t)))
        return _lowpass(np.interp(t, r.sensor_t_s, p["force_n"]), dt, 2.0)

    beta = 0.15
    gain, kt = BASE["sensor_gain_counts_per_n"], BASE["torque_constant_nm_per_a"]
    creep = _explain(runs, pred, sensor=lambda r, p: beta * gain * lp(r, p, r.sensor_t_s))
    assert creep["effects"][0]["id"] == "sensor_creep"
    relax = _explain(
        runs,
        pred,
        sensor=lambda r, p: -beta * gain * lp(r, p, r.sensor_t_s),
        current=lambda r, p: -beta * r.lever_arm_m / kt * lp(r, p, r.t_s),
    )
    assert relax["effects"][0]["id"] == "tissue_relaxation"
    assert relax["effects"][0]["magnitude"] > 0


def test_null_case_is_none_and_results_score(runs, pred):
    # one short baseline-only run keeps the analyser's calibration cheap (the gate is its own)
    one = [run_data_from_bundle(b) for b in simulate_case(PLANT, [5.0], [0.0], seed=4, hold_s=1.5)]
    null = sindy_analyse(one, preset="paper-fit")  # the twin's friction form: one start
    assert null["verdict"] == "none" and null["effects"] == []
    assert null["method"] == "pysindy" and null["seconds"] > 0
    ripple = _explain(runs, pred, current=lambda r, p: 0.04 * np.cos(180.0 * p["position"]))
    ripple.update(
        method="pysindy",
        rms_before={ch: 0.0 for ch in CHANNELS},
        noise_floor=NOISE,
        rms_after_over_noise={ch: ripple["rms_after"][ch] / NOISE[ch] for ch in CHANNELS},
        seconds=ripple["sindy_seconds"],
        library=library_names(),
    )
    labels = [
        {"case": "a", "kind": "null", "effects": []},
        {
            "case": "b",
            "kind": "single",
            "effects": [{"id": "cogging_ripple", "alternative": False, "magnitude": 0.96}],
        },
    ]
    s = score(labels, {"a": null, "b": ripple})
    assert s["null_false_discovery"] == 0.0
    assert s["single_accuracy"] == 1.0
    assert s["median_param_rel_error"] is not None


def test_library_names_every_term_with_an_effect():
    lib = library_names()
    robot, sensor = lib["robot"], lib["sensor"]
    assert any("cogging_ripple" in t for t in robot)
    assert any("stream_latency" in t for t in sensor)
    assert not any("stream_latency" in t for t in robot)
    assert all("→" in t for t in robot + sensor)
