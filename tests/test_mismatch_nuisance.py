"""Mismatch analysis fits what a recording does not state: servo, clock offset, encoder offsets,
friction form (preset); a replay with them equals the twin; unstated-servo cases say none.
Selection mechanics: backward elimination, the position channel's sampling lag, frozen
parameters still counted in the BIC."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.core.params import PlantParams
from app.core.units import deg_to_rad
from app.mismatch.analyse import MismatchAnalyser
from app.mismatch.fit import (
    EFFECT_NULLS,
    EFFECT_SPECS,
    PRESETS,
    TwinFit,
    baseline_specs,
    data_noise,
)
from app.mismatch.replay import NUISANCE_PARAMETERS, replay, run_data_from_bundle
from app.mismatch.simulate import simulate_case

SPEEDS, DRIFTS = [2.0, 4.0, 6.0, 4.0], [0.0, 0.0, 30.0, 60.0]
#: a servo and a clock unlike the twin's own assumptions (τ_v 0.05 s, 1 rad/s², no offset)
SERVO = {"servo_time_constant_s": 0.09, "servo_accel_limit_rad_s2": 0.7}
CLOCK_OFFSET_S = 0.003
PLANT = PlantParams(
    inertia_kg_m2=7.0,
    coulomb_friction_nm=14.0,
    viscous_friction_nm_s_per_rad=35.0,
    torque_constant_nm_per_a=23.0,
    contact_angle_rad=float(deg_to_rad(20.0)),
    stiffness_a_n=10.0,
    stiffness_b_per_m=205.0,
    stop_decel_rad_s2=2.2,
    sensor_gain_counts_per_n=1850.0,
    current_noise_a=0.02,
    **SERVO,
)
BASE = {
    "inertia_kg_m2": 7.0,
    "coulomb_friction_nm": 14.0,
    "viscous_friction_nm_s_per_rad": 35.0,
    "torque_constant_nm_per_a": 23.0,
    "contact_angle_rad": float(deg_to_rad(20.0)),
    "stiffness_a_n": 10.0,
    "stiffness_b_per_m": 205.0,
    "sensor_gain_counts_per_n": 1850.0,
    "stop_decel_rad_s2": 2.2,
    "current_offset_a": 0.0,
    **SERVO,
}


def _runs(plant=PLANT, seed=11, clock=CLOCK_OFFSET_S, position_noise_rad=2e-6):
    bundles = simulate_case(
        plant,
        SPEEDS,
        DRIFTS,
        seed=seed,
        sensor_clock_offset_s=clock,
        position_noise_rad=position_noise_rad,
    )
    return [run_data_from_bundle(b) for b in bundles]


def test_replay_with_the_nuisance_values_reproduces_the_twin():
    plant = PlantParams(**{**PLANT.__dict__, "current_noise_a": 0.0, "sensor_noise_counts": 0.0})
    runs = _runs(plant=plant, clock=0.004, position_noise_rad=0.0)
    pred = replay(runs, {**BASE, "clock_offset_s": 0.004})
    for run, p in zip(runs, pred, strict=True):
        assert np.max(np.abs(run.current_a - p["current"])) < 1e-9
        assert np.max(np.abs(run.q_rad - p["position"])) < 1e-9
        assert np.max(np.abs(run.sensor_counts - p["sensor"])) < 2.0
    # the twin's own servo assumptions do not: that is what the fit must not assume
    wrong = replay(runs, {k: v for k, v in BASE.items() if not k.startswith("servo_")})
    assert np.max(np.abs(runs[1].q_rad - wrong[1]["position"])) > 1e-3


@pytest.fixture(scope="module")
def unstated():
    runs = _runs()
    return runs, MismatchAnalyser().fit(runs)


def test_unstated_servo_and_clock_are_fitted_and_the_case_says_none(unstated):
    _, a = unstated
    d = a.to_dict()
    assert d["verdict"] == "none", d["effects"]
    bp = d["baseline_parameters"]
    assert bp["preset"] == "paper-fit"
    assert bp["servo_time_constant_s"] == pytest.approx(0.09, rel=0.15)
    assert bp["servo_accel_limit_rad_s2"] == pytest.approx(0.7, rel=0.15)
    assert bp["clock_offset_s"] == pytest.approx(CLOCK_OFFSET_S, abs=1e-3)
    assert len(bp["encoder_offset_rad"]) == 4
    assert np.max(np.abs(bp["encoder_offset_rad"])) < 2e-4
    for name in (*NUISANCE_PARAMETERS, "current_scale"):
        assert name in d["identifiability"]
    assert d["identifiability"]["servo_time_constant_s"]["pinned"]
    assert not d["identifiability"]["current_scale"]["pinned"]
    for ch in ("current", "sensor"):
        assert d["rms_after_over_noise"][ch] < 1.1


def test_the_twins_servo_assumption_alone_leaves_a_residual(unstated):
    """Fixing the servo at the twin's values (what earlier rounds did) misfits this case."""
    runs, a = unstated
    free = a.baseline_fit_
    fixed = TwinFit(max_nfev=150).fit(
        runs,
        a.noise_,
        init=free.params_,
        base_specs=[
            s
            for s in baseline_specs(runs, a.noise_, "paper-fit")[0]
            if not s.name.startswith("servo_")
        ],
    )
    assert fixed.chi2_ > 1.5 * free.chi2_


