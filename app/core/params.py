"""Parameters of the baseline twin, with defaults calibrated to the paper.

Every field is SI (units in the name). Fields are floats or arrays over runs; the batched twin
broadcasts them to ``(n_runs,)``. How each default was chosen is written next to it; the README
lists them with the paper's targets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from .calibration import INDENTATION_TEST_FORCES_N, DeviceCalibration, LinearFit
from .physics import (
    UR10_J1_INERTIA_A_S2_PER_RAD,
    UR10_J1_TORQUE_CONSTANT_NM_PER_A,
    surrogate_indentation_m,
)
from .robots import Arm, get_arm
from .units import deg_to_rad

#: The paper's arm (app/core/robots/ur10.py): the defaults below are its J and r at the test pose.
_PAPER_ARM = get_arm("ur10")
_LEVER_ARM_M = _PAPER_ARM.lever_arm_m()
_INERTIA_KG_M2 = _PAPER_ARM.inertia_kg_m2()


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of one run (or arrays over runs)."""

    #: J about joint 1 for the paper's pose, from the UR10 link data (geometry.py).
    inertia_kg_m2: float | np.ndarray = _INERTIA_KG_M2
    #: r: joint-1 axis → elbow cap, from the DH parameters (≈ 0.584 m).
    lever_arm_m: float | np.ndarray = _LEVER_ARM_M
    #: k_t (N·m/A, output side). Calibrated: the paper's 1.21 A at ≈ 47 N with the geometric
    #: r gives 22.7 N·m/A. (Petrone et al.'s 13.58 N·m/A would put 47 N at 2.0 A, above the
    #: paper's own 1.75 A stop threshold; see README.)
    torque_constant_nm_per_a: float | np.ndarray = 22.7
    #: Coulomb friction τ_c (N·m): free-motion current ≈ 1.2 A at 1–7 °/s. Calibrated: the
    #: paper's hold current (1.21 A) lies well below its stop threshold (1.75 A) although the
    #: hold force exceeds the force at the stop command, so much of the moving current is
    #: friction.
    coulomb_friction_nm: float | np.ndarray = 25.0
    #: Viscous friction b (N·m·s/rad).
    viscous_friction_nm_s_per_rad: float | np.ndarray = 30.0
    #: Scale s of the identified UR10 sigmoid friction τ_id(q̇) added to the Coulomb + viscous
    #: terms (physics.friction_torque_nm): 0 in the paper-fit preset, 1 in ur10-identified.
    identified_friction_scale: float | np.ndarray = 0.0
    #: Velocity-servo first-order lag τ_v (s) and acceleration limit (rad/s², the speedj `a`):
    #: 1 rad/s² keeps the start transient (J·q̈/k_t) well below the stop threshold at 7 °/s.
    servo_time_constant_s: float | np.ndarray = 0.05
    servo_accel_limit_rad_s2: float | np.ndarray = 1.0
    #: Deceleration after the stop command (rad/s²): a gentle software stopj (the paper does not
    #: state its deceleration); at 4 °/s the joint travels ≈ 2.8 mm of arc while braking, which
    #: is where most of the paper's 47 N arises.
    stop_decel_rad_s2: float | np.ndarray = 0.5
    #: Joint-1 angle at first contact (rad): sets the approach time (2.5 s at 4 °/s).
    contact_angle_rad: float | np.ndarray = float(deg_to_rad(10.0))
    #: Surrogate F = a·(e^{b·x} − 1): a (N), b (1/m).
    stiffness_a_n: float | np.ndarray = 10.9
    stiffness_b_per_m: float | np.ndarray = 196.0
    #: White noise on the robot's raw current reading (A, 1 σ).
    current_noise_a: float | np.ndarray = 0.03
    #: FDC2214: counts per N, white noise (counts, 1 σ), unloaded baseline (counts; the chip
    #: caps a valid single-channel reading near 6.7e7 with f_REF ≤ 35 MHz, see docs).
    sensor_gain_counts_per_n: float | np.ndarray = 1900.0
    sensor_noise_counts: float | np.ndarray = 500.0
    sensor_baseline_counts: float | np.ndarray = 40_000_000.0

    def broadcast(self, n_runs: int) -> PlantParams:
        """All fields as float arrays of shape ``(n_runs,)``."""
        values = {}
        for f in fields(self):
            arr = np.asarray(getattr(self, f.name), dtype=float)
            try:
                values[f.name] = np.broadcast_to(arr, (n_runs,)).copy()
            except ValueError as exc:
                raise ValueError(
                    f"plant parameter {f.name}: shape {arr.shape} does not broadcast to "
                    f"{n_runs} runs"
                ) from exc
        return PlantParams(**values)

    @classmethod
    def for_arm(
        cls, arm: str | Arm, pose_deg: Sequence[float] | None = None, **overrides
    ) -> PlantParams:
        """The plant of ``arm`` (a registered name or an :class:`~app.core.robots.Arm`): J and
        r from its links at ``pose_deg`` (°; its test pose by default), every other parameter
        the calibrated default or ``overrides``. ``for_arm("ur10")`` is ``PlantParams()``."""
        a = get_arm(arm) if isinstance(arm, str) else arm
        geometric = {
            "inertia_kg_m2": a.inertia_kg_m2(pose_deg),
            "lever_arm_m": a.lever_arm_m(pose_deg),
        }
        return cls(**{**geometric, **overrides})

    @classmethod
    def preset(cls, name: str, **overrides) -> PlantParams:
        """The baseline of a named preset (:data:`BASELINE_PRESETS`), with ``overrides``."""
        if name not in BASELINE_PRESETS:
            raise ValueError(
                f"unknown baseline preset {name!r}; choose one of {', '.join(BASELINE_PRESETS)}"
            )
        return cls(**{**BASELINE_PRESETS[name], **overrides})

    def run(self, i: int) -> PlantParams:
        """Scalar parameters of run ``i`` (after :meth:`broadcast`)."""
        return PlantParams(
            **{f.name: float(np.asarray(getattr(self, f.name))[i]) for f in fields(self)}
        )


