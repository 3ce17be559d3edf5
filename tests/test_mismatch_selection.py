"""Selection mechanics of the mismatch analysis: backward elimination, the position channel's
sampling lag, frozen parameters still counted in the BIC."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.params import PlantParams
from app.core.units import deg_to_rad
from app.mismatch.analyse import MismatchAnalyser
from app.mismatch.fit import TwinFit, data_noise
from app.mismatch.replay import run_data_from_bundle
from app.mismatch.simulate import simulate_case

SPEEDS, DRIFTS = [2.0, 4.0, 6.0, 4.0], [0.0, 0.0, 30.0, 60.0]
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
    servo_time_constant_s=0.07,
    servo_accel_limit_rad_s2=0.9,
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
    "servo_time_constant_s": 0.07,
    "servo_accel_limit_rad_s2": 0.9,
}


def _runs(seed=21):
    bundles = simulate_case(PLANT, SPEEDS, DRIFTS, seed=seed, position_noise_rad=2e-6)
    return [run_data_from_bundle(b) for b in bundles]


@pytest.fixture(scope="module")
def clean():
    runs = _runs()
    return runs, MismatchAnalyser().fit(runs)


def test_backward_elimination_drops_an_effect_the_others_do_not_need(clean):
    runs, a = clean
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


def test_the_position_channels_sampling_lag_is_fitted():
    """A continuous-time robot's position lags the twin's semi-implicit Euler by ≈ dt/2."""
    runs = _runs(seed=22)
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