def test_identified_friction_case_picks_the_ur10_preset():
    plant = PlantParams.preset(
        "ur10-identified",
        contact_angle_rad=float(deg_to_rad(20.0)),
        stop_decel_rad_s2=2.2,
        current_noise_a=0.02,
        viscous_friction_nm_s_per_rad=2.0,
        **SERVO,
    )
    runs = _runs(plant=plant, seed=12)
    a = MismatchAnalyser().fit(runs)
    d = a.to_dict()
    assert d["preset"] == "ur10-identified"
    assert d["verdict"] == "none", d["effects"]
    assert d["baseline_parameters"]["identified_friction_scale"] == pytest.approx(1.0, rel=0.2)
    assert set(d["preset_bic_plain_fit"]) == set(PRESETS)


def test_a_servo_stated_in_run_json_is_known_not_fitted():
    runs = _runs()
    for r in runs:
        r.meta["servo"] = {"servo_time_constant_s": 0.09, "servo_accel_limit_rad_s2": 0.7}
    f = TwinFit(max_nfev=5).fit(runs, data_noise(runs))
    assert f.fixed_["servo_time_constant_s"] == 0.09
    assert "servo_time_constant_s" not in f.names_


def test_backward_elimination_drops_an_effect_the_others_do_not_need(unstated):
    runs, a = unstated
    assert a.verdict_ == "none"
    two = ["current_offset_drift", "stream_latency"]
    fit = TwinFit(effects=two, preset=a.preset_, max_nfev=30).fit(
        runs, a.noise_, init=a.baseline_fit_.params_
    )
    current, selected, _ = a._eliminate(fit, list(two), [])
    assert len(selected) == 1 and selected[0] in two
    (dropped,) = a.eliminated_
    assert dropped["id"] in two and dropped["id"] != selected[0]
    assert dropped["bic_loss"] <= a.delta_bic_threshold
    assert current.effects == selected


def test_a_screen_from_the_nested_null_never_ends_worse_than_the_model_it_extends(unstated):
    """The screen's null start is the current model exactly, so a candidate can only gain
    there; a typical-amplitude start alone may end far worse after a few evaluations."""
    _, a = unstated
    base = a.baseline_fit_
    for cid, nulls in EFFECT_NULLS.items():
        specs = {s.name: s for s in EFFECT_SPECS[cid]}
        assert set(nulls) <= set(specs), cid
        assert any(specs[k].init != v for k, v in nulls.items()), cid  # else nothing to add
        for k, v in nulls.items():
            assert specs[k].low <= v <= specs[k].high, (cid, k)
        fit = a._refit(base, [cid], [], cid, 2, null_start=True)
        assert fit.cost_ <= base.cost_ * (1.0 + 1e-6), cid


