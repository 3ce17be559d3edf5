"""The batched twin: physics, units, determinism, batched == scalar oracle."""

from __future__ import annotations

import numpy as np
import pytest

from app.core import physics
from app.core.control import PIDGains
from app.core.effects import effect_ids, make_effect
from app.core.effects.tissue_relaxation import TissueRelaxation
from app.core.filters import causal_median
from app.core.geometry import contact_lever_arm_m, joint1_inertia_kg_m2
from app.core.params import PlantParams, twin_device_calibration
from app.core.twin import Conditions, simulate
from app.core.units import deg_to_rad

from .twin_oracle import simulate_one


def test_geometry_lever_arm_and_inertia_are_physical():
    r = contact_lever_arm_m()
    # elbow radius = |a2·cos(θ2)| for the paper's pose
    assert r == pytest.approx(0.612 * abs(np.cos(np.radians(-162.73))), rel=1e-9)
    j = joint1_inertia_kg_m2()
    # bounded by point masses at the farthest link origin (~0.9 m) and above the shoulder link
    assert 1.0 < j < 28.4 * 0.9**2


def test_friction_zero_at_standstill_and_odd_when_moving():
    assert physics.friction_torque_nm(0.0, 15.0, 30.0) == 0.0
    assert physics.friction_torque_nm(0.1, 15.0, 30.0) == pytest.approx(18.0)
    assert physics.friction_torque_nm(-0.1, 15.0, 30.0) == pytest.approx(-18.0)


def test_surrogate_is_stiffening_and_inverse_holds():
    x = np.linspace(0, 0.015, 50)
    f = physics.surrogate_force_n(x, 10.6, 200.0)
    assert np.all(np.diff(f) > 0) and np.all(np.diff(f, 2) > 0)
    assert np.allclose(physics.surrogate_indentation_m(f, 10.6, 200.0), x)
    assert physics.indentation_m(0.1, 0.2, 0.5) == 0.0


def test_median_filter_lags_a_ramp_by_19_5_samples():
    ramp = np.arange(200.0)
    filt = causal_median(ramp, 40)
    assert np.allclose(ramp[60:] - filt[60:], 19.5)
    # before the window fills it is the median of what exists
    assert filt[0] == 0.0 and filt[3] == 1.5


def _paper_batch(**kw):
    return Conditions.paper_units(
        [4.0, 4.0, 4.0, 4.0], [0.0, 30.0, 60.0, 90.0], duration_s=kw.pop("duration_s", 12.0), **kw
    )


def test_stop_rule_fires_on_measured_current_and_joint_comes_to_rest():
    res = simulate(PlantParams(), _paper_batch(), seed=3)
    for i in range(4):
        run = res.run(i)
        k = int(np.searchsorted(run.t_s, run.stop_time_s))
        assert run.current_meas_a[k] > 1.75
        assert np.all(run.current_meas_a[:k] <= 1.75)
        assert np.all(run.qd_rad_s[-100:] == 0.0)
        assert np.all(run.v_cmd_rad_s[k:] == 0.0)


def test_drift_makes_the_stop_later_and_the_force_higher():
    res = simulate(
        PlantParams(current_noise_a=0.0, sensor_noise_counts=0.0), _paper_batch(), seed=1
    )
    assert np.all(np.diff(res.stop_time_s) > 0)
    assert np.all(np.diff(res.final_force_true_n) > 0)


def test_filtered_stop_signal_overshoots_far_more():
    c_meas = Conditions.paper_units(4.0, 0.0, duration_s=8.0)
    c_filt = Conditions.paper_units(4.0, 0.0, duration_s=8.0, stop_signal="filtered")
    f_meas = simulate(PlantParams(), c_meas, seed=0).final_force_true_n[0]
    f_filt = simulate(PlantParams(), c_filt, seed=0).final_force_true_n[0]
    assert f_filt > 3 * f_meas


def test_hold_current_equals_contact_torque_over_kt():
    p = PlantParams(current_noise_a=0.0)
    res = simulate(p, Conditions.paper_units(4.0, 0.0, duration_s=9.0), seed=0)
    run = res.run(0)
    expected = p.lever_arm_m * res.final_force_true_n[0] / p.torque_constant_nm_per_a
    assert run.current_raw_a[-1] == pytest.approx(expected, rel=1e-9)


def test_free_motion_current_is_friction_over_kt():
    p = PlantParams(current_noise_a=0.0)
    res = simulate(p, Conditions.paper_units(4.0, 0.0, duration_s=2.0), seed=0)  # before contact
    w = float(deg_to_rad(4.0))
    expected = (
        p.coulomb_friction_nm + p.viscous_friction_nm_s_per_rad * w
    ) / p.torque_constant_nm_per_a
    assert res.run(0).current_raw_a[-1] == pytest.approx(expected, rel=1e-6)


def test_deterministic_given_seed_and_independent_of_batch():
    c = _paper_batch()
    a = simulate(PlantParams(), c, seed=11)
    b = simulate(PlantParams(), c, seed=11)
    d = simulate(PlantParams(), c, seed=12)
    assert np.array_equal(a.channels["current_raw_a"], b.channels["current_raw_a"])
    assert not np.array_equal(a.channels["current_raw_a"], d.channels["current_raw_a"])
    with pytest.raises(TypeError):
        simulate(PlantParams(), c, 11)  # seed is keyword-only


