"""The shared controller: drift injection, stop latch, PID sign, clamp and anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.control import BatchedController, DriftObserver, PIDGains, StopRule

V_SET = 0.07  # rad/s


def _ctrl(predict, n=1, gains=None, drift=0.0, threshold=1.75, filtered=False, comp=True):
    return BatchedController(
        n,
        cycle_s=0.01,
        speed_set_rad_s=np.full(n, V_SET),
        drift_a_per_s=np.full(n, drift),
        compensation=np.full(n, comp),
        stop_threshold_a=np.full(n, threshold),
        stop_on_filtered=np.full(n, filtered),
        median_window=40,
        gains=gains or PIDGains(kp=0.5, ki=0.0, engage_after_s=1.0),
        predictor=predict,
    )


def _const(v):
    return lambda t, q, i: np.full(np.shape(t), v)


def test_drift_is_subtracted_from_the_raw_reading():
    c = _ctrl(None, comp=False, drift=0.09)
    out = c.step(2.0, np.zeros(1), np.zeros(1), np.array([1.0]))
    assert out["current_meas_a"][0] == pytest.approx(1.0 - 0.09 * 2.0)


def test_negative_error_slows_and_positive_error_speeds_up():
    slow = _ctrl(_const(0.5 * V_SET)).step(1.5, np.zeros(1), np.full(1, V_SET), np.ones(1))
    fast = _ctrl(_const(1.5 * V_SET)).step(1.5, np.zeros(1), np.full(1, V_SET), np.ones(1))
    assert slow["v_cmd_rad_s"][0] == pytest.approx(V_SET - 0.5 * 0.5 * V_SET)
    assert fast["v_cmd_rad_s"][0] == pytest.approx(V_SET + 0.5 * 0.5 * V_SET)


def test_output_is_clamped_to_zero_and_v_max():
    g = PIDGains(kp=10.0, ki=0.0, v_max_rad_s=0.1, engage_after_s=0.0)
    low = _ctrl(_const(-1.0), gains=g).step(0.5, np.zeros(1), np.full(1, V_SET), np.ones(1))
    high = _ctrl(_const(1.0), gains=g).step(0.5, np.zeros(1), np.full(1, V_SET), np.ones(1))
    assert low["v_cmd_rad_s"][0] == 0.0
    assert high["v_cmd_rad_s"][0] == 0.1


def test_integrator_does_not_wind_up_while_saturated():
    g = PIDGains(kp=0.0, ki=50.0, v_max_rad_s=0.1, engage_after_s=0.0, integral_limit_rad=1.0)
    c = _ctrl(_const(-1.0), gains=g)
    for k in range(100):  # saturated at 0 the whole time
        c.step(0.01 * k, np.zeros(1), np.full(1, V_SET), np.ones(1))
    frozen = c.integral.copy()
    assert c.v_cmd[0] == 0.0
    # one cycle integrates (the output was not yet saturated), then the integrator freezes
    # (without anti-windup it would reach the −1 rad clamp after 100 cycles)
    assert frozen[0] == pytest.approx(-(1.0 + V_SET) * 0.01)
    c.predictor = _const(2 * V_SET)  # error turns positive: recovers within ~13 cycles
    for k in range(100, 120):  # (a wound-up integrator at −1 rad would need ~1,400)
        out = c.step(0.01 * k, np.zeros(1), np.full(1, V_SET), np.ones(1))
    assert out["v_cmd_rad_s"][0] > 0.0


def test_compensator_waits_for_the_start_ramp():
    c = _ctrl(_const(0.0), gains=PIDGains(kp=1.0, ki=1.0, engage_after_s=1.0))
    before = c.step(0.5, np.zeros(1), np.zeros(1), np.ones(1))
    assert before["v_cmd_rad_s"][0] == V_SET
    assert np.isfinite(before["v_pred_rad_s"][0])
    after = c.step(1.0, np.zeros(1), np.full(1, V_SET), np.ones(1))
    assert after["v_cmd_rad_s"][0] < V_SET


def test_stop_latches_and_zeroes_the_command():
    c = _ctrl(None, comp=False)
    c.step(0.0, np.zeros(1), np.zeros(1), np.array([1.0]))
    out = c.step(0.01, np.zeros(1), np.zeros(1), np.array([1.8]))
    assert out["stopped"][0] and c.stop_time_s[0] == pytest.approx(0.01)
    out = c.step(0.02, np.zeros(1), np.zeros(1), np.array([0.0]))  # stays stopped
    assert out["stopped"][0] and out["v_cmd_rad_s"][0] == 0.0
    assert c.stop_time_s[0] == pytest.approx(0.01)


def test_stop_on_filtered_waits_for_the_median():
    c = _ctrl(None, comp=False, filtered=True)
    for k in range(10):
        out = c.step(0.01 * k, np.zeros(1), np.zeros(1), np.array([1.0]))
    out = c.step(0.1, np.zeros(1), np.zeros(1), np.array([5.0]))  # one spike: median unmoved
    assert not out["stopped"][0]


def test_stop_rule_validates_its_signal():
    with pytest.raises(ValueError, match="stop signal"):
        StopRule(signal="raw")
    with pytest.raises(ValueError, match="median_window"):
        StopRule(median_window=0)


# --- drift-observer variant ------------------------------------------------------------------

C0, C1 = 1.10, 1.32  # free-motion current c0 + c1·v (A, A per rad/s)


def _observer_ctrl(drift, n=1, comp=True):
    return BatchedController(
        n,
        cycle_s=0.01,
        speed_set_rad_s=np.full(n, V_SET),
        drift_a_per_s=np.full(n, drift),
        compensation=np.full(n, comp),
        stop_threshold_a=np.full(n, 1.75),
        stop_on_filtered=np.full(n, False),
        median_window=40,
        gains=PIDGains(),
        predictor=None,
        observer=DriftObserver(free_current_a=C0, free_current_a_s_per_rad=C1),
    )


def test_observer_recovers_the_drift_and_corrects_the_reading():
    rng = np.random.default_rng(3)
    drift = np.array([0.0, 0.03, 0.09])
    c = _observer_ctrl(drift, n=3)
    free = C0 + C1 * V_SET
    for k in range(250):  # 2.5 s of free motion, noisy reading
        out = c.step(k * 0.01, np.zeros(3), np.full(3, V_SET), free + 0.03 * rng.standard_normal(3))
    assert c.drift_hat_a_s == pytest.approx(drift, abs=0.005)
    assert not c.observer_frozen.any()
    corrected = out["current_corrected_a"] - (out["current_meas_a"] + drift * 2.49)
    assert np.abs(corrected).max() < 0.015  # the correction undoes the drift to ±15 mA
    assert np.isnan(out["v_pred_rad_s"]).all()  # no net, no PID: the command stays v_set
    assert out["v_cmd_rad_s"] == pytest.approx(np.full(3, V_SET))


def test_observer_freezes_at_contact_and_the_stop_sees_the_corrected_reading():
    c = _observer_ctrl(0.09)
    free = C0 + C1 * V_SET
    t = 0.0
    for k in range(250):
        t = k * 0.01
        c.step(t, np.zeros(1), np.full(1, V_SET), np.array([free]))
    estimate = float(c.drift_hat_a_s[0])
    # contact: the raw current ramps up 6.5 A/s; the estimate must not follow it
    raw = free
    while not c.stopped[0]:
        t += 0.01
        raw += 0.065
        c.step(t, np.zeros(1), np.full(1, V_SET), np.array([raw]))
    assert c.observer_frozen[0]
    assert estimate == pytest.approx(0.09, abs=1e-6)
    # a few contact samples pass the smoothed detector: the estimate moves by < 3 mA/s
    assert float(c.drift_hat_a_s[0]) == pytest.approx(estimate, abs=0.003)
    # the stop fired on the raw current (≈ 1.75 A), not 1.75 A + drift·t
    assert raw == pytest.approx(1.75, abs=0.07)


def test_observer_leaves_uncompensated_runs_alone():
    c = _observer_ctrl(0.09, comp=False)
    for k in range(200):
        out = c.step(k * 0.01, np.zeros(1), np.full(1, V_SET), np.array([1.2]))
    assert out["current_corrected_a"] == pytest.approx(out["current_meas_a"])
    assert c.drift_hat_a_s[0] == 0.0


def test_observer_validates_its_settings():
    with pytest.raises(ValueError, match="smoothing"):
        DriftObserver(1.0, 1.0, smoothing=0.0)
    with pytest.raises(ValueError, match="freeze_above_a"):
        DriftObserver(1.0, 1.0, freeze_above_a=0.0)
