"""Mismatch analysis: replay == twin, baseline recovery, verdicts, JSON keys, report, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from app.core.effects import (
    ALTERNATIVE_FORMS,
    CANDIDATE_IDS,
    CANDIDATES,
    LIBRARY,
    effect_ids,
    effect_magnitude,
)
from app.core.effects.contact_damping import ContactDampingCombined, ContactDampingKelvinVoigt
from app.core.effects.tissue_relaxation import TissueRelaxationProny
from app.core.params import PlantParams
from app.core.units import deg_to_rad
from app.mismatch.analyse import MismatchAnalyser
from app.mismatch.cli import app as mismatch_app
from app.mismatch.fit import TwinFit, data_noise
from app.mismatch.replay import CHANNELS, EffectTerm, replay, run_data_from_bundle
from app.mismatch.report import render_html
from app.mismatch.simulate import simulate_case

IDS = (
    "tissue_relaxation",
    "contact_damping",
    "stribeck_friction",
    "cogging_ripple",
    "joint_compliance",
    "current_offset_drift",
    "stream_latency",
    "stop_latency",
    "foam_toe",
    "sensor_creep",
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
SPEEDS, DRIFTS = [2.0, 4.0, 6.0, 4.0], [0.0, 0.0, 30.0, 60.0]
#: PLANT as the replay's baseline parameters
PLANT_BASE = {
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


def _runs(effects=(), plant=PLANT, seed=3):
    return [
        run_data_from_bundle(b)
        for b in simulate_case(plant, SPEEDS, DRIFTS, seed=seed, effects=list(effects))
    ]


@pytest.fixture(scope="module")
def clean():
    runs = _runs()
    return runs, MismatchAnalyser().fit(runs)


@pytest.fixture(scope="module")
def prony():
    runs = _runs([TissueRelaxationProny(0.12, 0.5, 0.1, 4.0)])
    return runs, MismatchAnalyser().fit(runs)


def test_library_has_the_interface_ids_with_forms_ranges_and_signatures():
    assert CANDIDATE_IDS == IDS
    registered = set(effect_ids())
    for eid in IDS:
        info = CANDIDATES[eid]
        assert eid in registered
        assert info.description and info.fitter_form and info.alternative_forms
        assert info.parameters and all(p.unit and p.low < p.high for p in info.parameters)
        assert info.signature
        assert ALTERNATIVE_FORMS[eid]
        assert all(cls.effect_id == eid for cls in ALTERNATIVE_FORMS[eid])


#: Each library effect's typical fitter-form parameters (its ``example``): every registered
#: effect, so one added as a new file is checked here without editing this test.
FITTER_FORMS = {k: c.example for k, c in LIBRARY.items()}


@pytest.mark.parametrize("eid", [None, *LIBRARY])
def test_replay_reproduces_the_twin_noise_free(eid):
    plant = PlantParams(**{**PLANT.__dict__, "current_noise_a": 0.0, "sensor_noise_counts": 0.0})
    params = FITTER_FORMS.get(eid, {})
    effects = []
    if eid:
        effects = [LIBRARY[eid].from_fit(dict(params), PLANT_BASE, plant.lever_arm_m)]
    runs = _runs(effects, plant=plant)
    base = dict(PLANT_BASE)
    pred = replay(runs, base, [EffectTerm(eid, params)] if eid else [])
    for run, p in zip(runs, pred, strict=True):
        # measured: ≤ 6.1e-12 A, ≤ 2.6e-14 rad (the bundle's text round trip), ≤ 0.55 counts
        assert np.max(np.abs(run.current_a - p["current"])) < 2e-11
        assert np.max(np.abs(run.q_rad - p["position"])) < 1e-12
        assert np.max(np.abs(run.sensor_counts - p["sensor"])) < 1.0  # integer counts
    if eid:  # and the effect changes what the baseline alone replays
        alone = replay(runs, base, [])
        assert any(
            np.max(np.abs(p[ch] - a[ch])) > 0 for p, a in zip(pred, alone, strict=True) for ch in p
        )


def test_every_candidate_has_replay_physics_and_an_unknown_effect_is_refused():
    from app.mismatch.replay import REPLAYED_EFFECTS

    assert set(CANDIDATE_IDS) == set(REPLAYED_EFFECTS) == set(FITTER_FORMS)
    runs = _runs([], plant=PLANT)
    with pytest.raises(ValueError, match=r"no physics for effect.*'backlash'"):
        replay(runs, dict(PLANT_BASE), [EffectTerm("backlash", {"gap_rad": 1e-3})])


@pytest.mark.parametrize(
    ("lam", "c", "twin_effect"),
    [
        (0.0, 80.0, ContactDampingKelvinVoigt(80.0)),  # the alternative form exactly
        (3.0, 40.0, ContactDampingCombined(3.0, 40.0)),
    ],
)
def test_replay_of_the_extended_contact_damping_reproduces_the_twin(lam, c, twin_effect):
    """The fitter's extended contact damping (force-proportional λ plus viscous c) replays
    what the twin simulates with it; with λ = 0 it is the Kelvin–Voigt alternative form."""
    plant = PlantParams(**{**PLANT.__dict__, "current_noise_a": 0.0, "sensor_noise_counts": 0.0})
    runs = _runs([twin_effect], plant=plant)
    params = {"damping_s_per_m": lam, "linear_n_s_per_m": c}
    pred = replay(runs, dict(PLANT_BASE), [EffectTerm("contact_damping", params)])
    for run, p in zip(runs, pred, strict=True):
        assert np.max(np.abs(run.current_a - p["current"])) < 1e-9
        assert np.max(np.abs(run.sensor_counts - p["sensor"])) < 2.0
    pairs = zip(runs, replay(runs, dict(PLANT_BASE), []), strict=True)
    assert max(np.max(np.abs(r.sensor_counts - w["sensor"])) for r, w in pairs) > 1e3


def test_baseline_fit_recovers_known_parameters(clean):
    runs, _ = clean
    f = TwinFit().fit(runs, data_noise(runs))
    truth = {
        "inertia_kg_m2": 7.5,
        "coulomb_friction_nm": 12.0,
        "viscous_friction_nm_s_per_rad": 40.0,
        "torque_constant_nm_per_a": 24.0,
        "contact_angle_rad": float(deg_to_rad(21.0)),
        "stiffness_a_n": 9.0,
        "stiffness_b_per_m": 215.0,
        "stop_decel_rad_s2": 2.5,
    }
    for k, v in truth.items():
        assert f.params_[k] == pytest.approx(v, rel=0.05), k
        assert 0 < f.uncertainty_[k] < 0.05 * abs(v), k


def test_clean_case_says_none(clean):
    _, a = clean
    d = a.to_dict()
    assert d["verdict"] == "none"
    assert d["effects"] == []
    for ch in ("current", "sensor"):
        assert d["rms_after"][ch] / d["noise_floor"][ch] < 1.1


def test_a_small_ripple_inside_the_noise_gate_is_still_named():
    """0.5 N·m of cogging lifts the current's RMS only to ≈ 1.04× its noise (inside the 1.1×
    gate) but over 10⁴ samples that is a χ² excess of hundreds: by default it is named, with a
    held-out gain and a warning; the strict gate calls the same case none."""
    from app.core.effects.cogging_ripple import CoggingRipple

    plant = PlantParams(**{**vars(PLANT), "current_noise_a": 0.02})
    bundles = simulate_case(plant, SPEEDS, DRIFTS, seed=3, effects=[CoggingRipple(0.5, 0.0, 248)])
    runs = [run_data_from_bundle(b) for b in bundles]
    d = MismatchAnalyser().fit(runs).to_dict()
    assert d["within_noise"]
    assert max(d["rms_before"][c] / d["noise_floor"][c] for c in CHANNELS) < 1.1
    assert [e["id"] for e in d["effects"]] == ["cogging_ripple"]
    assert d["effects"][0]["held_out_gain"] > 0
    assert d["effects"][0]["magnitude"] == pytest.approx(0.5, rel=0.2)
    assert any("within 1.1× its noise" in w for w in d["warnings"])
    strict = MismatchAnalyser(screen_within_noise=False).fit(runs).to_dict()
    assert strict["verdict"] == "none" and strict["effects"] == []


def test_the_ripple_start_is_refined_beyond_the_periodogram_grid():
    """Free motion spans ≈ 0.07 rad of q, so the periodogram's peak is tens of rad⁻¹ wide: the
    start refines n, A_c, A_s on the residual itself (on the grid alone n was off by 2.4 rad⁻¹
    and a 5-evaluation screen from it ended worse than the baseline)."""
    from app.core.effects.cogging_ripple import CoggingRipple
    from app.mismatch.analyse import ripple_guess
    from app.mismatch.locate import run_phases

    plant = PlantParams(**{**PLANT.__dict__, "current_noise_a": 0.0, "sensor_noise_counts": 0.0})
    ripple = CoggingRipple(1.1, -0.4, 231.13)
    runs = _runs([ripple], plant=plant)
    base = dict(PLANT_BASE)
    residuals = [
        {ch: run.observed()[ch] - pred[ch] for ch in CHANNELS}
        for run, pred in zip(runs, replay(runs, base, []), strict=True)
    ]
    phases = [run_phases(r, 1.0, base["sensor_gain_counts_per_n"]) for r in runs]
    n, c, s = ripple_guess(runs, residuals, {**base, "identified_friction_scale": 0.0}, phases)
    assert n == pytest.approx(231.13, abs=0.3)
    assert c == pytest.approx(1.1, abs=0.05) and s == pytest.approx(-0.4, abs=0.05)


def test_a_ripple_whose_hold_torque_the_baseline_absorbed_is_still_found(tmp_path, monkeypatch):
    """Case 40 of benchmark seed 161803 (a twin case, 1 N·m ripple, n = 181 rad⁻¹): the
    periodogram start fits the free motion, but in the hold it adds a constant torque that the
    baseline had absorbed elsewhere; a 5-evaluation screen from it ended ΔBIC −2,664 and the
    case `unexplained`. The ripple start gets ``RIPPLE_START_NFEV`` evaluations."""
    from app.mismatch import analyse as an
    from app.mismatch.bench import SIMULATORS, _generate_one

    lab = _generate_one((40, 161803, str(tmp_path), 0.5, SIMULATORS, True, False, False))
    assert [e["id"] for e in lab["effects"]] == ["cogging_ripple"] and lab["simulator"] == "twin"
    runs = an.load_case(tmp_path / "cases" / "case_0040")
    monkeypatch.setattr(an, "RIPPLE_START_NFEV", 0)  # the plain screen
    short = an.analyse_runs(runs).to_dict()
    assert "cogging_ripple" not in [e["id"] for e in short["effects"]]
    monkeypatch.undo()
    d = an.analyse_runs(runs).to_dict()
    assert d["verdict"] == "explained" and [e["id"] for e in d["effects"]] == ["cogging_ripple"]
    found = d["effects"][0]["parameters"]
    truth = lab["effects"][0]["parameters"]
    assert found["wavenumber_per_rad"] == pytest.approx(truth["wavenumber_per_rad"], abs=1.0)


def test_a_two_mass_joint_beside_a_creep_like_signature_is_named(tmp_path, monkeypatch):
    """Case 163 of benchmark seed 161803 (the independent simulator's two-mass joint, gear
    stiffness 46,000 N·m/rad): the link's lag looks like sensor creep to a short screen
    (two-mass ΔBIC −3,319 after 5 evaluations, creep +609), and `sensor_creep` was named.
    Each two-mass start gets ``TWO_MASS_START_NFEV`` evaluations."""
    from app.mismatch import analyse as an
    from app.mismatch.bench import SIMULATORS, _generate_one

    lab = _generate_one((163, 161803, str(tmp_path), 0.5, SIMULATORS, True, False, False))
    assert [e["id"] for e in lab["effects"]] == ["joint_compliance"] and lab["simulator"] == "ivp"
    runs = an.load_case(tmp_path / "cases" / "case_0163")
    monkeypatch.setattr(an, "TWO_MASS_START_NFEV", 0)  # the plain screen
    short = an.analyse_runs(runs).to_dict()
    assert [e["id"] for e in short["effects"]][:1] == ["sensor_creep"]
    monkeypatch.undo()
    d = an.analyse_runs(runs).to_dict()
    assert [e["id"] for e in d["effects"]] == ["joint_compliance"]
    k_true = lab["effects"][0]["parameters"]["stiffness_nm_per_rad"]
    c = d["effects"][0]["parameters"]["compliance_rad_per_nm"]
    assert 1.0 / c == pytest.approx(k_true, rel=0.15)


def test_a_bent_elastic_law_is_recognised():
    from app.mismatch.analyse import _bent_elastic_law

    assert not _bent_elastic_law({"stiffness_a_n": 13.5, "stiffness_b_per_m": 198.0})
    assert _bent_elastic_law({"stiffness_a_n": 195.4, "stiffness_b_per_m": 26.6})  # near-linear
    assert _bent_elastic_law({"stiffness_a_n": 2.6, "stiffness_b_per_m": 369.5})  # over-stiff


def test_prony_relaxation_is_named_and_located_in_the_sensor_hold(prony):
    _, a = prony
    d = a.to_dict()
    assert d["verdict"] == "explained"
    assert d["effects"][0]["id"] == "tissue_relaxation"
    assert [e["id"] for e in d["effects"]] == ["tissue_relaxation"]
    top = d["significant_cells_before"][0]
    assert (top["channel"], top["phase"]) == ("sensor", "P5")
    assert any(w["channel"] == "sensor" and w["phase"] == "P5" for w in d["located"])
    true_mag = effect_magnitude(TissueRelaxationProny(0.12, 0.5, 0.1, 4.0))
    assert d["effects"][0]["magnitude"] == pytest.approx(true_mag, rel=0.25)
    assert d["rms_after"]["sensor"] < 0.5 * d["rms_before"]["sensor"]
    assert d["rms_after"]["sensor"] / d["noise_floor"]["sensor"] < 1.3


def test_json_keys_are_the_interface(prony):
    _, a = prony
    d = json.loads(json.dumps(a.to_dict(), default=float))
    for k in (
        "verdict",
        "effects",
        "located",
        "rms_before",
        "rms_after",
        "noise_floor",
        "baseline_parameters",
    ):
        assert k in d
    assert d["verdict"] in ("explained", "none", "unexplained")
    e = d["effects"][0]
    assert {"id", "parameters", "uncertainty", "delta_bic", "explanation"} <= set(e)
    assert set(e["parameters"]) <= set(e["uncertainty"])
    w = d["located"][0]
    assert {"channel", "phase", "t_start_s", "t_end_s", "z"} <= set(w)
    assert set(d["rms_before"]) == set(CHANNELS) == set(d["noise_floor"])


def test_html_report_is_self_contained(prony):
    _, a = prony
    page = render_html(a)
    assert page.startswith("<!doctype html>")
    assert "data:image/png;base64," in page
    assert "http://" not in page and "https://" not in page
    assert "tissue_relaxation" in page


def test_cli_writes_json_and_html(tmp_path):
    from app.bundles import write_case

    write_case(simulate_case(PLANT, [3.0, 5.0], [0.0, 30.0], seed=1), tmp_path / "case")
    res = CliRunner().invoke(
        mismatch_app,
        [
            "mismatch",
            str(tmp_path / "case"),
            "--json",
            str(tmp_path / "a.json"),
            "--html",
            str(tmp_path / "a.html"),
        ],
    )
    assert res.exit_code == 0, res.output
    d = json.loads((tmp_path / "a.json").read_text())
    assert d["verdict"] == "none"
    assert (tmp_path / "a.html").stat().st_size > 10_000


# --- compensated runs: the replay follows the recorded commands ------------------------------


def _slowing_predictor(t, q, i):
    """A smooth stand-in for the net (as in test_twin): slower when the current reads low, so
    the compensator's command leaves the set speed during the approach."""
    return np.asarray(deg_to_rad(4.0)) * (0.5 + 0.5 * np.tanh(3 * (i - 0.3))) + 0.0 * t + 0.0 * q


