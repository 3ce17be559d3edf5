"""Tests for the per-run verdict against a body region."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.analysis.iso15066 import get_region
from app.analysis.verdict import verdict

FOREARM = get_region("lower_arm_wrist")  # 160 N quasi-static, 320 N transient


def trace(peak_n: float, steady_n: float, contact_s: float = 1.0, spike_at_s: float = 1.1):
    """1 kHz synthetic trace: 0 before contact, a 20 ms spike to ``peak_n`` at ``spike_at_s``,
    then ``steady_n``."""
    t = np.arange(0.0, 3.0, 0.001)
    f = np.where(t >= contact_s, steady_n, 0.0)
    spike = (t >= spike_at_s) & (t < spike_at_s + 0.02)
    f = np.where(spike, peak_n, f)
    return t, f


def test_pass_with_margins():
    t, f = trace(peak_n=240.0, steady_n=120.0)
    v = verdict(t, f, 1.0, 120.0, FOREARM)
    assert v.passed and v.label == "pass"
    assert v.reasons == []
    assert v.quasi_static_limit_n == 160
    assert v.quasi_static_margin_n == pytest.approx(40.0)
    assert v.quasi_static_margin_pct == pytest.approx(25.0)
    assert v.peak_transient_force_n == pytest.approx(240.0)
    assert v.transient_limit_n == 320
    assert v.transient_margin_n == pytest.approx(80.0)
    assert v.transient_margin_pct == pytest.approx(25.0)
    assert v.transient_window_s == 0.5


def test_quasi_static_failure():
    t, f = trace(peak_n=200.0, steady_n=170.0)
    v = verdict(t, f, 1.0, 170.0, FOREARM)
    assert not v.passed and v.label == "fail"
    assert v.quasi_static_margin_n == pytest.approx(-10.0)
    assert v.quasi_static_margin_pct == pytest.approx(-6.25)
    assert len(v.reasons) == 1
    assert "quasi-static" in v.reasons[0]
    assert "10.0 N" in v.reasons[0]
    assert "160 N" in v.reasons[0]
    # the reason names the region as people read it, not its id
    assert "Lower arm and wrist joint (forearm) limit" in v.reasons[0]
    assert "lower_arm_wrist" not in v.reasons[0]


def test_transient_only_failure():
    t, f = trace(peak_n=350.0, steady_n=100.0)
    v = verdict(t, f, 1.0, 100.0, FOREARM)
    assert not v.passed
    assert v.quasi_static_margin_n > 0
    assert v.transient_margin_n == pytest.approx(-30.0)
    assert len(v.reasons) == 1
    assert "transient" in v.reasons[0]
    assert "30.0 N" in v.reasons[0]
    assert "320 N" in v.reasons[0]


def test_spike_outside_window_is_not_the_transient_peak():
    # Spike 0.8 s after contact: outside the default 0.5 s window.
    t, f = trace(peak_n=400.0, steady_n=100.0, spike_at_s=1.8)
    v = verdict(t, f, 1.0, 100.0, FOREARM)
    assert v.peak_transient_force_n == pytest.approx(100.0)
    assert v.passed
    # A 1 s window includes it.
    wide = verdict(t, f, 1.0, 100.0, FOREARM, transient_window_s=1.0)
    assert wide.peak_transient_force_n == pytest.approx(400.0)
    assert not wide.passed
    assert wide.transient_window_s == 1.0


def test_no_contact_uses_overall_maximum():
    t, f = trace(peak_n=330.0, steady_n=100.0, spike_at_s=2.5)
    v = verdict(t, f, None, 100.0, FOREARM)
    assert not v.contact
    assert v.peak_transient_force_n == pytest.approx(330.0)
    assert not v.passed


def test_both_failures_give_two_reasons():
    t, f = trace(peak_n=400.0, steady_n=200.0)
    v = verdict(t, f, 1.0, 200.0, FOREARM)
    assert not v.passed
    assert len(v.reasons) == 2


def test_value_equal_to_limit_passes():
    t, f = trace(peak_n=320.0, steady_n=160.0)
    v = verdict(t, f, 1.0, 160.0, FOREARM)
    assert v.passed
    assert v.quasi_static_margin_n == 0.0
    assert v.transient_margin_n == 0.0


def test_contact_with_non_permissible_region_fails_even_at_low_force():
    face = get_region("face")
    t, f = trace(peak_n=10.0, steady_n=5.0)
    v = verdict(t, f, 1.0, 5.0, face)
    assert not v.passed
    assert v.transient_limit_n is None
    assert v.transient_margin_n is None
    assert v.transient_margin_pct is None
    assert any("not permissible" in r for r in v.reasons)
    # No detected contact: only the quasi-static check applies.
    quiet = verdict(t, np.zeros_like(f), None, 0.0, face)
    assert quiet.passed


def test_to_dict_round_trips_through_json():
    t, f = trace(peak_n=350.0, steady_n=100.0)
    data = json.loads(json.dumps(verdict(t, f, 1.0, 100.0, FOREARM).to_dict()))
    assert data["label"] == "fail"
    assert data["passed"] is False
    assert data["transient_limit_n"] == 320
    assert data["region_id"] == "lower_arm_wrist"
    assert len(data["reasons"]) == 1


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"force_t_s": np.arange(5.0), "force_n": np.zeros(4)}, "force_t_s and force_n"),
        ({"force_t_s": np.arange(3.0), "force_n": [0.0, np.nan, 1.0]}, "force_n"),
        ({"force_t_s": [0.0, np.inf, 2.0], "force_n": np.zeros(3)}, "force_t_s"),
        ({"force_t_s": [0.0, 2.0, 1.0], "force_n": np.zeros(3)}, "force_t_s"),
        ({"force_t_s": [], "force_n": []}, "force_t_s"),
        ({"steady_state_force_n": float("nan")}, "steady_state_force_n"),
        ({"contact_time_s": float("inf")}, "contact_time_s"),
        ({"contact_time_s": 10.0}, "contact_time_s"),
        ({"transient_window_s": 0.0}, "transient_window_s"),
    ],
)
def test_invalid_inputs_name_the_argument(kwargs, name):
    args = {
        "force_t_s": np.arange(0.0, 3.0, 0.01),
        "force_n": np.zeros(300),
        "contact_time_s": 1.0,
        "steady_state_force_n": 0.0,
        "region": FOREARM,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        verdict(**args)
