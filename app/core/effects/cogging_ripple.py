"""``cogging_ripple``: position-periodic torque ripple (cogging / harmonic-drive error).

Fitter form: A_c·cos(n·q) + A_s·sin(n·q). Alternative form: the fundamental plus 2nd and 3rd
harmonics.
"""

from __future__ import annotations

from collections.abc import Sequence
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


class CoggingRippleHarmonics(Effect):
    """Alternative form: Σ_k A_k·sin(k·n·q + φ_k), fundamental plus harmonics."""

    effect_id: ClassVar[str] = "cogging_ripple"

    def __init__(
        self, amplitudes_nm: Sequence[float], phases_rad: Sequence[float], wavenumber_per_rad: float
    ):
        self.amplitudes_nm = tuple(float(a) for a in amplitudes_nm)
        self.phases_rad = tuple(float(p) for p in phases_rad)
        self.wavenumber_per_rad = float(wavenumber_per_rad)

    def joint_torque_nm(self, q_rad, qd_rad_s):
        ph = self.wavenumber_per_rad * np.asarray(q_rad, float)
        return sum(
            a * np.sin((k + 1) * ph + p)
            for k, (a, p) in enumerate(zip(self.amplitudes_nm, self.phases_rad, strict=True))
        )

    def magnitude(self) -> float:
        return self.amplitudes_nm[0]


@register_library_effect
class CoggingRipple(LibraryEffect):
    """Fitter form: pure sinusoidal position ripple A_c·cos(n·q) + A_s·sin(n·q) (N·m).

    ``wavenumber_per_rad`` n (angular wavenumber: ripple phase per rad of joint angle; ≈ 200
    for a ~100:1 harmonic drive with its error at 2× wave-generator speed, i.e. 0.5–4 Hz at
    1–7 °/s), ``cos_nm``, ``sin_nm`` amplitudes (N·m).
    """

    effect_id: ClassVar[str] = "cogging_ripple"
    library_rank: ClassVar[int] = 3
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "cogging_ripple",
        "position-periodic torque ripple (cogging / harmonic-drive error)",
        "The motor's cogging and the harmonic drive's transmission error add a torque that is "
        "periodic in joint angle; in free motion the current ripples at a frequency that "
        "scales with speed (0.5–4 Hz at 1–7 °/s).",
        "A_c·cos(n·q) + A_s·sin(n·q)",
        ("fundamental plus 2nd and 3rd harmonics Σ A_k sin(k·n·q + φ_k)",),
        (
            ParameterRange("cos_nm", "N·m", -3.0, 3.0, "cosine amplitude"),
            ParameterRange("sin_nm", "N·m", -3.0, 3.0, "sine amplitude"),
            ParameterRange("wavenumber_per_rad", "1/rad", 100.0, 400.0, "ripple periods per rad"),
        ),
        (("current", "P1"), ("current", "P3")),
        "ripple amplitude of the fundamental",
        "N·m",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (CoggingRippleHarmonics,)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("cos_nm", "N·m", -10.0, 10.0, 0.0),
        ParamSpec("sin_nm", "N·m", -10.0, 10.0, 0.0),
        ParamSpec("wavenumber_per_rad", "1/rad", 60.0, 500.0, 200.0),
    )
    replay_stage: ClassVar[str] = "torque"
    example: ClassVar = {"cos_nm": 0.6, "sin_nm": -0.3, "wavenumber_per_rad": 200.0}

    def __init__(self, cos_nm: float = 0.5, sin_nm: float = 0.0, wavenumber_per_rad: float = 200.0):
        self.cos_nm, self.sin_nm = float(cos_nm), float(sin_nm)
        self.wavenumber_per_rad = float(wavenumber_per_rad)

    def joint_torque_nm(self, q_rad, qd_rad_s):
        ph = self.wavenumber_per_rad * np.asarray(q_rad, float)
        return self.cos_nm * np.cos(ph) + self.sin_nm * np.sin(ph)

    def magnitude(self) -> float:
        return float(np.hypot(self.cos_nm, self.sin_nm))

    @staticmethod
    def replay_torque(torque_nm, q_rad, qd_rad_s, p):
        ph = p["wavenumber_per_rad"] * q_rad
        return torque_nm + p["cos_nm"] * np.cos(ph) + p["sin_nm"] * np.sin(ph)

    @classmethod
    def describe(cls, p, u):
        return (
            f"A torque ripple of {np.hypot(p['cos_nm'], p['sin_nm']):.2f} N·m repeats every "
            f"{360.0 / p['wavenumber_per_rad']:.2f}° of joint angle "
            f"(wavenumber {plus_minus(p, u, 'wavenumber_per_rad', '.1f')} rad⁻¹): the current "
            "ripples at a frequency proportional to speed."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        amp, ph, n = u(0.5, 1.5), u(-np.pi, np.pi), u(150.0, 250.0)
        if not alternative:
            return cls(cos_nm=amp * np.cos(ph), sin_nm=amp * np.sin(ph), wavenumber_per_rad=n)
        return CoggingRippleHarmonics(
            [amp, amp * u(0.2, 0.5), amp * u(0.1, 0.3)], [ph, u(-np.pi, np.pi), u(-np.pi, np.pi)], n
        )
