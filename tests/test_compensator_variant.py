"""Issue #10 item 4: the compensators over seeds.

The ``drift-observer`` variant holds the compensated force flat over 0–90 mA/s on seeds that
were not used to design it (design: calibration seed 10, noise seed 99; the fixed-gain design
used seeds 10–19), and the paper's gain rule never sees the evaluation noise seed.
"""

from __future__ import annotations

import numpy as np
import pytest

import app.compensator as compensator
from app.campaigns import calibration_campaign, evaluation_campaign, run_campaign
from app.compensator import compensator_gains, fit_drift_observer
from app.core.params import PlantParams
from app.jobs.training import campaign_gains
from app.nn.velocity_net import NumpyMLP
from app.replication import flatness, summarise_conditions

PLANT = PlantParams()


@pytest.fixture(scope="module")
def observer():
    """The variant calibrated on a held-out calibration seed (the replication's path)."""
    return fit_drift_observer(run_campaign(calibration_campaign(), PLANT, seed=23))


def test_free_motion_model_matches_the_twins_friction(observer):
    kt = PLANT.torque_constant_nm_per_a
    assert observer.free_current_a == pytest.approx(PLANT.coulomb_friction_nm / kt, rel=0.02)
    assert observer.free_current_a_s_per_rad == pytest.approx(
        PLANT.viscous_friction_nm_s_per_rad / kt, rel=0.10
    )


@pytest.mark.parametrize("noise_seed", [25, 31])
def test_variant_holds_the_force_flat_on_held_out_seeds(observer, noise_seed):
    ev = run_campaign(evaluation_campaign(8), PLANT, seed=noise_seed, observer=observer)
    f = flatness(summarise_conditions(ev))
    assert np.ptp(f["force_off_n"]) / np.mean(f["force_off_n"]) > 0.2  # drift matters
    assert f["spread"] <= 0.10
    assert f["no_drift_ratio"] == pytest.approx(1.0, abs=0.10)


def _tiny_net(seed: int) -> NumpyMLP:
    rng = np.random.default_rng(seed)
    return NumpyMLP(
        W1=rng.standard_normal((4, 3)),
        b1=rng.standard_normal(4),
        W2=0.01 * rng.standard_normal((1, 4)),
        b2=[0.0],
        x_mean=[3.0, 0.1, 1.2],
        x_std=[2.0, 0.05, 0.1],
        y_mean=0.07,
        y_std=0.03,
    )


def test_gain_rule_never_sees_the_evaluation_seed(monkeypatch):
    seen: list[int] = []
    real = compensator.simulate

    def spy(*args, **kwargs):
        seen.append(kwargs["seed"])
        return real(*args, **kwargs)

    monkeypatch.setattr(compensator, "simulate", spy)
    compensator_gains(_tiny_net(0), PLANT, seed=40, kp_grid=(0.0, 0.1), ki_grid=(0.2,))
    assert seen and set(seen) == {41}  # the tuning seed; the evaluation runs on 42


def test_web_training_stage_uses_the_cli_rule():
    mlp = _tiny_net(1)
    grid = {"gain_grid_kp": [0.0, 0.1], "gain_grid_ki": [0.2, 0.5]}
    web, _ = campaign_gains(grid, mlp, seed=5)
    cli, _ = compensator_gains(mlp, PLANT, seed=5, kp_grid=(0.0, 0.1), ki_grid=(0.2, 0.5))
    assert (web.kp, web.ki, web.kd) == (cli.kp, cli.ki, cli.kd)


def test_the_web_trains_the_cli_net_by_default() -> None:
    """The same seed gives the same gains on the web and the CLI only if both train the same
    net: the web's training defaults are the replication's NET_KWARGS."""
    from app.compensator import NET_KWARGS
    from app.jobs.campaigns import TrainingOptions
    from app.jobs.training import _net_kwargs
    from app.web.schemas import TrainingIn

    web = TrainingIn()
    assert {k: getattr(web, k) for k in NET_KWARGS} == NET_KWARGS
    assert {k: getattr(TrainingOptions(), k) for k in NET_KWARGS} == NET_KWARGS
    assert _net_kwargs({}) == NET_KWARGS
