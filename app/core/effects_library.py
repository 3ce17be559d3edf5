"""The mismatch issue's candidate library as switchable twin effects.

Every candidate id of the library has here (the fitter may refine a selected relaxation or
creep with a second exponential term, so the benchmark generates those two with a continuous
spectrum, which no finite fitter form equals)
- its **fitter form**: the twin :class:`~app.core.effects.Effect` registered under the id (the
  form the mismatch fitter uses; ``tissue_relaxation`` is the core's standard linear solid);
- one or more **alternative forms**: unregistered effects with the same ``effect_id``, used only
  by the concealed-effect benchmark to generate data in a form the fitter does not use
  (:data:`ALTERNATIVE_FORMS`);
- a :class:`CandidateInfo`: physical description, forms, parameter ranges with units (from
  ``shared/reference/physics_effects.md``) and the expected signature (channel × phase).

Every effect (both forms) has ``magnitude()``: one physical number, defined per id
(:attr:`CandidateInfo.magnitude`), comparable across forms; the benchmark scores fitted against
true magnitudes with it.

Hooks limit what an effect can see. ``joint_compliance`` needs the link angle (motor angle minus
the gear's elastic deflection) to feed the indentation; the twin has one joint angle, so the
effect takes the surrogate's elastic law (a, b, lever arm) as parameters and solves the series
spring F = F_e(x − r²·F/k) itself inside ``contact_force_n`` (it must be the first contact
effect of a stack). A ``link_angle_rad(q_rad, joint_torque_nm)`` hook would remove that.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from .effects import Effect, TissueRelaxation, register_effect

__all__ = [
    "ALTERNATIVE_FORMS",
    "CANDIDATES",
    "CANDIDATE_IDS",
    "CandidateInfo",
    "ParameterRange",
    "effect_magnitude",
]

#: Reference operating point used by the magnitudes.
_HOLD_REF_S = 5.0  # relaxation / creep: fraction reached 5 s after a step
_DAMP_REF_FORCE_N = 40.0  # contact damping: extra force at 40 N elastic force…
_DAMP_REF_RATE_M_S = 0.04  # …and 40 mm/s indentation rate (r·ω at 4 °/s)
_STRIBECK_SPEEDS = (0.035, 0.070, 0.105)  # 2, 4, 6 °/s in rad/s
_COMPLIANCE_REF_TORQUE_NM = 24.0
_DRIFT_REF_S = 8.0
_TOE_REF_M = 3e-3


@dataclass(frozen=True)
class ParameterRange:
    """A parameter of a candidate: name, unit, physical range (low–high) and meaning."""

    name: str
    unit: str
    low: float
    high: float
    description: str


@dataclass(frozen=True)
class CandidateInfo:
    """One entry of the candidate library (see the module docstring)."""

    effect_id: str
    title: str
    description: str
    fitter_form: str
    alternative_forms: tuple[str, ...]
    parameters: tuple[ParameterRange, ...]
    signature: tuple[tuple[str, str], ...]
    magnitude: str
    magnitude_unit: str


# --------------------------------------------------------------------------------------------
# contact force effects
# --------------------------------------------------------------------------------------------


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
            self.g1 * -np.expm1(-_HOLD_REF_S / self.tau1_s)
            + self.g2 * -np.expm1(-_HOLD_REF_S / self.tau2_s)
        )


def _box_spectrum(total: float, tau_min_s: float, tau_max_s: float, n_terms: int = 10):
    """Fung's box spectrum (equal weight per ln τ between τ_min and τ_max) as Prony terms."""
    edges = np.geomspace(tau_min_s, tau_max_s, n_terms + 1)
    taus = np.sqrt(edges[:-1] * edges[1:])
    return np.full(n_terms, total / n_terms), taus