def test_a_held_out_run_gets_its_own_encoder_offset(unstated):
    """The held-out test scores the shared model: an unseen run's encoder zero offset (a
    per-run contact shift) is fitted to that run, not predicted from the others' mean."""
    runs, a = unstated
    base = a.baseline_fit_
    refit = base.held_out_cost(runs, a.noise_, refit_per_run=True)
    assert refit == pytest.approx(base.cost_, rel=2e-3)  # on its own runs: the fit's own cost
    # run 0's encoder reads 1e-4 rad high (58 µm of arc at the elbow): contact comes earlier
    shifted = [dataclasses.replace(runs[0], q_rad=runs[0].q_rad + 1e-4), *runs[1:]]
    plain = base.held_out_cost(shifted, a.noise_)
    own = base.held_out_cost(shifted, a.noise_, refit_per_run=True)
    assert plain - base.cost_ > 500.0, plain  # ≈ 1,250 here
    assert own - base.cost_ < 0.05 * (plain - base.cost_), own


def test_the_position_channels_sampling_lag_is_fitted():
    """A continuous-time robot's position lags the twin's semi-implicit Euler by ≈ dt/2."""
    runs = _runs(seed=22, clock=0.0)
    lag = 5e-4
    for r in runs:
        r.q_rad = r.q_rad - lag * r.qd_rad_s
    noise = data_noise(runs)
    free = TwinFit(loss="linear", max_nfev=60).fit(runs, noise, init=BASE)
    assert free.params_["position_lag_s"] == pytest.approx(lag, abs=1e-4)
    fixed = TwinFit(loss="linear", max_nfev=60, frozen=("position_lag_s",)).fit(
        runs, noise, init={**BASE, "position_lag_s": 0.0}
    )
    assert fixed.fixed_["position_lag_s"] == 0.0

    def position_rms(f):
        return float(np.sqrt(np.mean(np.concatenate([r["position"] for r in f.residuals_]) ** 2)))

    assert position_rms(fixed) > 2.0 * position_rms(free)
    assert fixed.chi2_ > free.chi2_
    # frozen parameters still count in the BIC, so the two compare as the same model
    assert fixed.n_params_ == free.n_params_


def test_the_motion_lead_shifts_the_replayed_motion_in_time():
    runs = _runs(seed=23, clock=0.0)
    base = {**BASE, "position_lag_s": 0.0}
    now = replay(runs, base)
    # a command latency of two robot cycles (20 ms): the same motion two samples later
    late = replay(runs, {**base, "motion_lead_s": -0.02})
    for run, p0, p1 in zip(runs, now, late, strict=True):
        before = run.t_s < 1.0  # the approach, long before the stop command
        k = np.flatnonzero(before)[2:]
        assert np.allclose(p1["velocity"][k], p0["velocity"][k - 2], atol=1e-12)
        assert np.allclose(p1["current"][k], p0["current"][k - 2], atol=1e-9)
        assert np.all(p1["velocity"][:2] == 0.0)
    # a continuous-time robot's reading at t = 0 already sees the start acceleration, which
    # the twin's current shows one 1 ms step later: a lead of one step brings it in (the joint
    # is still at rest there: no friction yet)
    lead = replay(runs, {**base, "motion_lead_s": 1e-3})
    qdd0 = min(SERVO["servo_accel_limit_rad_s2"], float(deg_to_rad(SPEEDS[0])) / SERVO[
        "servo_time_constant_s"
    ])  # fmt: skip
    spike = BASE["inertia_kg_m2"] * qdd0 / BASE["torque_constant_nm_per_a"]  # J·q̈/k_t (A)
    assert lead[0]["current"][0] - now[0]["current"][0] == pytest.approx(spike, rel=0.05)


