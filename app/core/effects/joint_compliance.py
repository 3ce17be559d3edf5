"""``joint_compliance``: elastic joint (harmonic-drive) deflection under load.

Fitter form: a linear gear spring in series with the surrogate (the link, and the surrogate,
move less than the motor angle says); the fitter's extended form adds the link as a second
mass on that spring (two-mass joint: the current rings at the stop; screened from the start).
Alternative form: a piecewise-linear stiffening gear.

The twin has one joint angle, so the twin effect takes the surrogate's elastic law (a, b,
lever arm) as parameters and solves the series spring F = F_e(x − r²·F/k) itself inside
``contact_force_n`` (it must be the first contact effect of a stack).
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

#: Torque of the magnitude (N·m): gear deflection at 24 N·m.
COMPLIANCE_REF_TORQUE_NM = 24.0


def series_spring_force(x_m, a_n, b_per_m, compliance_m_per_n):
    """Solve F = a·(e^{b·(x − s·F)} − 1) for F ≥ 0 (s: series compliance, m/N) by Newton.

    ``compliance_m_per_n`` may be a callable s(F) → (s·F, d(s·F)/dF) for nonlinear springs.

    Twelve Newton steps from F = 0, element by element; only the samples in contact (x > 0)
    are iterated, and a sample whose step left F unchanged is at its fixed point and is not
    stepped again (each sample's iteration is independent, so the result is the same, bit for
    bit, as stepping every sample twelve times).
    """
    x = np.maximum(np.asarray(x_m, float), 0.0)
    out = np.zeros_like(x)
    idx = np.flatnonzero(x > 0)
    xa = x.ravel()[idx]
    f = np.zeros_like(xa)
    for _ in range(12):
        if callable(compliance_m_per_n):
            defl, ddefl = compliance_m_per_n(f)
        else:
            defl, ddefl = compliance_m_per_n * f, compliance_m_per_n
        e = a_n * np.exp(b_per_m * (xa - defl))
        g = e - a_n - f
        f_new = np.maximum(f + g / (1.0 + b_per_m * e * ddefl), 0.0)
        moving = f_new != f
        out.ravel()[idx[~moving]] = f_new[~moving]
        if moving.all():
            f = f_new
            continue
        idx, xa, f = idx[moving], xa[moving], f_new[moving]
        if not idx.size:
            break
    out.ravel()[idx] = f
    return out


class JointComplianceStiffening(Effect):
    """Alternative form: piecewise-linear stiffening gear, compliance c1 up to τ1, then c2 < c1.

    Deflection δ(τ) = c1·τ for τ ≤ τ1, c1·τ1 + c2·(τ − τ1) beyond (rad, τ in N·m).
    """

    effect_id: ClassVar[str] = "joint_compliance"

    def __init__(
        self,
        c1_rad_per_nm: float,
        c2_rad_per_nm: float,
        knee_torque_nm: float,
        *,
        stiffness_a_n: float,
        stiffness_b_per_m: float,
        lever_arm_m: float,
    ):
        self.c1, self.c2, self.knee = float(c1_rad_per_nm), float(c2_rad_per_nm), knee_torque_nm
        self.stiffness_a_n = float(stiffness_a_n)
        self.stiffness_b_per_m = float(stiffness_b_per_m)
        self.lever_arm_m = float(lever_arm_m)

    def deflection_rad(self, torque_nm):
        t = np.asarray(torque_nm, float)
        return np.where(
            t <= self.knee, self.c1 * t, self.c1 * self.knee + self.c2 * (t - self.knee)
        )

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        r = self.lever_arm_m

        def spring(f):
            tau = r * f
            return r * self.deflection_rad(tau), r * r * np.where(
                tau <= self.knee, self.c1, self.c2
            )

        return series_spring_force(x_m, self.stiffness_a_n, self.stiffness_b_per_m, spring)

    def magnitude(self) -> float:
        return float(self.deflection_rad(COMPLIANCE_REF_TORQUE_NM))


def link_dynamics(
    qdd_motor: np.ndarray, inertia_kg_m2: float, p, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Dynamic deflection e (rad) and its acceleration ë (rad/s²) of a link of inertia
    ρ·J on the gear spring k = 1/compliance with damping ratio ζ, at every physics step:
    ë + 2ζω·ė + ω²·e = q̈_motor, ω² = k / (ρ·J), from rest; exact (zero-order hold) per
    ``dt_s`` step. The contact's own stiffness on the link (≪ k at small force) is left out."""
    from scipy.signal import (  # scipy.signal costs ≈ 1 s to import: only where used
        cont2discrete,
        lfilter,
    )

    rho = float(p["link_inertia_fraction"])
    comp = float(p["compliance_rad_per_nm"])
    n = qdd_motor.size
    if rho <= 0.0 or comp <= 0.0:
        return np.zeros(n), np.zeros(n)
    w2 = 1.0 / (comp * rho * inertia_kg_m2)
    w = np.sqrt(w2)
    zeta = float(p["damping_ratio"])
    a = np.array([[0.0, 1.0], [-w2, -2.0 * zeta * w]])
    b = np.array([[0.0], [1.0]])
    ad, bd, *_ = cont2discrete((a, b, np.eye(2), np.zeros((2, 1))), dt_s, method="zoh")
    # two outputs (e, ė) of one state-space filter, as transfer functions for lfilter
    den = _char_poly(ad)
    e = lfilter(_tf_num(ad, bd, np.array([1.0, 0.0])), den, qdd_motor)
    ed = lfilter(_tf_num(ad, bd, np.array([0.0, 1.0])), den, qdd_motor)
    edd = qdd_motor - 2.0 * zeta * w * ed - w2 * e
    return e, edd