class TissueRelaxationQLV(Effect):
    """Alternative form: Fung's QLV with a box relaxation spectrum between τ_min and τ_max
    (continuous spectrum, discretised into 10 Prony terms), relaxing fraction ``g_total``."""

    effect_id: ClassVar[str] = "tissue_relaxation"

    def __init__(self, g_total: float, tau_min_s: float, tau_max_s: float):
        self.g_total, self.tau_min_s, self.tau_max_s = g_total, tau_min_s, tau_max_s
        self._g, self._tau = _box_spectrum(g_total, tau_min_s, tau_max_s)

    def bind(self, n_runs: int) -> None:
        self._h = np.zeros((self._g.size, n_runs))
        self._fe_prev = np.zeros(n_runs)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        dfe = force_n - self._fe_prev
        self._fe_prev = np.array(force_n, dtype=float, copy=True)
        self._h = self._h * np.exp(-dt_s / self._tau)[:, None] + self._g[:, None] * dfe
        return (1.0 - self.g_total) * force_n + self._h.sum(axis=0)

    def magnitude(self) -> float:
        return float(np.sum(self._g * -np.expm1(-_HOLD_REF_S / self._tau)))


@register_effect
class ContactDamping(Effect):
    """Fitter form: Hunt–Crossley-like damping F = F_in·(1 + λ·ẋ), clipped at 0.

    ``damping_s_per_m`` λ (s/m). Rate-dependent force proportional to the elastic force: no jump
    at contact onset, loading force rises with speed, force steps down when motion stops.
    """

    effect_id: ClassVar[str] = "contact_damping"

    def __init__(self, damping_s_per_m: float = 3.0):
        self.damping_s_per_m = float(damping_s_per_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return np.maximum(force_n * (1.0 + self.damping_s_per_m * xd_m_s), 0.0)

    def magnitude(self) -> float:
        return self.damping_s_per_m * _DAMP_REF_FORCE_N * _DAMP_REF_RATE_M_S


class ContactDampingKelvinVoigt(Effect):
    """Alternative form: Kelvin–Voigt F = F_in + c·ẋ while in contact (x > 0), clipped at 0."""

    effect_id: ClassVar[str] = "contact_damping"

    def __init__(self, damping_n_s_per_m: float):
        self.damping_n_s_per_m = float(damping_n_s_per_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return np.where(x_m > 0, np.maximum(force_n + self.damping_n_s_per_m * xd_m_s, 0.0), 0.0)

    def magnitude(self) -> float:
        return self.damping_n_s_per_m * _DAMP_REF_RATE_M_S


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
        return (
            self.damping_s_per_m * _DAMP_REF_FORCE_N + self.linear_n_s_per_m
        ) * _DAMP_REF_RATE_M_S


@register_effect
class FoamToe(Effect):
    """Fitter form: soft toe F = F_in·[1 − f·e^(−x/x_t)] for x > 0.

    ``toe_fraction`` f (0–1): the force deficit at first touch; ``toe_length_m`` x_t (m): the
    indentation over which the toe stiffens into the surrogate's curve (1–3 mm).
    """

    effect_id: ClassVar[str] = "foam_toe"

    def __init__(self, toe_fraction: float = 0.6, toe_length_m: float = 1.5e-3):
        if not 0 <= toe_fraction < 1 or toe_length_m <= 0:
            raise ValueError("foam_toe: need 0 ≤ toe_fraction < 1 and toe_length_m > 0")
        self.toe_fraction = float(toe_fraction)
        self.toe_length_m = float(toe_length_m)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return force_n * (1.0 - self.toe_fraction * np.exp(-np.asarray(x_m) / self.toe_length_m))

    def magnitude(self) -> float:
        xt = self.toe_length_m
        return float(self.toe_fraction * xt * -np.expm1(-_TOE_REF_M / xt) / _TOE_REF_M)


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
        x = np.linspace(0.0, _TOE_REF_M, 601)
        return float(np.mean(1.0 - self.weight(x)))


def _series_spring_force(x_m, a_n, b_per_m, compliance_m_per_n):
    """Solve F = a·(e^{b·(x − s·F)} − 1) for F ≥ 0 (s: series compliance, m/N) by Newton.

    ``compliance_m_per_n`` may be a callable s(F) → (s·F, d(s·F)/dF) for nonlinear springs.
    """
    x = np.maximum(np.asarray(x_m, float), 0.0)
    f = np.zeros_like(x)
    for _ in range(12):
        if callable(compliance_m_per_n):
            defl, ddefl = compliance_m_per_n(f)
        else:
            defl, ddefl = compliance_m_per_n * f, compliance_m_per_n
        e = a_n * np.exp(b_per_m * (x - defl))
        g = e - a_n - f
        f = np.maximum(f + g / (1.0 + b_per_m * e * ddefl), 0.0)
    return np.where(x > 0, f, 0.0)


@register_effect
class JointCompliance(Effect):
    """Fitter form: linear joint (harmonic-drive) compliance in series with the surrogate.

    Link angle = motor angle − τ/k with τ = r·F, so the surrogate sees x_link = x − r²·F/k.
    ``compliance_rad_per_nm`` 1/k (rad/(N·m); k 1e4–1e5 N·m/rad). The surrogate's elastic law
    (``stiffness_a_n``, ``stiffness_b_per_m``, ``lever_arm_m``) is passed in because the twin
    has no link-angle hook (see module docstring); it must be the first contact effect.
    """

    effect_id: ClassVar[str] = "joint_compliance"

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
        return _series_spring_force(x_m, self.stiffness_a_n, self.stiffness_b_per_m, s)

    def magnitude(self) -> float:
        return self.compliance_rad_per_nm * _COMPLIANCE_REF_TORQUE_NM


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

        return _series_spring_force(x_m, self.stiffness_a_n, self.stiffness_b_per_m, spring)

    def magnitude(self) -> float:
        return float(self.deflection_rad(_COMPLIANCE_REF_TORQUE_NM))


# --------------------------------------------------------------------------------------------
# joint torque effects
# --------------------------------------------------------------------------------------------


@register_effect
class StribeckFriction(Effect):
    """Fitter form: Stribeck rise Δτ·e^(−|q̇|/v_s)·sgn q̇ on top of Coulomb + viscous (δ = 1).

    ``delta_torque_nm`` Δτ = τ_s − τ_c (N·m), ``stribeck_speed_rad_s`` v_s (rad/s); 0 at rest.
    """

    effect_id: ClassVar[str] = "stribeck_friction"
    exponent: ClassVar[float] = 1.0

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
        lo, mid, hi = (float(self._curve(s)) for s in _STRIBECK_SPEEDS)
        return 0.5 * (lo + hi) - mid


class StribeckFrictionExponent(StribeckFriction):
    """Alternative form: Stribeck curve with exponent δ ≠ 1 (0.5–2)."""

    def __init__(self, delta_torque_nm: float, stribeck_speed_rad_s: float, exponent: float):
        super().__init__(delta_torque_nm, stribeck_speed_rad_s)
        self.exponent = float(exponent)  # type: ignore[misc]


@register_effect
class CoggingRipple(Effect):
    """Fitter form: pure sinusoidal position ripple A_c·cos(n·q) + A_s·sin(n·q) (N·m).

    ``wavenumber_per_rad`` n (angular wavenumber: ripple phase per rad of joint angle; ≈ 200
    for a ~100:1 harmonic drive with its error at 2× wave-generator speed, i.e. 0.5–4 Hz at
    1–7 °/s), ``cos_nm``, ``sin_nm`` amplitudes (N·m).
    """

    effect_id: ClassVar[str] = "cogging_ripple"

    def __init__(self, cos_nm: float = 0.5, sin_nm: float = 0.0, wavenumber_per_rad: float = 200.0):
        self.cos_nm, self.sin_nm = float(cos_nm), float(sin_nm)
        self.wavenumber_per_rad = float(wavenumber_per_rad)

    def joint_torque_nm(self, q_rad, qd_rad_s):
        ph = self.wavenumber_per_rad * np.asarray(q_rad, float)
        return self.cos_nm * np.cos(ph) + self.sin_nm * np.sin(ph)

    def magnitude(self) -> float:
        return float(np.hypot(self.cos_nm, self.sin_nm))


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


# --------------------------------------------------------------------------------------------
# current sensor, sensor stream and stop effects
# --------------------------------------------------------------------------------------------


@register_effect
class CurrentOffsetDrift(Effect):
    """Fitter form: the current reading's offset drifts linearly, o(t) = ȯ·t (A).

    ``rate_a_per_s`` ȯ (A/s), beyond the injected drift (the injected drift acts on the
    controller's measured reading, not on the raw current).
    """

    effect_id: ClassVar[str] = "current_offset_drift"

    def __init__(self, rate_a_per_s: float = 0.003):
        self.rate_a_per_s = float(rate_a_per_s)

    def current_offset_a(self, t_s):
        return self.rate_a_per_s * t_s

    def magnitude(self) -> float:
        return self.rate_a_per_s * _DRIFT_REF_S


class CurrentOffsetDriftThermal(Effect):
    """Alternative form: thermal approach o(t) = o_∞·(1 − e^(−t/τ))."""

    effect_id: ClassVar[str] = "current_offset_drift"

    def __init__(self, final_offset_a: float, tau_s: float):
        self.final_offset_a, self.tau_s = float(final_offset_a), float(tau_s)

    def current_offset_a(self, t_s):
        return self.final_offset_a * -np.expm1(-t_s / self.tau_s)

    def magnitude(self) -> float:
        return float(self.current_offset_a(_DRIFT_REF_S))


class _SensorHistory(Effect):
    """Keeps the force at past sensor samples (for delays and averaging)."""

    def bind(self, n_runs: int) -> None:
        self._hist: list[np.ndarray] = []

    def _past(self, force_n, delay_samples: float):
        self._hist.append(np.array(np.broadcast_to(force_n, np.shape(force_n)), float))
        n = len(self._hist) - 1
        pos = n - delay_samples
        i0 = int(np.floor(pos))
        frac = pos - i0
        if i0 < 0:
            return np.zeros_like(self._hist[-1])
        f0 = self._hist[i0]
        f1 = self._hist[min(i0 + 1, n)]
        return (1.0 - frac) * f0 + frac * f1


@register_effect
class StreamLatency(_SensorHistory):
    """Fitter form: the sensor stream lags the robot stream by Δ: y(t) = F(t − Δ).

    ``delay_s`` Δ (s): clock offset + pipeline latency; linear interpolation between samples.
    """

    effect_id: ClassVar[str] = "stream_latency"

    def __init__(self, delay_s: float = 0.04):
        if delay_s < 0:
            raise ValueError("stream_latency delay_s must be ≥ 0")
        self.delay_s = float(delay_s)

    def sensor_force_n(self, force_n, dt_s):
        return self._past(force_n, self.delay_s / dt_s)

    def magnitude(self) -> float:
        return self.delay_s


class StreamLatencyAveraging(_SensorHistory):
    """Alternative form: delay plus the FDC's conversion averaging (boxcar over ``window_s``)."""

    effect_id: ClassVar[str] = "stream_latency"

    def __init__(self, delay_s: float, window_s: float):
        self.delay_s, self.window_s = float(delay_s), float(window_s)

    def sensor_force_n(self, force_n, dt_s):
        self._past(force_n, 0.0)
        n = len(self._hist) - 1
        d = int(np.rint(self.delay_s / dt_s))
        w = max(1, int(np.rint(self.window_s / dt_s)))
        idx = [i for i in range(n - d - w + 1, n - d + 1) if i >= 0]
        if not idx:
            return np.zeros_like(self._hist[-1])
        return np.mean([self._hist[i] for i in idx], axis=0) * (len(idx) / w)

    def magnitude(self) -> float:
        return self.delay_s + 0.5 * self.window_s


@register_effect
class StopLatency(Effect):
    """Fitter form: extra reaction delay before braking, per run (s); the servo is commanded to
    0 at the stop command but braking at a_stop starts ``delay_s`` later.

    ``delay_s``: a float (all runs) or one value per run.
    """

    effect_id: ClassVar[str] = "stop_latency"

    def __init__(self, delay_s: float | Sequence[float] = 0.1):
        self.delay_s = np.asarray(delay_s, float)
        if np.any(self.delay_s < 0):
            raise ValueError("stop_latency delay_s must be ≥ 0")

    def stop_delay_s(self):
        return self.delay_s

    def magnitude(self) -> float:
        return float(np.mean(self.delay_s))


class StopLatencyJitter(StopLatency):
    """Alternative form: delay growing with speed plus per-run jitter.

    d_i = d0·(1 + κ·ω_i) + ε_i (s): κ (s/rad) is the relative delay increase per rad/s of
    speed, ε_i the per-run jitter (s).
    """

    def __init__(self, base_delay_s: float, speed_gain_s_per_rad: float, speeds_rad_s, jitter_s):
        delays = base_delay_s * (1.0 + speed_gain_s_per_rad * np.asarray(speeds_rad_s, float))
        super().__init__(np.maximum(delays + np.asarray(jitter_s, float), 0.0))


@register_effect
class SensorCreep(Effect):
    """Fitter form: the capacitive reading creeps at constant force, y = F + β·F̃ with F̃ a
    first-order low-pass of F (time constant τ). ``beta`` (fraction), ``tau_s`` (s)."""

    effect_id: ClassVar[str] = "sensor_creep"

    def __init__(self, beta: float = 0.05, tau_s: float = 2.0):
        if tau_s <= 0:
            raise ValueError("sensor_creep tau_s must be > 0")
        self.beta, self.tau_s = float(beta), float(tau_s)

    def bind(self, n_runs: int) -> None:
        self._slow = np.zeros(n_runs)

    def sensor_force_n(self, force_n, dt_s):
        alpha = -np.expm1(-dt_s / self.tau_s)
        self._slow = self._slow + alpha * (force_n - self._slow)
        return force_n + self.beta * self._slow

    def magnitude(self) -> float:
        return float(self.beta * -np.expm1(-_HOLD_REF_S / self.tau_s))


class SensorCreepTwoTerm(Effect):
    """Alternative form: two creep terms, y = F + β1·F̃_τ1 + β2·F̃_τ2."""

    effect_id: ClassVar[str] = "sensor_creep"

    def __init__(self, beta1: float, tau1_s: float, beta2: float, tau2_s: float):
        self.beta = np.array([beta1, beta2], float)
        self.tau = np.array([tau1_s, tau2_s], float)

    def bind(self, n_runs: int) -> None:
        self._slow = np.zeros((2, n_runs))

    def sensor_force_n(self, force_n, dt_s):
        alpha = (-np.expm1(-dt_s / self.tau))[:, None]
        self._slow = self._slow + alpha * (force_n - self._slow)
        return force_n + (self.beta[:, None] * self._slow).sum(axis=0)

    def magnitude(self) -> float:
        return float(np.sum(self.beta * -np.expm1(-_HOLD_REF_S / self.tau)))


class SensorCreepLogarithmic(Effect):
    """Alternative form: logarithmic creep (box spectrum of creep times τ_min–τ_max, 10 terms)."""

    effect_id: ClassVar[str] = "sensor_creep"

    def __init__(self, beta_total: float, tau_min_s: float, tau_max_s: float):
        self.beta_total, self.tau_min_s, self.tau_max_s = beta_total, tau_min_s, tau_max_s
        self._b, self._tau = _box_spectrum(beta_total, tau_min_s, tau_max_s)

    def bind(self, n_runs: int) -> None:
        self._slow = np.zeros((self._b.size, n_runs))

    def sensor_force_n(self, force_n, dt_s):
        alpha = (-np.expm1(-dt_s / self._tau))[:, None]
        self._slow = self._slow + alpha * (force_n - self._slow)
        return force_n + (self._b[:, None] * self._slow).sum(axis=0)

    def magnitude(self) -> float:
        return float(np.sum(self._b * -np.expm1(-_HOLD_REF_S / self._tau)))


# --------------------------------------------------------------------------------------------
# the library's descriptions
# --------------------------------------------------------------------------------------------

_P = ParameterRange

CANDIDATES: Mapping[str, CandidateInfo] = MappingProxyType(
    {
        "tissue_relaxation": CandidateInfo(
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
                _P("g1", "1", 0.02, 0.6, "relaxing fraction of the elastic force"),
                _P("tau_s", "s", 0.05, 8.9, "relaxation time (limb tissue 0.05–8.9 s)"),
            ),
            (("sensor", "P5"), ("current", "P5"), ("sensor", "P3")),
            "fraction of the force relaxed 5 s after a step",
            "1",
        ),
        "contact_damping": CandidateInfo(
            "contact_damping",
            "rate-dependent contact force (Hunt–Crossley-like damping)",
            "Part of the contact force depends on the indentation rate: loading force rises with "
            "speed and steps down when the robot stops.",
            "Hunt–Crossley-like F = F_e·(1 + λ·ẋ)",
            ("Kelvin–Voigt F = F_e + c·ẋ",),
            (_P("damping_s_per_m", "s/m", 0.5, 30.0, "λ: relative force per m/s of rate"),),
            (("sensor", "P3"), ("sensor", "P4"), ("current", "P4")),
            "damping force at 40 N elastic force and 40 mm/s",
            "N",
        ),
        "stribeck_friction": CandidateInfo(
            "stribeck_friction",
            "friction rising at low speed (Stribeck)",
            "Joint friction is not Coulomb + viscous: it rises at low speed, so the free-motion "
            "current is not affine in the commanded speed across runs.",
            "Δτ·e^(−|ω|/v_s)·sgn ω on top of τ_c·sgn ω + b·ω",
            ("Stribeck curve with exponent δ 0.5–2",),
            (
                _P("delta_torque_nm", "N·m", 0.5, 15.0, "static minus Coulomb torque"),
                _P("stribeck_speed_rad_s", "rad/s", 0.005, 0.2, "Stribeck speed v_s"),
            ),
            (("current", "P1"), ("current", "P4")),
            "torque curvature (mean at 2 and 6 °/s minus at 4 °/s)",
            "N·m",
        ),
        "cogging_ripple": CandidateInfo(
            "cogging_ripple",
            "position-periodic torque ripple (cogging / harmonic-drive error)",
            "The motor's cogging and the harmonic drive's transmission error add a torque that is "
            "periodic in joint angle; in free motion the current ripples at a frequency that "
            "scales with speed (0.5–4 Hz at 1–7 °/s).",
            "A_c·cos(n·q) + A_s·sin(n·q)",
            ("fundamental plus 2nd and 3rd harmonics Σ A_k sin(k·n·q + φ_k)",),
            (
                _P("cos_nm", "N·m", -3.0, 3.0, "cosine amplitude"),
                _P("sin_nm", "N·m", -3.0, 3.0, "sine amplitude"),
                _P("wavenumber_per_rad", "1/rad", 100.0, 400.0, "ripple periods per rad"),
            ),
            (("current", "P1"), ("current", "P3")),
            "ripple amplitude of the fundamental",
            "N·m",
        ),
        "joint_compliance": CandidateInfo(
            "joint_compliance",
            "elastic joint (harmonic-drive) deflection under load",
            "The gear deflects under the contact torque, so the link (and the surrogate) moves "
            "less than the motor angle says: the surrogate looks softer at high load.",
            "series spring: x_link = x − r²·F/k, F = F_e(x_link)",
            ("piecewise-linear stiffening gear (K1 < K2)",),
            (
                _P(
                    "compliance_rad_per_nm",
                    "rad/(N·m)",
                    1e-5,
                    1e-4,
                    "1/k (k 1e4–1e5 N·m/rad)",
                ),
            ),
            (("sensor", "P3"), ("sensor", "P5"), ("current", "P3")),
            "gear deflection at 24 N·m",
            "rad",
        ),
        "current_offset_drift": CandidateInfo(
            "current_offset_drift",
            "current-sensor offset drifting during the run (thermal)",
            "The current sensor's offset changes during the run beyond the injected drift: the "
            "current changes with time at constant speed and in the hold while the force sensor "
            "is unaffected.",
            "o(t) = ȯ·t",
            ("thermal approach o_∞·(1 − e^(−t/τ))",),
            (_P("rate_a_per_s", "A/s", -0.02, 0.02, "offset drift rate"),),
            (("current", "P1"), ("current", "P5")),
            "offset change over the first 8 s",
            "A",
        ),
        "stream_latency": CandidateInfo(
            "stream_latency",
            "time offset between sensor and robot streams",
            "The force sensor's stream lags the robot's (clock offset, pipeline, conversion "
            "averaging): the sensor's onset and stop come later than the current's.",
            "y(t) = F(t − Δ)",
            ("delay plus boxcar conversion averaging",),
            (_P("delay_s", "s", 0.005, 0.2, "stream delay Δ (tens of ms)"),),
            (("sensor", "P2"), ("sensor", "P3"), ("sensor", "P4")),
            "effective delay",
            "s",
        ),
        "stop_latency": CandidateInfo(
            "stop_latency",
            "extra reaction delay before braking",
            "The robot starts braking later than the stop command: more travel after the stop, "
            "the servo coasts down before the brake deceleration takes over.",
            "braking starts d_i after the stop command (one delay per run)",
            ("delay growing with speed plus per-run jitter",),
            (_P("delay_s", "s", 0.0, 0.3, "reaction delay (UR cat 1/2 ≤ 24 ms nominal)"),),
            (("position", "P4"), ("velocity", "P4"), ("current", "P4")),
            "mean delay",
            "s",
        ),
        "foam_toe": CandidateInfo(
            "foam_toe",
            "soft low-force toe region of the foam at contact onset",
            "The foam's first millimetres are softer than the stiffening curve: contact looks "
            "late and the onset force is low.",
            "F = F_e·[1 − f·e^(−x/x_t)]",
            ("piecewise-linear toe: weight 1 − f up to x_t, ramp to 1 at 2·x_t",),
            (
                _P("toe_fraction", "1", 0.2, 0.95, "force deficit at first touch"),
                _P("toe_length_m", "m", 5e-4, 3e-3, "toe length (1–3 mm)"),
            ),
            (("sensor", "P2"), ("current", "P2"), ("sensor", "P3")),
            "mean force deficit over the first 3 mm",
            "1",
        ),
        "sensor_creep": CandidateInfo(
            "sensor_creep",
            "capacitive sensor reading creeping at constant force",
            "The soft capacitive sensor's reading drifts while the force is constant: the sensor "
            "changes in the hold but the robot's current (the force) does not.",
            "y = F + β·F̃, F̃ first-order low-pass of F (τ)",
            ("two creep terms β1·F̃_τ1 + β2·F̃_τ2", "logarithmic creep (box spectrum)"),
            (
                _P("beta", "1", -0.3, 0.3, "creep fraction (few % to > 10 % FS)"),
                _P("tau_s", "s", 0.1, 20.0, "creep time constant"),
            ),
            (("sensor", "P5"),),
            "fraction crept 5 s after a step",
            "1",
        ),
    }
)

#: The library's ids, in the interface's order.
CANDIDATE_IDS: tuple[str, ...] = tuple(CANDIDATES)

#: Alternative (generator-only) forms per id.
ALTERNATIVE_FORMS: Mapping[str, tuple[type[Effect], ...]] = MappingProxyType(
    {
        "tissue_relaxation": (TissueRelaxationProny, TissueRelaxationQLV),
        "contact_damping": (ContactDampingKelvinVoigt,),
        "stribeck_friction": (StribeckFrictionExponent,),
        "cogging_ripple": (CoggingRippleHarmonics,),
        "joint_compliance": (JointComplianceStiffening,),
        "current_offset_drift": (CurrentOffsetDriftThermal,),
        "stream_latency": (StreamLatencyAveraging,),
        "stop_latency": (StopLatencyJitter,),
        "foam_toe": (FoamToePiecewise,),
        "sensor_creep": (SensorCreepTwoTerm, SensorCreepLogarithmic),
    }
)


def effect_magnitude(effect: Effect) -> float:
    """The library's comparable magnitude of any library effect (either form)."""
    if isinstance(effect, TissueRelaxation):  # the core's SLS has no magnitude()
        return float(effect.g1 * -np.expm1(-_HOLD_REF_S / effect.tau_s))
    return float(effect.magnitude())  # type: ignore[attr-defined]