def test_per_run_parameters_are_arrays_over_runs():
    c = Conditions.paper_units([4.0, 4.0], 0.0, duration_s=9.0)
    res = simulate(PlantParams(stiffness_a_n=np.array([10.6, 21.2])), c, seed=0)
    assert res.final_force_true_n[1] != pytest.approx(res.final_force_true_n[0], rel=0.01)
    with pytest.raises(ValueError, match="stiffness_a_n"):
        simulate(PlantParams(stiffness_a_n=np.array([1.0, 2.0, 3.0])), c, seed=0)


def _oracle_compare(res, i, plant, cond, gains, predictor=None):
    pr = plant.broadcast(res.n_runs).run(i)
    rc = res.run_conditions(i)
    o = simulate_one(
        pr,
        speed=rc["speed_rad_s"],
        drift=rc["drift_a_per_s"],
        comp=rc["compensation"],
        threshold=rc["stop_threshold_a"],
        on_filtered=rc["stop_signal"] == "filtered",
        window=cond.median_window,
        cycle_s=cond.cycle_s,
        duration_s=cond.duration_s,
        dt=cond.physics_dt_s,
        sensor_rate_hz=cond.sensor_rate_hz,
        seed=res.seed,
        index=i,
        gains=gains,
        predictor=predictor,
    )
    run = res.run(i)
    assert np.allclose(run.q_rad, o["q"], rtol=0, atol=1e-12)
    assert np.allclose(run.current_raw_a, o["current_raw"], rtol=0, atol=1e-9)
    assert np.allclose(run.current_filt_a, o["filt"], rtol=0, atol=1e-9)
    assert np.allclose(run.v_cmd_rad_s, o["v_cmd"], rtol=0, atol=1e-12)
    assert np.array_equal(run.sensor_raw, o["raw"])
    assert run.stop_time_s == pytest.approx(o["stop_time"], abs=1e-12, nan_ok=True)


def test_batched_equals_scalar_oracle_without_compensation():
    plant = PlantParams(stiffness_a_n=np.array([10.6, 12.0, 9.0]))
    cond = Conditions.paper_units([4.0, 6.0, 2.0], [0.0, 60.0, 30.0], duration_s=9.0)
    res = simulate(plant, cond, seed=5)
    for i in range(3):
        _oracle_compare(res, i, plant, cond, PIDGains())


def test_batched_equals_scalar_oracle_with_compensation_and_filtered_stop():
    def predictor(t, q, i):  # a smooth stand-in for the net: slower when current reads low
        return (
            np.asarray(deg_to_rad(4.0)) * (0.5 + 0.5 * np.tanh(3 * (i - 0.3))) + 0.0 * t + 0.0 * q
        )

    gains = PIDGains(kp=0.5, ki=1.0, kd=0.01)
    plant = PlantParams()
    cond = Conditions.paper_units(
        [4.0, 4.0],
        [90.0, 30.0],
        compensation=[True, False],
        duration_s=8.0,
        stop_signal="filtered",
    )
    res = simulate(plant, cond, seed=9, gains=gains, predictor=predictor)
    for i in range(2):
        _oracle_compare(res, i, plant, cond, gains, predictor)


def test_compensation_requires_a_predictor():
    with pytest.raises(ValueError, match="predictor"):
        simulate(PlantParams(), Conditions.paper_units(4.0, 0.0, compensation=True), seed=0)


def test_effects_are_switchable_and_leave_the_baseline_untouched():
    assert "tissue_relaxation" in effect_ids()
    c = Conditions.paper_units(4.0, 0.0, duration_s=12.0)
    base = simulate(PlantParams(), c, seed=2)
    again = simulate(PlantParams(), c, seed=2, effects=[])
    relax = simulate(PlantParams(), c, seed=2, effects=[TissueRelaxation(g1=0.3, tau_s=1.0)])
    assert np.array_equal(base.sensor_raw, again.sensor_raw)
    # the relaxed force decays during the hold, the baseline's does not
    f_base, f_relax = base.force_true_n[0], relax.force_true_n[0]
    hold = slice(int(3.5 * 250), None)  # from 3.5 s: after the stop (≈ 2.8 s) and braking
    assert np.ptp(f_base[hold]) < 1e-9
    assert f_relax[hold][0] - f_relax[hold][-1] > 1.0
    assert np.all(np.diff(f_relax[hold]) <= 1e-12)
    with pytest.raises(ValueError, match="unknown effect"):
        make_effect("no_such_effect")


def test_twin_default_calibration_is_consistent_with_the_twin():
    cal = twin_device_calibration()
    p = PlantParams()
    assert cal.force_fit.slope == pytest.approx(1 / p.sensor_gain_counts_per_n)
    counts = p.sensor_gain_counts_per_n * 40.0
    x_mm = 1e3 * physics.surrogate_indentation_m(40.0, p.stiffness_a_n, p.stiffness_b_per_m)
    assert cal.deformation_mm(counts) == pytest.approx(x_mm, abs=0.3)
    assert cal.deformation_fit.r2 > 0.95


def test_bad_conditions_are_rejected_with_names():
    with pytest.raises(ValueError, match="physics_dt_s"):
        simulate(PlantParams(), Conditions.paper_units(4.0, physics_dt_s=0.002), seed=0)
    with pytest.raises(ValueError, match="stop_signal"):
        Conditions.paper_units(4.0, stop_signal="raw")
    with pytest.raises(ValueError, match="different lengths"):
        simulate(PlantParams(), Conditions.paper_units([4.0, 4.0], [0.0, 1.0, 2.0]), seed=0)
