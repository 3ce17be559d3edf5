"""``contact_damping``: rate-dependent contact force (Hunt–Crossley-like damping).

Fitter form: F = F_in·(1 + λ·ẋ); the fitter's extended form adds a viscous part c·ẋ in contact
(screened from the start). Alternative form: Kelvin–Voigt F = F_in + c·ẋ.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .base import (
    CandidateInfo,
    Effect,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    plus_minus,
    register_library_effect,
)

#: Operating point of the magnitude: extra force at 40 N elastic force and 40 mm/s
#: indentation rate (r·ω at 4 °/s).
DAMP_REF_FORCE_N = 40.0
DAMP_REF_RATE_M_S = 0.04


class ContactDampingKelvinVoigt(Effect):
    """Alternative form: Kelvin–Voigt F = F_in + c·ẋ while in contact (x > 0), clipped at 0."""

    effect_id: ClassVar[str] = "contact_damping"

    def __init__(self, damping_n_s_per_m: float):
        self.damping_n_s_per_m = float(damping_n_s_per_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return np.where(x_m > 0, np.maximum(force_n + self.damping_n_s_per_m * xd_m_s, 0.0), 0.0)

    def magnitude(self) -> float:
        return self.damping_n_s_per_m * DAMP_REF_RATE_M_S


class ContactDampingCombined(Effect):
    """Fitter's extended form: F = F_in·(1 + λ·ẋ) + c·ẋ while in contact, clipped at 0 (the
    force-proportional and the viscous part together; either may be 0)."""

    effect_id: ClassVar[str] = "contact_damping"

    def __init__(self, damping_s_per_m: float, linear_n_s_per_m: float):
        self.damping_s_per_m = float(damping_s_per_m)
        self.linear_n_s_per_m = float(linear_n_s_per_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        f = force_n * (1.0 + self.damping_s_per_m * xd_m_s) + self.linear_n_s_per_m * xd_m_s
        return np.where(x_m > 0, np.maximum(f, 0.0), 0.0)

    def magnitude(self) -> float:
        return (self.damping_s_per_m * DAMP_REF_FORCE_N + self.linear_n_s_per_m) * DAMP_REF_RATE_M_S


@register_library_effect
class ContactDamping(LibraryEffect):
    """Fitter form: Hunt–Crossley-like damping F = F_in·(1 + λ·ẋ), clipped at 0.

    ``damping_s_per_m`` λ (s/m). Rate-dependent force proportional to the elastic force: no jump
    at contact onset, loading force rises with speed, force steps down when motion stops.
    """

    effect_id: ClassVar[str] = "contact_damping"
    library_rank: ClassVar[int] = 1
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "contact_damping",
        "rate-dependent contact force (Hunt–Crossley-like damping)",
        "Part of the contact force depends on the indentation rate: loading force rises with "
        "speed and steps down when the robot stops.",
        "Hunt–Crossley-like F = F_e·(1 + λ·ẋ)",
        ("Kelvin–Voigt F = F_e + c·ẋ",),
        (ParameterRange("damping_s_per_m", "s/m", 0.5, 30.0, "λ: relative force per m/s of rate"),),
        (("sensor", "P3"), ("sensor", "P4"), ("current", "P4")),
        "damping force at 40 N elastic force and 40 mm/s",
        "N",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (ContactDampingKelvinVoigt,)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("damping_s_per_m", "s/m", 0.0, 200.0, 2.0),
    )
    # a viscous (Kelvin–Voigt) part beside the force-proportional one: damping present at
    # first touch, where the elastic force and with it λ·F·ẋ are still ≈ 0
    fit_extension: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("linear_n_s_per_m", "N·s/m", 0.0, 2000.0, 20.0),
    )
    new_in_extended_form: ClassVar[bool] = True
    fit_null: ClassVar = {"damping_s_per_m": 0.0}
    replay_stage: ClassVar[str] = "contact"
    contact_rank: ClassVar[int] = 2
    example: ClassVar = {"damping_s_per_m": 5.0}

    def __init__(self, damping_s_per_m: float = 3.0):
        self.damping_s_per_m = float(damping_s_per_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return np.maximum(force_n * (1.0 + self.damping_s_per_m * xd_m_s), 0.0)

    def magnitude(self) -> float:
        return self.damping_s_per_m * DAMP_REF_FORCE_N * DAMP_REF_RATE_M_S

    @staticmethod
    def replay_contact(force_n, x_m, p, dt_s):
        xd = np.diff(x_m, prepend=0.0) / dt_s
        f = force_n * (1.0 + p["damping_s_per_m"] * xd)
        if "linear_n_s_per_m" in p:  # the extended form's viscous part, in contact only
            f = f + np.where(x_m > 0.0, p["linear_n_s_per_m"] * xd, 0.0)
        return np.maximum(f, 0.0)

    @classmethod
    def from_fit(cls, params, base, lever_arm_m):
        if "linear_n_s_per_m" in params:
            return ContactDampingCombined(params["damping_s_per_m"], params["linear_n_s_per_m"])
        return cls(**params)

    @classmethod
    def describe(cls, p, u):
        text = (
            f"The contact force rises by {plus_minus(p, u, 'damping_s_per_m', '.2f')} × the "
            "indentation rate (s/m) relative to the elastic force: at 40 mm/s that is "
            f"{p['damping_s_per_m'] * 4:.1f} % more force while loading, lost when the robot "
            "stops."
        )
        if "linear_n_s_per_m" in p:
            text += (
                f" A viscous part of {plus_minus(p, u, 'linear_n_s_per_m', '.3g')} N·s/m adds "
                f"{p['linear_n_s_per_m'] * 0.04:.2f} N at 40 mm/s from first touch on."
            )
        return text

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        if not alternative:
            return cls(damping_s_per_m=u(2.0, 8.0))
        return ContactDampingKelvinVoigt(u(80.0, 300.0))
