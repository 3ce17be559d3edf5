"""``current_offset_drift``: the current sensor's offset drifting during the run (thermal).

Fitter form: o(t) = ȯ·t. Alternative form: a thermal approach o_∞·(1 − e^(−t/τ)).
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

#: Time of the magnitude (s): offset change over the first 8 s.
DRIFT_REF_S = 8.0


class CurrentOffsetDriftThermal(Effect):
    """Alternative form: thermal approach o(t) = o_∞·(1 − e^(−t/τ))."""

    effect_id: ClassVar[str] = "current_offset_drift"

    def __init__(self, final_offset_a: float, tau_s: float):
        self.final_offset_a, self.tau_s = float(final_offset_a), float(tau_s)

    def current_offset_a(self, t_s):
        return self.final_offset_a * -np.expm1(-t_s / self.tau_s)

    def magnitude(self) -> float:
        return float(self.current_offset_a(DRIFT_REF_S))


@register_library_effect
class CurrentOffsetDrift(LibraryEffect):
    """Fitter form: the current reading's offset drifts linearly, o(t) = ȯ·t (A).

    ``rate_a_per_s`` ȯ (A/s), beyond the injected drift (the injected drift acts on the
    controller's measured reading, not on the raw current).
    """

    effect_id: ClassVar[str] = "current_offset_drift"
    library_rank: ClassVar[int] = 5
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "current_offset_drift",
        "current-sensor offset drifting during the run (thermal)",
        "The current sensor's offset changes during the run beyond the injected drift: the "
        "current changes with time at constant speed and in the hold while the force sensor "
        "is unaffected.",
        "o(t) = ȯ·t",
        ("thermal approach o_∞·(1 − e^(−t/τ))",),
        (ParameterRange("rate_a_per_s", "A/s", -0.02, 0.02, "offset drift rate"),),
        (("current", "P1"), ("current", "P5")),
        "offset change over the first 8 s",
        "A",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (CurrentOffsetDriftThermal,)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("rate_a_per_s", "A/s", -0.1, 0.1, 0.0),
    )
    replay_stage: ClassVar[str] = "current"
    example: ClassVar = {"rate_a_per_s": 0.004}

    def __init__(self, rate_a_per_s: float = 0.003):
        self.rate_a_per_s = float(rate_a_per_s)

    def current_offset_a(self, t_s):
        return self.rate_a_per_s * t_s

    def magnitude(self) -> float:
        return self.rate_a_per_s * DRIFT_REF_S

    @staticmethod
    def replay_current(current_a, t_s, p):
        return current_a + p["rate_a_per_s"] * t_s

    @classmethod
    def describe(cls, p, u):
        return (
            "The current reading's offset drifts by "
            f"{plus_minus(p, u, 'rate_a_per_s', '.2f', 1000)} mA/s during each run, beyond the "
            "injected drift; the force sensor does not see it."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        if not alternative:
            return cls(rate_a_per_s=ctx.sign * u(0.003, 0.01))
        return CurrentOffsetDriftThermal(ctx.sign * u(0.04, 0.1), u(2.0, 8.0))
