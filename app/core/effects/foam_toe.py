"""``foam_toe``: the foam's soft low-force toe region at contact onset.

Fitter form: F = F_e·[1 − f·e^(−x/x_t)]. Alternative form: a piecewise-linear toe.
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

#: Indentation of the magnitude (m): mean force deficit over the first 3 mm.
TOE_REF_M = 3e-3


class FoamToePiecewise(Effect):
    """Alternative form: piecewise-linear toe: weight 1 − f up to x_t, ramping to 1 at 2·x_t."""

    effect_id: ClassVar[str] = "foam_toe"

    def __init__(self, toe_fraction: float, toe_length_m: float):
        self.toe_fraction = float(toe_fraction)
        self.toe_length_m = float(toe_length_m)

    def weight(self, x_m):
        ramp = np.clip((np.asarray(x_m, float) - self.toe_length_m) / self.toe_length_m, 0, 1)
        return 1.0 - self.toe_fraction * (1.0 - ramp)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return force_n * self.weight(x_m)

    def magnitude(self) -> float:
        x = np.linspace(0.0, TOE_REF_M, 601)
        return float(np.mean(1.0 - self.weight(x)))


@register_library_effect
class FoamToe(LibraryEffect):
    """Fitter form: soft toe F = F_in·[1 − f·e^(−x/x_t)] for x > 0.

    ``toe_fraction`` f (0–1): the force deficit at first touch; ``toe_length_m`` x_t (m): the
    indentation over which the toe stiffens into the surrogate's curve (1–3 mm).
    """

    effect_id: ClassVar[str] = "foam_toe"
    library_rank: ClassVar[int] = 8
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "foam_toe",
        "soft low-force toe region of the foam at contact onset",
        "The foam's first millimetres are softer than the stiffening curve: contact looks "
        "late and the onset force is low.",
        "F = F_e·[1 − f·e^(−x/x_t)]",
        ("piecewise-linear toe: weight 1 − f up to x_t, ramp to 1 at 2·x_t",),
        (
            ParameterRange("toe_fraction", "1", 0.2, 0.95, "force deficit at first touch"),
            ParameterRange("toe_length_m", "m", 5e-4, 3e-3, "toe length (1–3 mm)"),
        ),
        (("sensor", "P2"), ("current", "P2"), ("sensor", "P3")),
        "mean force deficit over the first 3 mm",
        "1",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (FoamToePiecewise,)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("toe_fraction", "1", 0.0, 0.99, 0.5),
        ParamSpec("toe_length_m", "m", 1e-4, 8e-3, 1.5e-3, log=True),
    )
    fit_null: ClassVar = {"toe_fraction": 0.0}
    replay_stage: ClassVar[str] = "contact"
    contact_rank: ClassVar[int] = 1
    example: ClassVar = {"toe_fraction": 0.6, "toe_length_m": 1.5e-3}

    def __init__(self, toe_fraction: float = 0.6, toe_length_m: float = 1.5e-3):
        if not 0 <= toe_fraction < 1 or toe_length_m <= 0:
            raise ValueError("foam_toe: need 0 ≤ toe_fraction < 1 and toe_length_m > 0")
        self.toe_fraction = float(toe_fraction)
        self.toe_length_m = float(toe_length_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return force_n * (1.0 - self.toe_fraction * np.exp(-np.asarray(x_m) / self.toe_length_m))

    def magnitude(self) -> float:
        xt = self.toe_length_m
        return float(self.toe_fraction * xt * -np.expm1(-TOE_REF_M / xt) / TOE_REF_M)

    @staticmethod
    def replay_contact(force_n, x_m, p, dt_s):
        return force_n * (1.0 - p["toe_fraction"] * np.exp(-x_m / p["toe_length_m"]))

    @classmethod
    def describe(cls, p, u):
        return (
            f"At first touch the foam carries only {100 * (1 - p['toe_fraction']):.0f} % of the "
            f"stiffening curve's force, recovering over "
            f"{plus_minus(p, u, 'toe_length_m', '.2f', 1000)} mm of indentation: contact looks "
            "late and soft."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        f, x = u(0.5, 0.85), u(1e-3, 3e-3)
        if not alternative:
            return cls(toe_fraction=f, toe_length_m=x)
        return FoamToePiecewise(f, x)