def test_the_two_mass_link_rings_like_a_damped_oscillator():
    """The joint_compliance extension's link: ë + 2ζω·ė + ω²·e = q̈_motor from rest."""
    from app.core.effects.joint_compliance import link_dynamics

    inertia, rho, k, zeta = 6.0, 0.8, 2.0e4, 0.3
    p = {"compliance_rad_per_nm": 1.0 / k, "link_inertia_fraction": rho, "damping_ratio": zeta}
    step = np.full(3000, 0.5)  # rad/s² from t = 0 (3 s at 1 ms)
    e, edd = link_dynamics(step, inertia, p, 1e-3)
    static = 0.5 * rho * inertia / k  # the link's inertial load J_l·a on the spring (rad)
    assert e[-1] == pytest.approx(static, rel=1e-6)
    overshoot = np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2))
    assert e.max() / static - 1.0 == pytest.approx(overshoot, rel=0.02)
    assert abs(edd[-1]) < 1e-9
    # no link mass: the quasi-static series spring alone (no dynamic part)
    e0, edd0 = link_dynamics(step, inertia, {**p, "link_inertia_fraction": 0.0}, 1e-3)
    assert not e0.any() and not edd0.any()


def test_a_screens_chord_jacobian_holds_only_the_baseline_columns(unstated):
    """Screens replay only the added effect's columns between full Jacobians; seeded with the
    current optimum's baseline columns, the first one is exact at the effect's nested null."""
    from app.mismatch.fit import ChordJacobian

    runs, a = unstated
    base = a.baseline_fit_
    cid = "contact_damping"
    fit = TwinFit(effects=[cid], preset=a.preset_, max_nfev=1).fit(
        runs, a.noise_, init={**base.params_, f"{cid}.damping_s_per_m": 0.0}
    )
    prob = fit.problem_
    z = prob.to_internal(fit.values_)
    exact = prob.jacobian(z)
    # every call exact when refreshed every time
    assert np.array_equal(ChordJacobian(prob, 1)(z), exact)
    # at the null the optimum's baseline columns are this model's: the seed equals the full one
    seeded = ChordJacobian(prob, 4, base.baseline_columns())
    names = prob.names()
    null_z = prob.to_internal(fit._start(prob, {**base.params_, f"{cid}.damping_s_per_m": 0.0}))
    j_seed = seeded(null_z)
    j_full = prob.jacobian(null_z)
    np.testing.assert_allclose(j_seed, j_full, rtol=0, atol=1e-9 * np.abs(j_full).max())
    # away from the seed, the baseline columns are the held ones and the effect's are fresh
    moved = null_z.copy()
    k = names.index(f"{cid}.damping_s_per_m")
    moved[k] += 0.5
    j_moved = seeded(moved)
    fresh = prob.jacobian(moved)
    held = [j for j, (eid, _, _) in enumerate(prob.entries) if eid is None]
    n_rows = sum(r[ch].size for r in fit.residuals_ for ch in r)
    assert np.array_equal(j_moved[:n_rows, held], j_seed[:n_rows, held])
    assert np.array_equal(j_moved[:, k], fresh[:, k])
    assert not np.allclose(fresh[:n_rows, held], j_seed[:n_rows, held])  # they did change
    # the fourth call after the seed is a full refresh again
    seeded(moved), seeded(moved)
    assert np.array_equal(seeded(moved), fresh)


def test_a_chord_screen_ranks_like_the_exact_screen(unstated):
    """A 5-evaluation screen with the chord Jacobian ends within a few BIC of the exact one."""
    _, a = unstated
    base = a.baseline_fit_
    for cid in ("contact_damping", "current_offset_drift", "stream_latency"):
        exact = a._refit(base, [cid], [], cid, 5, null_start=True)
        chord = a._refit(base, [cid], [], cid, 5, null_start=True, chord_refresh=4)
        assert abs(exact.bic_ - chord.bic_) < 20.0, cid
        assert chord.cost_ <= base.cost_ * (1.0 + 1e-6), cid
