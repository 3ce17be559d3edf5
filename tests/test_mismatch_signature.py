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
