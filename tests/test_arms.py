"""Arms for the twin (#11 item 5): the UR10's geometry and the plant defaults come from
``app/core/robots/ur10.py``; a toy arm registered from this test (no module edited) gets its own
J and r from its links, and the twin simulates it."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from app.campaigns import RunSpec, simulate_specs
from app.core.geometry import contact_lever_arm_m, joint1_inertia_kg_m2
from app.core.kinematics import DHLink, diag_inertia
from app.core.params import PlantParams
from app.core.robots import ARMS, Arm, get_arm, register_arm, unregister_arm

#: A planar two-link arm: links of 0.5 m and 0.3 m along x, point masses at their ends.
M1, M2, L1, L2 = 4.0, 2.0, 0.5, 0.3
TOY = Arm(
    name="toy2",
    model="toy planar 2-link",
    links=(
        DHLink(L1, 0.0, 0.0, M1, (0.0, 0.0, 0.0), diag_inertia(0.0, 0.0, 0.0)),
        DHLink(L2, 0.0, 0.0, M2, (0.0, 0.0, 0.0), diag_inertia(0.0, 0.0, 0.0)),
    ),
    test_pose_deg=(0.0, 0.0),
    contact_frame=1,
)


def _hold_force_n(recording) -> float:
    """The true contact force at the end of the hold (N)."""
    return float(np.median(recording.force_true_n[-100:]))


@pytest.fixture
def toy() -> Iterator[Arm]:
    register_arm(TOY)
    try:
        yield TOY
    finally:
        unregister_arm("toy2")


def test_the_ur10_is_an_arm_and_the_defaults_are_its_geometry() -> None:
    ur10 = get_arm("ur10")
    assert ur10.n_joints == 6 and ur10.model == "UR10 CB3"
    assert ur10.lever_arm_m() == contact_lever_arm_m() == pytest.approx(0.5844, abs=1e-4)
    assert ur10.inertia_kg_m2() == joint1_inertia_kg_m2()
    assert PlantParams.for_arm("ur10") == PlantParams()
    with pytest.raises(ValueError, match="unknown arm 'kuka'; known: ur10"):
        get_arm("kuka")
    with pytest.raises(ValueError, match="is registered"):
        register_arm(Arm("ur10", "another", ur10.links, ur10.test_pose_deg, 2))


def test_a_toy_arm_registers_and_the_twin_runs_it(toy: Arm) -> None:
    assert "toy2" in ARMS
    # the geometry is the point-mass textbook answer at both poses
    assert toy.lever_arm_m() == pytest.approx(L1 + L2)
    assert toy.inertia_kg_m2() == pytest.approx(M1 * L1**2 + M2 * (L1 + L2) ** 2)
    folded = toy.inertia_kg_m2((0.0, 90.0))
    assert folded == pytest.approx(M1 * L1**2 + M2 * (L1**2 + L2**2))
    assert toy.lever_arm_m((0.0, 90.0)) == pytest.approx(math.hypot(L1, L2))
    plant = PlantParams.for_arm("toy2", stop_decel_rad_s2=0.8)
    assert plant.inertia_kg_m2 == pytest.approx(toy.inertia_kg_m2())
    assert plant.lever_arm_m == pytest.approx(0.8) and plant.stop_decel_rad_s2 == 0.8
    assert plant.torque_constant_nm_per_a == PlantParams().torque_constant_nm_per_a
    # the twin simulates it: a longer lever arm turns the same stop current into less force
    spec = [RunSpec(4.0, 0.0, False, 0)]
    toy_run = simulate_specs(spec, plant, seed=0)[0]
    ur_run = simulate_specs(spec, PlantParams(stop_decel_rad_s2=0.8), seed=0)[0]
    assert np.isfinite(toy_run.stop_time_s)
    assert 0 < _hold_force_n(toy_run) < _hold_force_n(ur_run)
    with pytest.raises(ValueError, match="one pose angle per link"):
        Arm("bad", "bad", toy.links, (0.0,), 0)