def _compensated_case(plant, seed=4):
    from app.core.control import PIDGains

    return simulate_case(
        plant,
        [4.0, 4.0, 4.0],
        [0.0, 60.0, 30.0],
        seed=seed,
        compensation=[True, True, False],
        predictor=_slowing_predictor,
        gains=PIDGains(kp=0.3, ki=1.0, kd=0.0),
    )


def test_replay_follows_the_recorded_commands_of_compensated_runs():
    plant = PlantParams(**{**PLANT.__dict__, "current_noise_a": 0.0, "sensor_noise_counts": 0.0})
    bundles = _compensated_case(plant)
    runs = [run_data_from_bundle(b) for b in bundles]
    assert runs[0].cmd_rad_s is not None and runs[2].cmd_rad_s is None  # only where they differ
    v_set = float(deg_to_rad(4.0))
    assert np.max(np.abs(runs[0].cmd_rad_s - v_set)) > 0.05 * v_set  # the compensator acted
    base = dict(PLANT_BASE)
    for run, p in zip(runs, replay(runs, base, []), strict=True):
        assert np.max(np.abs(run.q_rad - p["position"])) < 1e-9
        assert np.max(np.abs(run.current_a - p["current"])) < 1e-9
        assert np.max(np.abs(run.sensor_counts - p["sensor"])) < 2.0
    # without the commands the same runs are replayed at the set speed: a visible misfit
    runs[0].cmd_rad_s = runs[0].cmd_k = None
    blind = replay(runs[:1], base, [])[0]
    assert np.max(np.abs(runs[0].q_rad - blind["position"])) > 1e-4