def _char_poly(a: np.ndarray) -> np.ndarray:
    """det(zI − A) of a 2×2 A: [1, −tr A, det A] (what ``scipy.signal.ss2tf`` computes through
    the eigenvalues, ≈ 20× slower, equal to rounding)."""
    return np.array([1.0, -(a[0, 0] + a[1, 1]), a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]])


def _tf_num(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Numerator of c·(zI − A)⁻¹·b for a 2×2 A, b (2×1), c (2,), no feed-through:
    c·adj(zI − A)·b = z·(c·b) + c·[[−a₂₂, a₁₂], [a₂₁, −a₁₁]]·b."""
    bv = b.ravel()
    m = np.array([[-a[1, 1], a[0, 1]], [a[1, 0], -a[0, 0]]])
    return np.array([0.0, float(c @ bv), float(c @ m @ bv)])


@register_library_effect
class JointCompliance(LibraryEffect):
    """Fitter form: linear joint (harmonic-drive) compliance in series with the surrogate.

    Link angle = motor angle − τ/k with τ = r·F, so the surrogate sees x_link = x − r²·F/k.
    ``compliance_rad_per_nm`` 1/k (rad/(N·m); k 1e4–1e5 N·m/rad). The surrogate's elastic law
    (``stiffness_a_n``, ``stiffness_b_per_m``, ``lever_arm_m``) is passed in because the twin
    has no link-angle hook (see module docstring); it must be the first contact effect.
    """

    effect_id: ClassVar[str] = "joint_compliance"
    library_rank: ClassVar[int] = 4
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "joint_compliance",
        "elastic joint (harmonic-drive) deflection under load",
        "The gear deflects under the contact torque, so the link (and the surrogate) moves "
        "less than the motor angle says: the surrogate looks softer at high load.",
        "series spring: x_link = x − r²·F/k, F = F_e(x_link)",
        ("piecewise-linear stiffening gear (K1 < K2)",),
        (
            ParameterRange(
                "compliance_rad_per_nm", "rad/(N·m)", 1e-5, 1e-4, "1/k (k 1e4–1e5 N·m/rad)"
            ),
        ),
        (("sensor", "P3"), ("sensor", "P5"), ("current", "P3")),
        "gear deflection at 24 N·m",
        "rad",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (JointComplianceStiffening,)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("compliance_rad_per_nm", "rad/(N·m)", 0.0, 1e-3, 0.0),
    )
    # the link as a second mass on the gear spring (two-mass joint: current rings at the stop)
    fit_extension: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("link_inertia_fraction", "1", 0.0, 0.95, 0.5),
        ParamSpec("damping_ratio", "1", 0.05, 2.0, 0.5),
    )
    new_in_extended_form: ClassVar[bool] = True
    replay_stage: ClassVar[str] = "elastic"
    contact_rank: ClassVar[int] = 0
    example: ClassVar = {"compliance_rad_per_nm": 5e-5}

    def __init__(
        self,
        compliance_rad_per_nm: float = 5e-5,
        *,
        stiffness_a_n: float = 10.6,
        stiffness_b_per_m: float = 200.0,
        lever_arm_m: float = 0.584,
    ):
        self.compliance_rad_per_nm = float(compliance_rad_per_nm)
        self.stiffness_a_n = float(stiffness_a_n)
        self.stiffness_b_per_m = float(stiffness_b_per_m)
        self.lever_arm_m = float(lever_arm_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        s = self.lever_arm_m**2 * self.compliance_rad_per_nm
        return series_spring_force(x_m, self.stiffness_a_n, self.stiffness_b_per_m, s)

    def magnitude(self) -> float:
        return self.compliance_rad_per_nm * COMPLIANCE_REF_TORQUE_NM

    @staticmethod
    def replay_elastic(x_m, a_n, b_per_m, lever_arm_m, p):
        s = lever_arm_m**2 * p["compliance_rad_per_nm"]
        return series_spring_force(x_m, a_n, b_per_m, s)

    @staticmethod
    def replay_link(qdd_motor_rad_s2, inertia_kg_m2, p, dt_s):
        if "link_inertia_fraction" not in p:
            return None
        e, edd = link_dynamics(qdd_motor_rad_s2, inertia_kg_m2, p, dt_s)
        return e, edd, float(p["link_inertia_fraction"]) * inertia_kg_m2

    @classmethod
    def from_fit(cls, params, base, lever_arm_m):
        # the two-mass extension's link leaves the static deflection (the magnitude) alone
        kw = {
            k: v for k, v in params.items() if k not in ("link_inertia_fraction", "damping_ratio")
        }
        return cls(
            **kw,
            stiffness_a_n=base["stiffness_a_n"],
            stiffness_b_per_m=base["stiffness_b_per_m"],
            lever_arm_m=lever_arm_m,
        )

    @classmethod
    def describe(cls, p, u):
        return (
            f"The joint deflects {plus_minus(p, u, 'compliance_rad_per_nm', '.2e')} rad per N·m "
            f"(stiffness {1.0 / max(p['compliance_rad_per_nm'], 1e-12):.3g} N·m/rad): under load "
            "the link and the surrogate move less than the motor angle says."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        law = {
            "stiffness_a_n": ctx.stiffness_a_n,
            "stiffness_b_per_m": ctx.stiffness_b_per_m,
            "lever_arm_m": ctx.lever_arm_m,
        }
        if not alternative:
            return cls(compliance_rad_per_nm=u(3e-5, 1e-4), **law)
        c1 = u(6e-5, 1.2e-4)
        return JointComplianceStiffening(c1, c1 * u(0.3, 0.6), u(5.0, 15.0), **law)
