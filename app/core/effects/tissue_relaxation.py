"""``tissue_relaxation``: viscoelastic stress relaxation of the surrogate.

Fitter form: the core's standard linear solid (one exponential), extended by the fitter with a
second term (two-term Prony). Alternative forms: two-term Prony, Fung QLV with a box spectrum.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .base import (
    HOLD_REF_S,
    CandidateInfo,
    Effect,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    box_spectrum,
    plus_minus,
    register_library_effect,
)


class TissueRelaxationProny(Effect):
    """Alternative form: two-term Prony series G(t) = G∞ + g1·e^(−t/τ1) + g2·e^(−t/τ2)."""

    effect_id: ClassVar[str] = "tissue_relaxation"

    def __init__(self, g1: float, tau1_s: float, g2: float, tau2_s: float):
        if not (0 <= g1 and 0 <= g2 and g1 + g2 < 1 and tau1_s > 0 and tau2_s > 0):
            raise ValueError("tissue_relaxation (Prony): need g1, g2 ≥ 0, g1+g2 < 1, τ > 0")
        self.g1, self.tau1_s, self.g2, self.tau2_s = g1, tau1_s, g2, tau2_s

    def bind(self, n_runs: int) -> None:
        self._h = np.zeros((2, n_runs))
        self._fe_prev = np.zeros(n_runs)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        dfe = force_n - self._fe_prev
        self._fe_prev = np.array(force_n, dtype=float, copy=True)
        g = np.array([self.g1, self.g2])[:, None]
        decay = np.exp(-dt_s / np.array([self.tau1_s, self.tau2_s]))[:, None]
        self._h = self._h * decay + g * dfe
        return (1.0 - self.g1 - self.g2) * force_n + self._h.sum(axis=0)

    def magnitude(self) -> float:
        return float(
            self.g1 * -np.expm1(-HOLD_REF_S / self.tau1_s)
            + self.g2 * -np.expm1(-HOLD_REF_S / self.tau2_s)
        )


class TissueRelaxationQLV(Effect):
    """Alternative form: Fung's QLV with a box relaxation spectrum between τ_min and τ_max
    (continuous spectrum, discretised into 10 Prony terms), relaxing fraction ``g_total``."""

    effect_id: ClassVar[str] = "tissue_relaxation"

    def __init__(self, g_total: float, tau_min_s: float, tau_max_s: float):
        self.g_total, self.tau_min_s, self.tau_max_s = g_total, tau_min_s, tau_max_s
        self._g, self._tau = box_spectrum(g_total, tau_min_s, tau_max_s)

    def bind(self, n_runs: int) -> None:
        self._h = np.zeros((self._g.size, n_runs))
        self._fe_prev = np.zeros(n_runs)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        dfe = force_n - self._fe_prev
        self._fe_prev = np.array(force_n, dtype=float, copy=True)
        self._h = self._h * np.exp(-dt_s / self._tau)[:, None] + self._g[:, None] * dfe
        return (1.0 - self.g_total) * force_n + self._h.sum(axis=0)

    def magnitude(self) -> float:
        return float(np.sum(self._g * -np.expm1(-HOLD_REF_S / self._tau)))


@register_library_effect
class TissueRelaxation(LibraryEffect):
    """Viscoelastic stress relaxation of the surrogate (standard linear solid, one exponential).

    F = (1 − g1)·F_e(x) + h,  dh/dt = g1·dF_e/dt − h/τ
    so a step in indentation first gives the elastic force F_e and relaxes to (1 − g1)·F_e with
    time constant τ. ``g1`` (dimensionless, 0–1) is the relaxing fraction, ``tau_s`` (s) the time
    constant (limb soft tissue: 0.05–8.9 s). Signature: force decays during the hold at fixed
    position, and the current follows.
    """

    effect_id: ClassVar[str] = "tissue_relaxation"
    library_rank: ClassVar[int] = 0
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "tissue_relaxation",
        "viscoelastic stress relaxation of the surrogate",
        "The forearm surrogate (foam over silicone) is viscoelastic: at fixed indentation its "
        "force decays towards a relaxed value; the robot's current follows the force.",
        "standard linear solid F = (1 − g1)·F_e + h, dh/dt = g1·dF_e/dt − h/τ",
        (
            "two-term Prony series G∞ + g1·e^(−t/τ1) + g2·e^(−t/τ2)",
            "Fung QLV with a box relaxation spectrum τ_min–τ_max",
        ),
        (
            ParameterRange("g1", "1", 0.02, 0.6, "relaxing fraction of the elastic force"),
            ParameterRange("tau_s", "s", 0.05, 8.9, "relaxation time (limb tissue 0.05–8.9 s)"),
        ),
        (("sensor", "P5"), ("current", "P5"), ("sensor", "P3")),
        "fraction of the force relaxed 5 s after a step",
        "1",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (TissueRelaxationProny, TissueRelaxationQLV)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("g1", "1", 0.0, 0.95, 0.1),
        ParamSpec("tau_s", "s", 0.02, 40.0, 1.5, log=True),
    )
    fit_extension: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("g2", "1", 0.0, 0.9, 0.0),
        ParamSpec("tau2_s", "s", 0.02, 40.0, 6.0, log=True),
    )
    fit_null: ClassVar = {"g1": 0.0}
    replay_stage: ClassVar[str] = "contact"
    contact_rank: ClassVar[int] = 3
    example: ClassVar = {"g1": 0.2, "tau_s": 1.0}

    def __init__(self, g1: float = 0.2, tau_s: float = 2.0):
        if not 0.0 <= g1 < 1.0:
            raise ValueError(f"tissue_relaxation g1 must be in [0, 1), got {g1}")
        if tau_s <= 0:
            raise ValueError(f"tissue_relaxation tau_s must be > 0 s, got {tau_s}")
        self.g1 = g1
        self.tau_s = tau_s

    def bind(self, n_runs: int) -> None:
        self._h = np.zeros(n_runs)
        self._fe_prev = np.zeros(n_runs)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        dfe = force_n - self._fe_prev
        self._fe_prev = np.array(force_n, dtype=float, copy=True)
        decay = np.exp(-dt_s / self.tau_s)
        self._h = self._h * decay + self.g1 * dfe
        return (1.0 - self.g1) * force_n + self._h

    def magnitude(self) -> float:
        return float(self.g1 * -np.expm1(-HOLD_REF_S / self.tau_s))

    @staticmethod
    def replay_contact(force_n, x_m, p, dt_s):
        from scipy.signal import lfilter  # scipy.signal costs ≈ 1 s to import: only where used

        df = np.diff(force_n, prepend=0.0)
        terms = [(p["g1"], p["tau_s"])]
        if "g2" in p:
            terms.append((p["g2"], p["tau2_s"]))
        out = force_n * (1.0 - sum(g for g, _ in terms))
        for g, tau in terms:
            out = out + lfilter([g], [1.0, -np.exp(-dt_s / tau)], df)
        return out

    @classmethod
    def from_fit(cls, params, base, lever_arm_m):
        if "g2" in params:
            g1 = min(params["g1"], 0.98)
            g2 = min(params["g2"], 0.98 - g1)
            return TissueRelaxationProny(g1, params["tau_s"], g2, params["tau2_s"])
        return cls(**params)

    @classmethod
    def describe(cls, p, u):
        return (
            f"About {plus_minus(p, u, 'g1', '.2f', 100)} % of the surrogate's elastic force "
            f"relaxes with a time constant of {plus_minus(p, u, 'tau_s', '.2f')} s, so during "
            "the hold the force decays at fixed position and the robot's current follows it down."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        if not alternative:
            return cls(g1=u(0.1, 0.35), tau_s=u(0.3, 4.0))
        if rng.random() < 0.5:
            return TissueRelaxationProny(u(0.05, 0.2), u(0.1, 0.8), u(0.05, 0.2), u(2.0, 8.0))
        return TissueRelaxationQLV(u(0.15, 0.4), u(0.05, 0.3), u(3.0, 10.0))
