"""The signature-to-noise ratio that labels how visible a concealed benchmark effect is."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.effects import make_effect
from app.core.params import PlantParams
from app.mismatch.signature import (
    DETECTABLE_SNR,
    case_detectable,
    channel_series,
    noise_sigmas,
    signature_snr,
)
from app.mismatch.simulate import simulate_case

SPEEDS = [2.0, 4.0]
DRIFTS = [0.0, 30.0]
PLANT = PlantParams(current_noise_a=0.02, sensor_noise_counts=400.0)
SIGMA = noise_sigmas({"current": 0.02, "position": 2e-6, "sensor": 400.0})


def _case(*effects):
    return simulate_case(PLANT, SPEEDS, DRIFTS, seed=11, effects=list(effects))


def test_the_same_noise_cancels_and_only_the_effect_remains() -> None:
    base = _case()
    creep = _case(make_effect("sensor_creep", beta=0.15, tau_s=2.0))
    for a, b in zip(base, creep, strict=True):
        sa, sb = channel_series(a), channel_series(b)
        # a sensor effect leaves the robot's channels untouched, noise and all
        for ch in ("current", "position", "velocity"):
            assert np.array_equal(sa[ch], sb[ch])
        # before contact the sensor reads the same noisy counts
        early = a.sensor_t_s < a.sensor_t_s[0] + 1.0
        assert np.array_equal(sa["sensor"][early], sb["sensor"][early])
        assert not np.array_equal(sa["sensor"], sb["sensor"])
    sig = signature_snr(creep, base, SIGMA)
    assert sig["by_channel"]["current"] == 0.0 and sig["by_channel"]["sensor"] > 0


def test_snr_grows_with_the_effect_and_separates_visible_from_invisible() -> None:
    base = _case()
    snrs = [
        signature_snr(_case(make_effect("sensor_creep", beta=b, tau_s=2.0)), base, SIGMA)["snr"]
        for b in (0.001, 0.02, 0.15)
    ]
    assert snrs[0] < DETECTABLE_SNR < snrs[2]
    assert snrs[0] < snrs[1] < snrs[2]
    # linear in a small amplitude (the counts are integers: rounding blurs the smallest one)
    assert snrs[2] / snrs[1] == pytest.approx(0.15 / 0.02, rel=0.15)


def test_a_later_stop_shows_in_position_velocity_current_and_force() -> None:
    base = _case()
    late = _case(make_effect("stop_latency", delay_s=0.05))
    sig = signature_snr(late, base, SIGMA)["by_channel"]
    # 50 ms more travel at 2–4 °/s into the surrogate: every channel sees it, well above noise
    assert min(sig.values()) > DETECTABLE_SNR


def test_mismatched_runs_are_refused() -> None:
    base = _case()
    with pytest.raises(ValueError, match="runs"):
        signature_snr(base, base[:1], SIGMA)


def test_noise_sigmas_never_fall_below_the_floor() -> None:
    s = noise_sigmas({"current": 0.0, "sensor": 500.0})
    assert s["current"] > 0 and s["velocity"] > 0 and s["sensor"] == 500.0


def test_case_detectable() -> None:
    assert case_detectable({"effects": []}) is True
    assert case_detectable({"effects": [{"id": "x"}]}) is None
    lab = {"effects": [{"signature_snr": 50.0}, {"signature_snr": 3.0}]}
    assert case_detectable(lab) is False
    assert case_detectable(lab, threshold=2.0) is True


def test_what_the_fitted_baseline_absorbs_is_not_counted_as_identifiable() -> None:
    """A stiffer surrogate is a large signature but a baseline parameter (the elastic law is
    fitted): the fitted baseline leaves almost none of it. Sensor creep is no baseline term:
    most of its signature stays after the fit."""
    from dataclasses import replace

    from app.mismatch.signature import baseline_fit, unabsorbed_snr

    base = _case()
    stiffer = simulate_case(replace(PLANT, stiffness_a_n=14.0), SPEEDS, DRIFTS, seed=11, effects=[])
    creep = _case(make_effect("sensor_creep", beta=0.15, tau_s=2.0))
    assert signature_snr(stiffer, base, SIGMA)["snr"] > 5 * DETECTABLE_SNR
    fit_base = baseline_fit(base, SIGMA)
    absorbed = unabsorbed_snr(baseline_fit(stiffer, SIGMA).chi2_, fit_base.chi2_)
    kept = unabsorbed_snr(baseline_fit(creep, SIGMA).chi2_, fit_base.chi2_)
    assert absorbed < DETECTABLE_SNR < kept
    assert kept > 0.3 * signature_snr(creep, base, SIGMA)["snr"]
    # a warm start from another case's optimum never makes the fit worse than a cold one
    warm = baseline_fit(base, SIGMA, start=baseline_fit(creep, SIGMA))
    assert warm.chi2_ <= fit_base.chi2_ * 1.001 or warm.preset != fit_base.preset
    lab = {"effects": [{"signature_snr": 900.0, "unabsorbed_snr": absorbed}]}
    assert case_detectable(lab) is True
    assert case_detectable(lab, key="unabsorbed_snr") is False