def test_clean_compensated_case_says_none():
    runs = [run_data_from_bundle(b) for b in _compensated_case(PLANT, seed=6)]
    d = MismatchAnalyser().fit(runs).to_dict()
    assert d["verdict"] == "none", d["effects"]
    assert d["effects"] == []


def test_a_compensated_run_without_recorded_commands_is_flagged():
    bundles = _compensated_case(PLANT, seed=6)[:1]
    run = run_data_from_bundle(bundles[0])
    assert not run.commands_unknown
    bundles[0].controller = None  # a bundle without controller.csv
    blind = run_data_from_bundle(bundles[0])
    assert blind.commands_unknown and blind.cmd_rad_s is None
    a = MismatchAnalyser().fit([blind])
    (warning,) = a.to_dict()["warnings"]
    assert "run00" in warning and "controller.csv" in warning
    assert "Warning:" in render_html(a)


def test_the_truth_check_tells_a_missed_effect_from_an_indistinguishable_one(prony):
    from app.mismatch.oracle import INDISTINGUISHABLE, TRUTH_BETTER, is_miss, truth_check

    runs, a = prony
    # a ripple that is not there: the answer given (relaxation alone) explains the case as
    # well as the "truth" with a ripple added
    t = truth_check(a, ["tissue_relaxation", "cogging_ripple"])
    assert t["given"] == ["tissue_relaxation"]
    assert t["delta_bic"] <= a.delta_bic_threshold
    assert t["diagnosis"] == INDISTINGUISHABLE
    # an analysis that selects nothing misses a relaxation that the data show plainly
    blind = MismatchAnalyser(max_effects=0).fit(runs)
    assert blind.effects_ == [] and is_miss(["tissue_relaxation"], blind.effects_)
    t = truth_check(blind, ["tissue_relaxation"])
    assert t["diagnosis"] == TRUTH_BETTER and t["delta_bic"] > 1000
    assert t["rms_after_over_noise"]["sensor"] < 1.3
    with pytest.raises(ValueError, match="no_such_effect"):
        truth_check(a, ["no_such_effect"])


