"""``stribeck_friction``: friction rising at low speed.

Fitter form: Δτ·e^(−|q̇|/v_s)·sgn q̇ on top of the baseline's friction. Alternative form: the
Stribeck curve with an exponent δ ≠ 1. (The identified UR10's sigmoid friction is a baseline
preset of the analysis, not this effect.)
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .base import (
    CandidateInfo,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    plus_minus,
    register_library_effect,
)

#: Speeds of the magnitude (rad/s): 2, 4 and 6 °/s.
STRIBECK_REF_SPEEDS_RAD_S = (0.035, 0.070, 0.105)


@register_library_effect
class StribeckFriction(LibraryEffect):
    """Fitter form: Stribeck rise Δτ·e^(−|q̇|/v_s)·sgn q̇ on top of Coulomb + viscous (δ = 1).

    ``delta_torque_nm`` Δτ = τ_s − τ_c (N·m), ``stribeck_speed_rad_s`` v_s (rad/s); 0 at rest.
    """

    effect_id: ClassVar[str] = "stribeck_friction"
    exponent: ClassVar[float] = 1.0
    library_rank: ClassVar[int] = 2
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "stribeck_friction",
        "friction rising at low speed (Stribeck)",
        "Joint friction is not Coulomb + viscous: it rises at low speed, so the free-motion "
        "current is not affine in the commanded speed across runs.",
        "Δτ·e^(−|ω|/v_s)·sgn ω on top of τ_c·sgn ω + b·ω",
        ("Stribeck curve with exponent δ 0.5–2",),
        (
            ParameterRange("delta_torque_nm", "N·m", 0.5, 15.0, "static minus Coulomb torque"),
            ParameterRange("stribeck_speed_rad_s", "rad/s", 0.005, 0.2, "Stribeck speed v_s"),
        ),
        (("current", "P1"), ("current", "P4")),
        "torque curvature (mean at 2 and 6 °/s minus at 4 °/s)",
        "N·m",
    )
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("delta_torque_nm", "N·m", 0.0, 60.0, 3.0),
        ParamSpec("stribeck_speed_rad_s", "rad/s", 0.002, 0.5, 0.04, log=True),
    )
    fit_null: ClassVar = {"delta_torque_nm": 0.0}
    replay_stage: ClassVar[str] = "torque"
    example: ClassVar = {"delta_torque_nm": 5.0, "stribeck_speed_rad_s": 0.04}

    def __init__(self, delta_torque_nm: float = 5.0, stribeck_speed_rad_s: float = 0.04):
        self.delta_torque_nm = float(delta_torque_nm)
        self.stribeck_speed_rad_s = float(stribeck_speed_rad_s)

    def _curve(self, speed):
        return self.delta_torque_nm * np.exp(
            -((np.abs(speed) / self.stribeck_speed_rad_s) ** self.exponent)
        )

    def joint_torque_nm(self, q_rad, qd_rad_s):
        qd = np.asarray(qd_rad_s, float)
        return np.where(qd != 0.0, self._curve(qd) * np.sign(qd), 0.0)

    def magnitude(self) -> float:
        lo, mid, hi = (float(self._curve(s)) for s in STRIBECK_REF_SPEEDS_RAD_S)
        return 0.5 * (lo + hi) - mid

    @staticmethod
    def replay_torque(torque_nm, q_rad, qd_rad_s, p):
        curve = p["delta_torque_nm"] * np.exp(-np.abs(qd_rad_s) / p["stribeck_speed_rad_s"])
        return torque_nm + np.where(qd_rad_s != 0.0, curve * np.sign(qd_rad_s), 0.0)

    @classmethod
    def describe(cls, p, u):
        return (
            "Friction exceeds Coulomb + viscous by up to "
            f"{plus_minus(p, u, 'delta_torque_nm', '.2f')} N·m at low speed, fading over a "
            f"Stribeck speed of {plus_minus(p, u, 'stribeck_speed_rad_s', '.3f')} rad/s, so the "
            "free-motion current is not affine in the set speed."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        d, vs = u(3.0, 10.0), u(0.02, 0.06)
        if not alternative:
            return cls(delta_torque_nm=d, stribeck_speed_rad_s=vs)
        ex = u(0.5, 0.8) if rng.random() < 0.5 else u(1.3, 2.0)
        return StribeckFrictionExponent(d, vs, ex)


class StribeckFrictionExponent(StribeckFriction):
    """Alternative form: Stribeck curve with exponent δ ≠ 1 (0.5–2)."""

    def __init__(self, delta_torque_nm: float, stribeck_speed_rad_s: float, exponent: float):
        super().__init__(delta_torque_nm, stribeck_speed_rad_s)
        self.exponent = float(exponent)  # type: ignore[misc]


StribeckFriction.alternatives = (StribeckFrictionExponent,)
