"""Joint 1 of the collision twin as a single-run, steppable plant (for device backends).

The batched twin (:func:`app.core.twin.simulate`) advances N runs together; the devices need one
run stepped by whoever drives it (the sim robot's ``read_state``, the fake UR's clock). This class
uses the same elementary physics (:mod:`app.core.physics`) in the same order per physics step:

1. indentation and contact force at the current q;
2. (when sampled) motor current I = (J·q̈ + τ_f(q̇) + r·F)/k_t from the previous step's q̈;
3. q̈ from the velocity servo (first-order lag, acceleration limit) or, while braking, constant
   deceleration to rest; then q̇ and q are integrated (semi-implicit Euler, as the twin).

SI throughout: rad, rad/s, rad/s², N, m, A, s.
"""

from __future__ import annotations

import math

import numpy as np

from app.core import physics
from app.core.params import PlantParams


def _f(x: object) -> float:
    return float(np.asarray(x))


class TwinJoint1:
    """One run's joint-1 state and contact.

    Args:
        plant: scalar parameters (the defaults are the paper-calibrated twin).
        q0_rad: joint-1 start angle, rad (at rest).
    """

    def __init__(self, plant: PlantParams, q0_rad: float = 0.0) -> None:
        self.p = plant
        self._j = _f(plant.inertia_kg_m2)
        self._r = _f(plant.lever_arm_m)
        self._kt = _f(plant.torque_constant_nm_per_a)
        self._tc = _f(plant.coulomb_friction_nm)
        self._b = _f(plant.viscous_friction_nm_s_per_rad)
        self._s_id = _f(plant.identified_friction_scale)
        self._tau = _f(plant.servo_time_constant_s)
        self._servo_limit = _f(plant.servo_accel_limit_rad_s2)
        self._qc = _f(plant.contact_angle_rad)
        self._ka = _f(plant.stiffness_a_n)
        self._kb = _f(plant.stiffness_b_per_m)
        self.reset(q0_rad)

    def reset(self, q0_rad: float) -> None:
        """At rest at ``q0_rad`` (rad)."""
        self.q_rad = float(q0_rad)
        self.qd_rad_s = 0.0
        self.qdd_rad_s2 = 0.0
        self.force_n = self._force(self.q_rad)

    @property
    def servo_accel_limit_rad_s2(self) -> float:
        """The servo's acceleration limit, rad/s²."""
        return self._servo_limit

    def _force(self, q: float) -> float:
        x = _f(physics.indentation_m(q, self._qc, self._r))
        return _f(physics.surrogate_force_n(x, self._ka, self._kb))

    def indentation_m(self) -> float:
        """Surrogate indentation at the current q, m."""
        return _f(physics.indentation_m(self.q_rad, self._qc, self._r))

    def current_a(self) -> float:
        """Noise-free motor current at the current state (previous step's q̈), A."""
        friction = _f(physics.friction_torque_nm(self.qd_rad_s, self._tc, self._b, self._s_id))
        return _f(
            physics.motor_current_a(
                self._j, self.qdd_rad_s2, friction, self._r, self.force_n, self._kt
            )
        )

    def step(
        self,
        dt_s: float,
        qd_cmd_rad_s: float,
        accel_limit_rad_s2: float,
        brake_decel_rad_s2: float | None = None,
    ) -> None:
        """One physics step of ``dt_s`` s towards ``qd_cmd_rad_s`` (servo, |q̈| ≤ the smaller of
        ``accel_limit_rad_s2`` and the servo limit), or braking at ``brake_decel_rad_s2``."""
        if brake_decel_rad_s2 is not None:
            qdd = _f(physics.braking_acceleration_rad_s2(self.qd_rad_s, brake_decel_rad_s2, dt_s))
        else:
            limit = min(float(accel_limit_rad_s2), self._servo_limit)
            qdd = _f(
                physics.servo_acceleration_rad_s2(self.qd_rad_s, qd_cmd_rad_s, self._tau, limit)
            )
        self.qdd_rad_s2 = qdd
        self.qd_rad_s = self.qd_rad_s + qdd * dt_s
        self.q_rad = self.q_rad + self.qd_rad_s * dt_s
        self.force_n = self._force(self.q_rad)

    def sensor_counts(self, noise_counts: float) -> int:
        """FDC2214 counts for the current force plus ``noise_counts``, quantised to 28 bits."""
        counts = physics.sensor_counts(
            self.force_n,
            _f(self.p.sensor_baseline_counts),
            _f(self.p.sensor_gain_counts_per_n),
        )
        return int(physics.quantise_counts(_f(counts) + noise_counts))


def substeps(dt_s: float, physics_dt_s: float = 1e-3) -> tuple[int, float]:
    """Split ``dt_s`` into ``n`` equal physics steps of at most ``physics_dt_s``: ``(n, dt)``."""
    n = max(1, math.ceil(dt_s / physics_dt_s - 1e-9))
    return n, dt_s / n