def test_misses_are_split_by_their_truth_check():
    from app.mismatch.bench import miss_diagnosis

    def lab(case, kind, ids, sim="twin"):
        effects = [{"id": i, "magnitude": 1.0, "alternative": False} for i in ids]
        return {"case": case, "kind": kind, "effects": effects, "simulator": sim}

    def res(ids):
        rms = {"current": 1.0, "sensor": 1.0}
        verdict = "explained" if ids else "none"
        effects = [{"id": i, "magnitude": 1.0} for i in ids]
        return {"verdict": verdict, "effects": effects, "rms_after_over_noise": rms, "seconds": 1}

    labels = [
        lab("a", "single", ["foam_toe"]),  # missed, truth no better
        lab("b", "pair", ["foam_toe", "sensor_creep"], "ivp"),  # creep missed, truth better
        lab("c", "pair", ["stop_latency", "sensor_creep"]),  # hit
        lab("d", "single", ["contact_damping"]),  # missed, never checked
        lab("e", "null", []),
    ]
    results = {
        "a": res([]),
        "b": res(["foam_toe"]),
        "c": res(["sensor_creep", "stop_latency"]),
        "d": res(["foam_toe"]),
        "e": res([]),
    }
    checks = {
        "a": {"diagnosis": "indistinguishable", "delta_bic": 3.0},
        "b": {"diagnosis": "truth_better", "delta_bic": 900.0},
    }
    m = miss_diagnosis(labels, results, checks)
    assert m["n_misses"] == 3 and m["unchecked"] == ["d"]
    assert (m["truth_better"], m["indistinguishable"]) == (1, 1)
    assert m["by_simulator"] == {
        "twin": {"truth_better": 0, "indistinguishable": 1},
        "ivp": {"truth_better": 1, "indistinguishable": 0},
    }
    assert m["by_missed_effect"]["sensor_creep"] == {"truth_better": 1, "indistinguishable": 0}
    assert m["by_missed_effect"]["foam_toe"] == {"truth_better": 0, "indistinguishable": 1}
    # without case a: singles d (miss) only, pairs b (miss) and c (hit)
    w = m["scores_without_indistinguishable"]
    assert w["n_cases"] == 4 and w["single_accuracy"] == 0.0 and w["pair_both_found"] == 0.5