def twin_device_calibration(plant: PlantParams | None = None) -> DeviceCalibration:
    """The twin's default device calibration, consistent with the twin.

    A virtual indentation test like the paper's (Fig. 7): at the nominal forces 20–60 N take the
    noise-free Δcounts and the surrogate's indentation, and fit force and deformation (mm)
    against Δcounts. Force is linear in counts by construction (R² = 1); deformation is the
    least-squares line through the stiffening curve over that range, as the paper's was.
    """
    p = plant or PlantParams()
    gain = float(np.asarray(p.sensor_gain_counts_per_n))
    forces = np.asarray(INDENTATION_TEST_FORCES_N)
    counts = gain * forces
    x_mm = 1e3 * surrogate_indentation_m(
        forces, float(np.asarray(p.stiffness_a_n)), float(np.asarray(p.stiffness_b_per_m))
    )
    slope, intercept = np.polyfit(counts, x_mm, 1)
    pred = slope * counts + intercept
    r2 = 1.0 - np.sum((x_mm - pred) ** 2) / np.sum((x_mm - x_mm.mean()) ** 2)
    return DeviceCalibration(
        name="twin-default",
        # a noise-free virtual test: the force line is exact (zero covariance)
        force_fit=LinearFit(1.0 / gain, 0.0, 1.0, covariance=((0.0, 0.0), (0.0, 0.0))),
        deformation_fit=LinearFit(float(slope), float(intercept), float(r2)),
        source="virtual indentation test on the twin's surrogate (20–60 N)",
    )


#: Baseline presets (overrides of the PlantParams defaults). ``paper-fit``: the defaults,
#: calibrated to the paper's summary numbers (Coulomb-dominated friction ≈ 1.1–1.3 A at
#: 1–7 °/s, k_t 22.7 N·m/A). ``ur10-identified``: friction, inertia and current gain of a real
#: UR10's joint 1 identified at current level (Petrone et al., IEEE TII 2025: sigmoid friction
#: 0.03 / 0.30 / 0.55 A at 1 / 4 / 7 °/s, J = 0.623 A·s²/rad × 13.58 N·m/A ≈ 8.46 kg·m²,
#: k_t 13.58 N·m/A); contact, servo, stop and sensor as in paper-fit. The two conflict: under
#: the identified model the paper's 1.21 A hold current means ≈ 28 N, and 47 N needs ≈ 2.0 A,
#: above the paper's own 1.75 A stop threshold (README, "Baseline presets").
BASELINE_PRESETS: dict[str, dict[str, float]] = {
    "paper-fit": {},
    "ur10-identified": {
        "inertia_kg_m2": UR10_J1_INERTIA_A_S2_PER_RAD * UR10_J1_TORQUE_CONSTANT_NM_PER_A,
        "torque_constant_nm_per_a": UR10_J1_TORQUE_CONSTANT_NM_PER_A,
        "coulomb_friction_nm": 0.0,
        "viscous_friction_nm_s_per_rad": 0.0,
        "identified_friction_scale": 1.0,
    },
}
