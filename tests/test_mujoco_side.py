"""The twin's collision rebuilt in MuJoCo (app/perf/mujoco_side.py): the same physics gives the
same forces, so the harness's speed ratios compare like with like."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from app.core.params import PlantParams
from app.perf.mujoco_side import (
    MujocoCollision,
    RunSpec,
    build_mjcf,
    fit_native_contact,
    rollout_runs_per_s,
    twin_runs,
)

STREAMS = 6


@pytest.fixture(scope="module")
def twin():
    return twin_runs(RunSpec(), STREAMS)


@pytest.fixture(scope="module")
def native_fit():
    return fit_native_contact()


def _runs(sim: MujocoCollision):
    return [sim.run(RunSpec(stream_id=i)) for i in range(STREAMS)]


def test_force_law_model_holds_the_twins_steady_state_force_within_2_percent(twin) -> None:
    runs = _runs(MujocoCollision(variant="A"))
    stops = np.array([r["stop_time_s"] for r in runs])
    finals = np.array([r["final_force_n"] for r in runs])
    # every run made contact, stopped on the stop rule and holds the surrogate
    assert np.all(np.isfinite(stops)) and np.all(stops > 2.5)
    assert np.all(twin["final_force_n"] > 30.0)
    same_cycle = np.abs(stops - twin["stop_time_s"]) < 0.005
    assert same_cycle.sum() >= STREAMS - 1
    err = (finals[same_cycle] - twin["final_force_n"][same_cycle]) / twin["final_force_n"][
        same_cycle
    ]
    assert np.max(np.abs(err)) < 0.02, err


def test_native_contact_is_fitted_to_the_force_law_and_lands_near_the_twin(
    twin, native_fit
) -> None:
    assert native_fit["max_rel_error"] < 0.10
    law = np.asarray(native_fit["force_law_n"])
    assert law[-1] > 50.0  # the fit spans the paper's forces
    sim = MujocoCollision(variant="B", solref=native_fit["solref"], solimp=native_fit["solimp"])
    runs = _runs(sim)
    finals = np.array([r["final_force_n"] for r in runs])
    stops = np.array([r["stop_time_s"] for r in runs])
    same_cycle = np.abs(stops - twin["stop_time_s"]) < 0.005
    assert same_cycle.sum() >= STREAMS - 1
    err = finals[same_cycle] / twin["final_force_n"][same_cycle] - 1.0
    assert np.max(np.abs(err)) < 0.05, err


def test_a_critically_damped_native_contact_would_stop_early(native_fit) -> None:
    """Why the contact's damping is light: a damper at impact trips the stop rule early."""
    k = -native_fit["solref"][0]
    heavy = MujocoCollision(
        variant="B", solref=(-k, -2.0 * math.sqrt(k)), solimp=native_fit["solimp"]
    ).run(RunSpec())
    light = MujocoCollision(
        variant="B", solref=native_fit["solref"], solimp=native_fit["solimp"]
    ).run(RunSpec())
    assert heavy["stop_time_s"] < light["stop_time_s"] - 0.05
    assert heavy["final_force_n"] < 0.5 * light["final_force_n"]


def test_open_loop_rollout_replays_the_looped_run_exactly(native_fit) -> None:
    sim = MujocoCollision(variant="B", solref=native_fit["solref"], solimp=native_fit["solimp"])
    looped = sim.run(RunSpec(duration_s=3.0), record_controls=True)
    assert looped["controls"].shape == (3000, 3)
    roll = rollout_runs_per_s(sim.model, looped["controls"], n_runs=4, threads=2)
    assert roll["runs_per_s"] > 0
    np.testing.assert_allclose(roll["final_q_rad"], looped["final_q_rad"], rtol=0, atol=1e-12)


def test_the_model_is_built_from_the_plant_and_refuses_an_unknown_variant() -> None:
    stiff = PlantParams(inertia_kg_m2=3.0, coulomb_friction_nm=7.5)
    xml = build_mjcf(stiff, "A")
    assert 'frictionloss="7.5"' in xml and "surrogate" not in xml
    import mujoco

    m = mujoco.MjModel.from_xml_string(xml)
    # the joint's inertia about its axis is J: point mass at the cap + its own inertia
    r = float(stiff.lever_arm_m)
    assert m.body_mass[1] * r**2 + m.body_inertia[1, 2] == pytest.approx(3.0)
    assert "surrogate" in build_mjcf(stiff, "B")
    with pytest.raises(ValueError, match="variant"):
        build_mjcf(stiff, "C")
