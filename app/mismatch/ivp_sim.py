"""A second simulator of the collision test, written independently of the twin.

The mismatch analyser is scored on cases made by the project's own twin (``app.core.twin``):
fixed 1 ms steps, one velocity-servo form, Coulomb + viscous friction, and the effects in the
forms the fitter knows. This module simulates the same laboratory test in **continuous time**
with :func:`scipy.integrate.solve_ivp`, from the README's description and the reference notes
(``shared/reference/physics_effects.md``, ``ur10_rtde_fdc2214.md``), in functional forms of its
own. It imports nothing of ``app.core`` but the unit helpers, and nothing of the analyser (a
test checks the imports).

The test (one axis, UR10 joint 1)
    The joint rotates at a commanded speed into a forearm surrogate (lever arm r, inertia J).
    Velocity servo: ``lag1`` q̈ = clip((v − q̇)/τ_v, ±a_max), or ``lag2`` (one case in three) a
    critically damped second-order servo (two lags of τ_v/2) with the same acceleration limit.
    Friction: ``coulomb_viscous`` τ_c·sgn q̇ + b·q̇, or ``ur10_sigmoid`` k_t·I_f(q̇) with the
    identified joint-1 sigmoid in current units (calibrated to 0.03 / 0.30 / 0.55 A at
    1 / 4 / 7 °/s); 0 at rest. Current (the robot's reading) I = (J·q̈ + τ_f + r·F)/k_t + noise.
    Contact x = max(0, r·(q − q_c)), F = a·(e^(b·x) − 1). Runs start 5° before contact.
    Stop: every 10 ms cycle the controller reads raw − drift·t; the first reading above the
    threshold sends stopj: from that cycle the joint brakes at a_stop to rest, then holds.

Integration
    Pieces with ``solve_ivp`` (RK45, dense output): the free approach ends at a contact event
    (the force law changes there); the loading piece ends at a noise-free "certainly above the
    threshold" event; the noisy measured current (noise pre-drawn per cycle from the seed) is
    evaluated at every cycle from the dense output and the first exceedance is the stop cycle;
    integration restarts there with the braking law (after a dead time with ``stop_latency``)
    and ends at the q̇ = 0 event; the hold is integrated to the end (relaxation and gear states
    keep moving). Samples at the stop cycle belong to the approach (the reading that fired).

Streams
    Robot at 100 Hz (encoder noise on q and q̇, current noise); the other joints constant at the
    paper's pose. Sensor (FDC2214) at 250 Hz on its own clock: stamps = true time + constant
    clock offset + jitter; counts = 4e7 + gain·F + noise (integers). The bundle's force and
    deformation fits come from a virtual indentation test of the baseline surrogate at 20–60 N.

Concealed effects (:func:`draw_ivp_effect`): the ten candidate ids of the analyser's library,
each in forms of this module's own; every :class:`IvpEffect` carries the library's comparable
``magnitude`` (same definition per id, computed here for these forms):

========================  =====================================================================
tissue_relaxation         ``power_law``: G(t) = 1 − g + g·(1 + t/τ0)^(−m) as a 12-term Prony ODE;
                          ``force_dependent_sls``: SLS whose relaxation time grows with force,
                          τ(F_e) = τ0·(1 + F_e/F_ref). Magnitude: fraction relaxed 5 s after a
                          step (the second at a 40 N step).
contact_damping           ``hunt_crossley_power``: λ·xⁿ·ẋ, n 1–2. Magnitude: damping force at
                          40 N elastic force and 40 mm/s.
stribeck_friction         ``stribeck_exponent``: (F_s − F_c)·exp(−(|ω|/v_s)^δ)·sgn ω on top of the
                          baseline. Magnitude: mean of the added torque at 2 and 6 °/s minus at
                          4 °/s (N·m).
cogging_ripple            ``harmonics`` Σ A_k sin(k·N·q + φ_k), k = 1..3, or
                          ``load_modulated_harmonics`` (amplitudes × (1 + κ·|r·F|/24 N·m)).
                          Magnitude: A_1 (free motion).
joint_compliance          ``two_mass_linear`` / ``two_mass_hardening``: the servo drives the motor
                          (encoder) angle, the link (a second mass with gear spring and damping)
                          drives the indentation. Magnitude: static deflection at 24 N·m (rad).
current_offset_drift      ``thermal_exponential`` o_∞(1 − e^(−t/τ)) or ``thermal_two_node``
                          (two time constants), on the current reading only. Magnitude: o(8 s)
                          − o(0) (A).
stream_latency            ``delay_lowpass1`` (pure delay + first-order bridge filter) or
                          ``delay_lowpass2`` (delay + critically damped two-pole filter), beyond
                          the baseline clock offset. Magnitude: effective delay (s) = delay +
                          filter group delay (τ or 2τ), not counting the clock offset.
stop_latency              ``dead_time`` (the servo keeps tracking the old command for d, then
                          brakes) or ``speed_dependent_jerk`` (d = d0 + κ·(ω − 4 °/s), then the
                          deceleration ramps up over t_j). Magnitude: mean over the runs of
                          d + t_j/2 (s).
foam_toe                  ``series_foam_layer``: a foam layer (thickness h, hyperbolic
                          densification x_f = h·F/(F + F_t)) in series with the exponential
                          silicone. Magnitude: mean force deficit 1 − F/F_e over the first 3 mm.
sensor_creep              ``log_time`` y = F + β·∫ln(1 + (t−s)/τ) dF(s) or ``power_law``
                          φ(t) = 1 − (1 + t/τ)^(−p). Magnitude: β·φ(5 s).
========================  =====================================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, nnls
from scipy.signal import fftconvolve, lfilter

from ..bundles import RunBundle, bundle_from_arrays
from ..core.units import deg_to_rad, ma_per_s_to_a_per_s, rad_to_deg

__all__ = [
    "EFFECT_IDS",
    "UR10_SIGMOID",
    "IvpBaseline",
    "IvpEffect",
    "IvpRun",
    "SigmoidFriction",
    "case_duration_s",
    "draw_ivp_baseline",
    "draw_ivp_effect",
    "generate_ivp_case",
    "generate_ivp_case_with_resimulation",
    "simulate_case_ivp",
    "simulate_case_runs_ivp",
    "simulate_run_ivp",
]

#: The analyser's candidate ids (kept here as data: this module imports nothing of the library).
EFFECT_IDS: tuple[str, ...] = (
    "tissue_relaxation",
    "contact_damping",
    "stribeck_friction",
    "cogging_ripple",
    "joint_compliance",
    "current_offset_drift",
    "stream_latency",
    "stop_latency",
    "foam_toe",
    "sensor_creep",
)

#: The paper's pose (joints 2–6 from the reference; joint 1 replaced by the start angle), °.
PAPER_POSE_DEG: tuple[float, ...] = (0.0, -162.73, 55.77, -166.63, -90.00, 0.00)
LEVER_ARM_M = 0.584
INERTIA_KG_M2 = 6.8
CYCLE_S = 0.01
SENSOR_RATE_HZ = 250.0
STOP_CURRENT_A = 1.75
MEDIAN_WINDOW = 40
APPROACH_DEG = 5.0
LOADING_S = 1.5
HOLD_S = 4.0
SENSOR_BASE_COUNTS = 4.0e7
SENSOR_MAX_COUNTS = 2**28 - 1
CALIBRATION_FORCES_N = (20.0, 60.0)

# reference points of the library's magnitudes (same definitions, own code)
_REF_HOLD_S = 5.0
_REF_FORCE_N = 40.0
_REF_RATE_M_S = 0.04
_REF_STRIBECK_RAD_S = (0.035, 0.070, 0.105)
_REF_TORQUE_NM = 24.0
_REF_OFFSET_S = 8.0
_REF_TOE_M = 3e-3
_REF_SPEED_RAD_S = float(deg_to_rad(4.0))

# noise-free margin above the threshold that ends the loading piece (≫ the current noise)
_CAP_MARGIN_A = 0.5
_FINE_DT_S = 1e-3


# --------------------------------------------------------------------------------------------
# friction
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SigmoidFriction:
    """UR10 joint-1 friction in current units, I_f = f_v·q̇ + f_o + f_c/(1 + e^(−α(q̇+ν))) (A).

    ``f_v`` A·s/rad, ``f_o`` A, ``f_c`` A, ``alpha`` s/rad, ``nu`` rad/s. Zero at q̇ = 0 (hold).
    """

    f_v: float
    f_o: float
    f_c: float
    alpha: float
    nu: float

    def current_a(self, qd_rad_s):
        w = np.asarray(qd_rad_s, float)
        i = self.f_v * w + self.f_o + self.f_c / (1.0 + np.exp(-self.alpha * (w + self.nu)))
        return np.where(w == 0.0, 0.0, i)


#: Solved (α = 7.95 s/rad fixed, saturation f_o + f_c = 1.044 A) for exactly 0.03 / 0.30 /
#: 0.55 A at 1 / 4 / 7 °/s; the published identification gives 0.033 / 0.299 / 0.549 A.
UR10_SIGMOID = SigmoidFriction(
    f_v=1.0131232893,
    f_o=-1.0876604025,
    f_c=2.1316604025,
    alpha=7.947,
    nu=-0.0093874298,
)


# --------------------------------------------------------------------------------------------
# baseline
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IvpBaseline:
    """Every drawn baseline value of one case (SI: rad, s, N, m, A)."""

    inertia_kg_m2: float
    lever_arm_m: float
    servo_form: str  # "lag1" | "lag2"
    servo_tau_s: float
    servo_accel_max_rad_s2: float
    friction_form: str  # "coulomb_viscous" | "ur10_sigmoid"
    coulomb_nm: float
    viscous_nm_s_per_rad: float
    sigmoid: SigmoidFriction
    torque_constant_nm_per_a: float
    contact_angle_rad: float
    stiffness_a_n: float
    stiffness_b_per_m: float
    stop_decel_rad_s2: float
    current_noise_a: float
    q_noise_rad: float
    qd_noise_rad_s: float
    sensor_gain_counts_per_n: float
    sensor_noise_counts: float
    clock_offset_s: float
    clock_jitter_s: float

    def friction_nm(self, qd_rad_s):
        """Baseline joint friction torque (N·m); 0 at rest."""
        w = np.asarray(qd_rad_s, float)
        if self.friction_form == "ur10_sigmoid":
            return self.torque_constant_nm_per_a * self.sigmoid.current_a(w)
        return np.where(w == 0.0, 0.0, self.coulomb_nm * np.sign(w) + self.viscous_nm_s_per_rad * w)

    def elastic_force_n(self, x_m):
        """Baseline surrogate law a·(e^(b·x) − 1) for x > 0 (N)."""
        x = np.maximum(np.asarray(x_m, float), 0.0)
        return self.stiffness_a_n * np.expm1(self.stiffness_b_per_m * x)

    def indentation_m(self, force_n):
        """Inverse of the baseline law (m)."""
        return np.log1p(np.asarray(force_n, float) / self.stiffness_a_n) / self.stiffness_b_per_m

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sigmoid"] = asdict(self.sigmoid)
        return d


def _servo_free_peak_a(b: IvpBaseline, speed_rad_s: float) -> tuple[float, float]:
    """Noise-free free-motion current: (peak over the start transient, steady value), A."""
    dt = 2e-4
    w = v1 = 0.0
    peak = 0.0
    tau, amax = b.servo_tau_s, b.servo_accel_max_rad_s2
    for _ in range(int(1.5 / dt)):
        if b.servo_form == "lag1":
            a = min(max((speed_rad_s - w) / tau, -amax), amax)
        else:
            h = 0.5 * tau
            a = min(max((v1 - w) / h, -amax), amax)
            v1 += dt * (speed_rad_s - v1) / h
        w += dt * a
        i = (b.inertia_kg_m2 * a + float(b.friction_nm(w))) / b.torque_constant_nm_per_a
        peak = max(peak, i)
    steady = float(b.friction_nm(speed_rad_s)) / b.torque_constant_nm_per_a
    return peak, steady


def draw_ivp_baseline(rng: np.random.Generator) -> IvpBaseline:
    """Random baseline in the ranges of the brief; redrawn until the free-motion current (start
    transient included, up to 6.5 °/s) stays ≥ 0.35 A below the 1.75 A stop threshold."""
    u = rng.uniform
    for _ in range(200):
        sigmoid_form = bool(rng.random() < 0.5)
        scale, nu_scale = u(0.8, 1.2), u(0.8, 1.2)
        sig = SigmoidFriction(
            f_v=UR10_SIGMOID.f_v * scale,
            f_o=UR10_SIGMOID.f_o * scale,
            f_c=UR10_SIGMOID.f_c * scale,
            alpha=UR10_SIGMOID.alpha,
            nu=UR10_SIGMOID.nu * nu_scale,
        )
        b = IvpBaseline(
            inertia_kg_m2=INERTIA_KG_M2 * u(0.85, 1.15),
            lever_arm_m=LEVER_ARM_M,
            servo_form="lag2" if rng.random() < 1.0 / 3.0 else "lag1",
            servo_tau_s=u(0.02, 0.12),
            servo_accel_max_rad_s2=u(0.5, 3.0),
            friction_form="ur10_sigmoid" if sigmoid_form else "coulomb_viscous",
            coulomb_nm=u(10.0, 25.0),
            viscous_nm_s_per_rad=u(15.0, 45.0),
            sigmoid=sig,
            torque_constant_nm_per_a=(13.58 if sigmoid_form else 22.7) * u(0.9, 1.1),
            contact_angle_rad=float(deg_to_rad(u(18.0, 22.0))),
            stiffness_a_n=10.9 * u(0.7, 1.3),
            stiffness_b_per_m=196.0 * u(0.85, 1.15),
            stop_decel_rad_s2=u(1.5, 3.0),
            current_noise_a=u(0.01, 0.03),
            q_noise_rad=2e-6,
            qd_noise_rad_s=u(2e-5, 1e-4),
            sensor_gain_counts_per_n=1900.0 * u(0.8, 1.2),
            sensor_noise_counts=u(300.0, 700.0),
            clock_offset_s=u(-0.005, 0.005),
            clock_jitter_s=u(0.0, 3e-4),
        )
        ok = True
        for speed_deg in (1.7, 4.0, 6.5):
            peak, steady = _servo_free_peak_a(b, float(deg_to_rad(speed_deg)))
            ok &= peak <= STOP_CURRENT_A - 0.35 and steady <= STOP_CURRENT_A - 0.45
        if ok:
            return b
    raise RuntimeError("no admissible baseline drawn in 200 tries")


# --------------------------------------------------------------------------------------------
# effects
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IvpEffect:
    """One concealed effect: library id, this module's ``form``, its ``params`` (JSON-able) and
    the library's comparable ``magnitude`` for it."""

    effect_id: str
    form: str
    params: dict[str, Any] = field(default_factory=dict)
    magnitude: float = 0.0


def _power_law_prony(g: float, tau0_s: float, m: float, n_terms: int = 12):
    """Power-law relaxation g·(1 + t/τ0)^(−m) as Prony terms: non-negative weights w_i on
    log-spaced times τ_i (0.02–200 s) fitted by NNLS on 0–60 s. Returns (weights, taus); the
    simulated kernel is G(t) = 1 − Σw_i + Σ w_i·e^(−t/τ_i) (so G(0) = 1 exactly).
    """
    taus = np.geomspace(0.02, 200.0, n_terms)
    t = np.concatenate([[0.0], np.geomspace(1e-3, 60.0, 400)])
    target = g * (1.0 + t / tau0_s) ** (-m)
    basis = np.exp(-t[:, None] / taus[None, :])
    w, _ = nnls(basis, target)
    return w, taus


def _stribeck_curve(p: Mapping[str, Any], speed_rad_s):
    s = np.abs(np.asarray(speed_rad_s, float))
    return p["delta_torque_nm"] * np.exp(-((s / p["stribeck_speed_rad_s"]) ** p["exponent"]))


def _spring_torque(p: Mapping[str, Any], delta_rad):
    d = np.asarray(delta_rad, float)
    return p["stiffness_nm_per_rad"] * d + p["cubic_nm_per_rad3"] * d**3


def _offset_a(p: Mapping[str, Any], t_s):
    t = np.asarray(t_s, float)
    o = p["offset1_a"] * -np.expm1(-t / p["tau1_s"])
    if p.get("offset2_a", 0.0):
        o = o + p["offset2_a"] * -np.expm1(-t / p["tau2_s"])
    return o


def _creep_kernel(p: Mapping[str, Any], t_s):
    t = np.maximum(np.asarray(t_s, float), 0.0)
    if p["kernel"] == "log_time":
        return np.log1p(t / p["tau_s"])
    return 1.0 - (1.0 + t / p["tau_s"]) ** (-p["exponent"])


def _foam_indentation_m(b: IvpBaseline, p: Mapping[str, Any], force_n):
    """Series foam layer + silicone: x(F) = h·F/(F + F_t) + ln(1 + F/a)/b (m)."""
    f = np.asarray(force_n, float)
    return p["layer_m"] * f / (f + p["toe_force_n"]) + b.indentation_m(f)


def _foam_force_n(b: IvpBaseline, p: Mapping[str, Any], x_m):
    """Invert the series law by bisection on log-force (vectorised, for magnitudes)."""
    x = np.atleast_1d(np.asarray(x_m, float))
    lo, hi = np.zeros_like(x), np.full_like(x, 1e4)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        above = _foam_indentation_m(b, p, mid) > x
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    return 0.5 * (lo + hi)


def _stop_delays_s(p: Mapping[str, Any], speeds_rad_s) -> np.ndarray:
    w = np.asarray(speeds_rad_s, float)
    d = p["delay_s"] + p.get("speed_gain_s_per_rad_s", 0.0) * (w - _REF_SPEED_RAD_S)
    return np.maximum(d, 0.0)


def _magnitude(effect_id: str, form: str, p: Mapping[str, Any], b: IvpBaseline) -> float:
    """The library's magnitude of each id, for this module's forms (see the module table)."""
    if effect_id == "tissue_relaxation":
        if form == "power_law":
            w, tau = np.asarray(p["prony_weights"]), np.asarray(p["prony_taus_s"])
            return float(np.sum(w * -np.expm1(-_REF_HOLD_S / tau)))
        tau40 = p["tau0_s"] * (1.0 + _REF_FORCE_N / p["force_ref_n"])
        return float(p["g"] * -np.expm1(-_REF_HOLD_S / tau40))
    if effect_id == "contact_damping":
        x40 = float(b.indentation_m(_REF_FORCE_N))
        return float(p["lambda"] * x40 ** p["exponent"] * _REF_RATE_M_S)
    if effect_id == "stribeck_friction":
        lo, mid, hi = (float(_stribeck_curve(p, s)) for s in _REF_STRIBECK_RAD_S)
        return 0.5 * (lo + hi) - mid
    if effect_id == "cogging_ripple":
        return float(p["amplitudes_nm"][0])
    if effect_id == "joint_compliance":
        k = p["stiffness_nm_per_rad"]
        return float(
            brentq(lambda d: float(_spring_torque(p, d)) - _REF_TORQUE_NM, 0.0, 2 * 24 / k)
        )
    if effect_id == "current_offset_drift":
        return float(_offset_a(p, _REF_OFFSET_S) - _offset_a(p, 0.0))
    if effect_id == "stream_latency":
        poles = 1.0 if form == "delay_lowpass1" else 2.0
        return float(p["delay_s"] + poles * p["filter_tau_s"])
    if effect_id == "stop_latency":
        speeds = p.get("run_speeds_rad_s") or [_REF_SPEED_RAD_S]
        return float(np.mean(_stop_delays_s(p, speeds)) + 0.5 * p.get("jerk_time_s", 0.0))
    if effect_id == "foam_toe":
        x = np.linspace(0.0, _REF_TOE_M, 601)[1:]
        return float(np.mean(1.0 - _foam_force_n(b, p, x) / b.elastic_force_n(x)))
    if effect_id == "sensor_creep":
        return float(p["beta"] * _creep_kernel(p, _REF_HOLD_S))
    raise ValueError(f"unknown effect {effect_id!r}")


def _make(effect_id: str, form: str, params: dict[str, Any], b: IvpBaseline) -> IvpEffect:
    return IvpEffect(effect_id, form, params, _magnitude(effect_id, form, params, b))


def draw_ivp_effect(effect_id: str, rng: np.random.Generator, baseline: IvpBaseline) -> IvpEffect:
    """One concealed effect with random parameters in one of this module's forms."""
    u = rng.uniform
    sgn = float(rng.choice([-1.0, 1.0]))
    b = baseline
    if effect_id == "tissue_relaxation":
        if rng.random() < 0.5:
            for _ in range(100):
                target, tau0, m = u(0.1, 0.35), u(0.05, 1.0), u(0.2, 0.8)
                g = target / -np.expm1(-m * np.log1p(_REF_HOLD_S / tau0))
                if g < 0.8:
                    break
            w, taus = _power_law_prony(g, tau0, m)
            params = {
                "g": g,
                "tau0_s": tau0,
                "exponent": m,
                "prony_weights": w.tolist(),
                "prony_taus_s": taus.tolist(),
            }
            return _make(effect_id, "power_law", params, b)
        params = {"g": u(0.1, 0.35), "tau0_s": u(0.3, 2.0), "force_ref_n": u(20.0, 60.0)}
        return _make(effect_id, "force_dependent_sls", params, b)
    if effect_id == "contact_damping":
        n = u(1.0, 2.0)
        target_n = u(3.0, 12.0)
        x40 = float(b.indentation_m(_REF_FORCE_N))
        lam = target_n / (x40**n * _REF_RATE_M_S)
        return _make(effect_id, "hunt_crossley_power", {"lambda": lam, "exponent": n}, b)
    if effect_id == "stribeck_friction":
        for _ in range(100):
            p = {
                "delta_torque_nm": u(3.0, 10.0),
                "stribeck_speed_rad_s": u(0.02, 0.06),
                "exponent": u(0.5, 2.0),
            }
            e = _make(effect_id, "stribeck_exponent", p, b)
            if e.magnitude > 0.2:
                return e
        return e
    if effect_id == "cogging_ripple":
        a1 = u(0.5, 1.5)
        p = {
            "amplitudes_nm": [a1, a1 * u(0.1, 0.5), a1 * u(0.05, 0.3)],
            "phases_rad": [u(-np.pi, np.pi) for _ in range(3)],
            "wavenumber_per_rad": u(150.0, 250.0),
            "load_gain": 0.0,
        }
        form = "harmonics"
        if rng.random() < 0.5:
            form, p["load_gain"] = "load_modulated_harmonics", u(0.2, 0.8)
        return _make(effect_id, form, p, b)
    if effect_id == "joint_compliance":
        k = float(np.exp(u(np.log(1e4), np.log(5e4))))
        p = {
            "stiffness_nm_per_rad": k,
            "cubic_nm_per_rad3": 0.0,
            "damping_ratio": u(0.3, 0.6),
            "link_inertia_fraction": u(0.75, 0.85),
        }
        form = "two_mass_linear"
        if rng.random() < 0.5:
            d0 = _REF_TORQUE_NM / k
            form, p["cubic_nm_per_rad3"] = "two_mass_hardening", u(0.2, 0.8) * k / d0**2
        return _make(effect_id, form, p, b)
    if effect_id == "current_offset_drift":
        if rng.random() < 0.5:
            p = {"offset1_a": sgn * u(0.04, 0.1), "tau1_s": u(2.0, 8.0)}
            return _make(effect_id, "thermal_exponential", p, b)
        p = {
            "offset1_a": sgn * u(0.02, 0.05),
            "tau1_s": u(0.5, 2.0),
            "offset2_a": sgn * u(0.03, 0.08),
            "tau2_s": u(5.0, 20.0),
        }
        return _make(effect_id, "thermal_two_node", p, b)
    if effect_id == "stream_latency":
        total = u(0.02, 0.08)
        share = u(0.1, 0.3) * total
        if rng.random() < 0.5:
            p = {"delay_s": total - share, "filter_tau_s": share}
            return _make(effect_id, "delay_lowpass1", p, b)
        p = {"delay_s": total - share, "filter_tau_s": 0.5 * share}
        return _make(effect_id, "delay_lowpass2", p, b)
    if effect_id == "stop_latency":
        if rng.random() < 0.5:
            return _make(effect_id, "dead_time", {"delay_s": u(0.03, 0.12)}, b)
        p = {
            "delay_s": u(0.03, 0.1),
            "speed_gain_s_per_rad_s": u(0.1, 0.6),
            "jerk_time_s": u(0.01, 0.05),
        }
        return _make(effect_id, "speed_dependent_jerk", p, b)
    if effect_id == "foam_toe":
        p = {"layer_m": u(1e-3, 3e-3), "toe_force_n": u(2.0, 8.0)}
        return _make(effect_id, "series_foam_layer", p, b)
    if effect_id == "sensor_creep":
        target = u(0.04, 0.2)
        if rng.random() < 0.5:
            p = {"kernel": "log_time", "tau_s": u(0.05, 1.0)}
        else:
            p = {"kernel": "power_law", "tau_s": u(0.2, 3.0), "exponent": u(0.3, 1.0)}
        p["beta"] = float(target / _creep_kernel(p, _REF_HOLD_S))
        return _make(effect_id, p["kernel"], p, b)
    raise ValueError(f"unknown effect {effect_id!r}")


# --------------------------------------------------------------------------------------------
# the continuous-time model
# --------------------------------------------------------------------------------------------

_RUN, _BRAKE, _HOLD = "run", "brake", "hold"


class _Model:
    """Right-hand side and outputs of one run (baseline + effects), vectorised over samples."""

    def __init__(
        self,
        b: IvpBaseline,
        effects: Sequence[IvpEffect],
        speed_rad_s: float,
        drift_a_s: float,
    ):
        self.b = b
        self.v_cmd = speed_rad_s
        self.drift = drift_a_s
        fx: dict[str, IvpEffect] = {}
        for e in effects:
            if e.effect_id not in EFFECT_IDS:
                raise ValueError(f"unknown effect {e.effect_id!r}")
            if e.effect_id in fx:
                raise ValueError(f"effect {e.effect_id!r} given twice")
            fx[e.effect_id] = e
        self.fx = fx
        p = {k: e.params for k, e in fx.items()}
        self.p = p
        self.compliant = "joint_compliance" in p
        self.n_base = 5 if self.compliant else 3
        # relaxation: weights and times of the hereditary states
        self.relax_form = fx["tissue_relaxation"].form if "tissue_relaxation" in fx else ""
        if self.relax_form == "power_law":
            self.relax_w = np.asarray(p["tissue_relaxation"]["prony_weights"], float)
            self.relax_tau = np.asarray(p["tissue_relaxation"]["prony_taus_s"], float)
        elif self.relax_form:
            self.relax_w = np.array([p["tissue_relaxation"]["g"]])
            self.relax_tau = np.array([p["tissue_relaxation"]["tau0_s"]])
        else:
            self.relax_w = self.relax_tau = np.zeros(0)
        self.n_state = self.n_base + self.relax_w.size
        if self.compliant:
            pj = p["joint_compliance"]
            self.j_link = b.inertia_kg_m2 * pj["link_inertia_fraction"]
            self.j_motor = b.inertia_kg_m2 - self.j_link
            self.gear_c = (
                2.0 * pj["damping_ratio"] * math.sqrt(pj["stiffness_nm_per_rad"] * self.j_link)
            )
        # foam layer: a monotone table x(F) inverted by interpolation, refined by Newton
        if "foam_toe" in p:
            ftab = np.concatenate([[0.0], np.geomspace(1e-6, 5e3, 3000)])
            self.foam_f = ftab
            self.foam_x = _foam_indentation_m(b, p["foam_toe"], ftab)
        stop = p.get("stop_latency")
        self.stop_delay = float(_stop_delays_s(stop, [speed_rad_s])[0]) if stop else 0.0
        self.jerk_time = float(stop.get("jerk_time_s", 0.0)) if stop else 0.0

    # -- pieces of the law ------------------------------------------------------------------

    def elastic(self, x):
        """Elastic force and its slope dF/dx (0 where x ≤ 0)."""
        b = self.b
        xp = np.maximum(x, 0.0)
        if "foam_toe" not in self.p:
            e = np.exp(b.stiffness_b_per_m * xp)
            f = b.stiffness_a_n * (e - 1.0)
            k = b.stiffness_a_n * b.stiffness_b_per_m * e
        else:
            pf = self.p["foam_toe"]
            h, ft = pf["layer_m"], pf["toe_force_n"]
            f = np.interp(xp, self.foam_x, self.foam_f)
            for _ in range(2):
                g = h * f / (f + ft) + np.log1p(f / b.stiffness_a_n) / b.stiffness_b_per_m - xp
                dxdf = h * ft / (f + ft) ** 2 + 1.0 / (b.stiffness_b_per_m * (b.stiffness_a_n + f))
                f = np.maximum(f - g / dxdf, 0.0)
            dxdf = h * ft / (f + ft) ** 2 + 1.0 / (b.stiffness_b_per_m * (b.stiffness_a_n + f))
            k = 1.0 / dxdf
        inside = x > 0.0
        return np.where(inside, f, 0.0), np.where(inside, k, 0.0)

    def core(self, t, y, phase: str, t_brake: float = 0.0) -> dict[str, np.ndarray]:
        """Derivatives and outputs at states ``y`` (n_state × K) and times ``t`` (K,)."""
        b = self.b
        t = np.asarray(t, float)
        qm, wm, v1 = y[0], y[1], y[2]
        dv1 = np.zeros_like(wm)
        if phase == _RUN:
            amax = b.servo_accel_max_rad_s2
            if b.servo_form == "lag1":
                am = np.clip((self.v_cmd - wm) / b.servo_tau_s, -amax, amax)
            else:
                h = 0.5 * b.servo_tau_s
                dv1 = (self.v_cmd - v1) / h
                am = np.clip((v1 - wm) / h, -amax, amax)
        elif phase == _BRAKE:
            ramp = 1.0
            if self.jerk_time > 0.0:
                ramp = np.clip((t - t_brake) / self.jerk_time, 0.0, 1.0)
            am = -b.stop_decel_rad_s2 * ramp * np.ones_like(wm)
        else:
            am = np.zeros_like(wm)
        if self.compliant:
            ql, wl = y[3], y[4]
            tau_s = _spring_torque(self.p["joint_compliance"], qm - ql) + self.gear_c * (wm - wl)
        else:
            ql, wl = qm, wm
        r = b.lever_arm_m
        x = r * (ql - b.contact_angle_rad)
        xd = r * wl
        fe, ke = self.elastic(x)
        dfe = ke * xd
        force = fe
        dh = np.zeros((0, wm.size)) if wm.ndim else np.zeros(0)
        if self.relax_w.size:
            hs = y[self.n_base :]
            if self.relax_form == "power_law":
                tau = self.relax_tau[:, None] if hs.ndim == 2 else self.relax_tau
            else:
                pr = self.p["tissue_relaxation"]
                tau = pr["tau0_s"] * (1.0 + fe / pr["force_ref_n"])
            w = self.relax_w[:, None] if hs.ndim == 2 else self.relax_w
            force = (1.0 - self.relax_w.sum()) * fe + hs.sum(axis=0)
            dh = w * dfe - hs / tau
        if "contact_damping" in self.p:
            pd = self.p["contact_damping"]
            force = force + pd["lambda"] * np.maximum(x, 0.0) ** pd["exponent"] * xd
        force = np.where(x > 0.0, np.maximum(force, 0.0), 0.0)
        load = r * force
        if self.compliant:
            dwl = (tau_s - load) / self.j_link
            torque = self.j_motor * am + tau_s
        else:
            dwl = None
            torque = b.inertia_kg_m2 * am + load
        friction = b.friction_nm(wm)
        if "stribeck_friction" in self.p:
            friction = friction + np.where(
                wm == 0.0, 0.0, _stribeck_curve(self.p["stribeck_friction"], wm) * np.sign(wm)
            )
        torque = torque + friction
        if "cogging_ripple" in self.p:
            pc = self.p["cogging_ripple"]
            ph = pc["wavenumber_per_rad"] * qm
            ripple = sum(
                a * np.sin((k + 1) * ph + phi)
                for k, (a, phi) in enumerate(
                    zip(pc["amplitudes_nm"], pc["phases_rad"], strict=True)
                )
            )
            torque = torque + ripple * (1.0 + pc["load_gain"] * np.abs(load) / _REF_TORQUE_NM)
        current = torque / b.torque_constant_nm_per_a
        if "current_offset_drift" in self.p:
            current = current + _offset_a(self.p["current_offset_drift"], t)
        wq = np.zeros_like(wm) if phase == _HOLD else wm
        parts = [wq, am, dv1]
        if self.compliant:
            parts += [wl, dwl]
        dy = np.concatenate([np.stack(parts), dh]) if dh.size else np.stack(parts)
        return {
            "dy": dy,
            "force": force,
            "x": x,
            "q_link": ql,
            "current": current,
            "meas": current - self.drift * t,
        }

    def rhs(self, phase: str, t_brake: float = 0.0) -> Callable:
        def f(t, y):
            return self.core(t, y, phase, t_brake)["dy"]

        return f

    def y0(self, q0: float) -> np.ndarray:
        y = np.zeros(self.n_state)
        y[0] = q0
        if self.compliant:
            y[3] = q0
        return y


@dataclass
class _Piece:
    t0: float
    t1: float
    sol: Any
    phase: str
    t_brake: float = 0.0


@dataclass
class IvpRun:
    """One simulated run: its bundle and the noise-free truth at the robot cycles.

    ``t_s`` robot cycle times; ``q_motor_rad`` (encoder), ``q_link_rad``, ``indentation_m``,
    ``force_n`` (contact force), ``current_a`` (noise-free reading incl. offset effects);
    ``sensor_true_t_s`` (sensor sampling instants, robot clock, before offset/jitter) and
    ``sensor_force_n`` (what the sensor delivers there, before gain and noise); event times
    (NaN when absent): contact, stop command, braking start, rest.
    """

    bundle: RunBundle
    t_s: np.ndarray
    q_motor_rad: np.ndarray
    q_link_rad: np.ndarray
    indentation_m: np.ndarray
    force_n: np.ndarray
    current_a: np.ndarray
    sensor_true_t_s: np.ndarray
    sensor_force_n: np.ndarray
    contact_time_s: float
    stop_time_s: float
    brake_time_s: float
    rest_time_s: float


def case_duration_s(speeds_deg_s: Sequence[float]) -> float:
    """Approach at the slowest speed + 1.5 s + 4 s hold, rounded up to 10 ms."""
    return float(
        math.ceil(round((APPROACH_DEG / min(speeds_deg_s) + LOADING_S + HOLD_S) * 100, 6)) / 100
    )


_RTOL, _MAX_STEP_CONTACT = 1e-7, 0.02


def _solve(model: _Model, phase, t0, y0, t1, events=(), t_brake=0.0, max_step=np.inf):
    return solve_ivp(
        model.rhs(phase, t_brake),
        (t0, t1),
        y0,
        method="LSODA" if model.compliant else "RK45",
        dense_output=True,
        events=list(events) or None,
        rtol=_RTOL,
        atol=_atol(model),
        max_step=max_step,
    )


def _atol(model: _Model) -> np.ndarray:
    a = np.full(model.n_state, 1e-7)
    a[:3] = (1e-10, 1e-9, 1e-9)
    if model.compliant:
        a[3:5] = (1e-10, 1e-9)
    return a


def _integrate(model: _Model, q0: float, t_end: float, noise_i: np.ndarray, cycle_t: np.ndarray):
    """All pieces of one run: approach, contact, (stop latency), braking, hold."""
    b = model.b
    pieces: list[_Piece] = []
    thr = STOP_CURRENT_A
    link = 3 if model.compliant else 0

    def contact_event(t, y):
        return y[link] - b.contact_angle_rad

    contact_event.terminal, contact_event.direction = True, 1.0

    def cap_event(t, y):
        return float(model.core(t, y, _RUN)["meas"]) - (thr + _CAP_MARGIN_A)

    cap_event.terminal, cap_event.direction = True, 1.0

    def rest_event(t, y):
        return y[1]

    rest_event.terminal, rest_event.direction = True, -1.0

    t_contact = t_stop = t_brake = t_rest = math.nan
    s = _solve(model, _RUN, 0.0, model.y0(q0), t_end, (contact_event, cap_event))
    pieces.append(_Piece(0.0, float(s.t[-1]), s.sol, _RUN))
    capped = s.status == 1 and s.t_events[1].size > 0
    if s.status == 1 and s.t_events[0].size > 0:
        t_contact = float(s.t_events[0][0])
        s = _solve(
            model, _RUN, t_contact, s.y[:, -1], t_end, (cap_event,), max_step=_MAX_STEP_CONTACT
        )
        pieces.append(_Piece(t_contact, float(s.t[-1]), s.sol, _RUN))
        capped = s.status == 1
    t_cap = pieces[-1].t1
    # the stop cycle: first cycle whose noisy measured reading exceeds the threshold
    k_stop = None
    if capped:
        idx = np.nonzero(cycle_t <= t_cap + 1e-12)[0]
        meas = _sample(model, pieces, cycle_t[idx], "meas") + noise_i[idx]
        above = np.nonzero(meas > thr)[0]
        k_stop = int(idx[above[0]]) if above.size else int(min(idx[-1] + 1, cycle_t.size - 1))
    if k_stop is None:
        return pieces, t_contact, t_stop, t_brake, t_rest
    t_stop = float(cycle_t[k_stop])
    if t_stop > t_cap:  # pathological noise draw: continue the loading to the next cycle
        s = _solve(model, _RUN, t_cap, pieces[-1].sol(t_cap), t_stop)
        pieces.append(_Piece(t_cap, t_stop, s.sol, _RUN))
    # truncate the approach at the stop cycle
    while pieces[-1].t0 > t_stop:
        pieces.pop()
    pieces[-1].t1 = t_stop
    y = np.asarray(pieces[-1].sol(t_stop), float)
    t_brake = t_stop + model.stop_delay
    if model.stop_delay > 0.0:
        s = _solve(model, _RUN, t_stop, y, min(t_brake, t_end))
        pieces.append(_Piece(t_stop, float(s.t[-1]), s.sol, _RUN))
        y = s.y[:, -1]
    if t_brake < t_end:
        if y[1] > 0.0:
            s = _solve(model, _BRAKE, t_brake, y, t_end, (rest_event,), t_brake=t_brake)
            pieces.append(_Piece(t_brake, float(s.t[-1]), s.sol, _BRAKE, t_brake))
            y = s.y[:, -1].copy()
            t_rest = float(s.t[-1]) if s.status == 1 else math.nan
        else:
            t_rest = t_brake
        if not math.isnan(t_rest) and t_rest < t_end:
            y[1] = 0.0
            s = _solve(model, _HOLD, t_rest, y, t_end)
            pieces.append(_Piece(t_rest, t_end, s.sol, _HOLD))
    return pieces, t_contact, t_stop, t_brake, t_rest


def _sample(model: _Model, pieces: Sequence[_Piece], t, key: str | Sequence[str]):
    """Outputs ``key`` at times ``t`` from the pieces (a time on a boundary: earlier piece);
    before the first piece the start state, after the last piece the last state."""
    t = np.asarray(t, float)
    keys = [key] if isinstance(key, str) else list(key)
    out = {k: np.zeros(t.size) for k in [*keys, "q"]}
    done = np.zeros(t.size, bool)
    for i, pc in enumerate(pieces):
        last = i == len(pieces) - 1
        m = ~done & ((t <= pc.t1) | last)
        if not m.any():
            continue
        tt = np.clip(t[m], pc.t0, pc.t1)
        y = np.atleast_2d(pc.sol(tt))
        res = model.core(tt, y, pc.phase, pc.t_brake)
        res["q"] = y[0]
        for k in out:
            out[k][m] = res[k]
        done |= m
    return out[key] if isinstance(key, str) else out


def _sensor_force(model: _Model, pieces, t_end: float, true_t: np.ndarray) -> np.ndarray:
    """The force the sensor delivers at its true sampling instants (creep, bridge filter and
    pipeline delay applied), before gain and noise."""
    p = model.p
    pre = 0.3
    grid = np.arange(-pre, t_end + pre, _FINE_DT_S)
    f = np.zeros(grid.size)
    inside = (grid >= 0.0) & (grid <= t_end)
    f[inside] = _sample(model, pieces, grid[inside], "force")
    f[grid > t_end] = f[inside][-1]
    if "sensor_creep" in p:
        pc = p["sensor_creep"]
        df = np.diff(f, prepend=0.0)
        kern = _creep_kernel(pc, np.arange(grid.size) * _FINE_DT_S)
        f = f + pc["beta"] * fftconvolve(df, kern)[: grid.size]
    delay = 0.0
    if "stream_latency" in p:
        ps = p["stream_latency"]
        delay = ps["delay_s"]
        alpha = math.exp(-_FINE_DT_S / ps["filter_tau_s"])
        n_poles = 1 if model.fx["stream_latency"].form == "delay_lowpass1" else 2
        for _ in range(n_poles):
            f = lfilter([1.0 - alpha], [1.0, -alpha], f)
    return np.interp(true_t - delay, grid, f)


def _device_fits(b: IvpBaseline) -> tuple[list[float], list[float]]:
    """Virtual indentation test of the baseline surrogate at 20–60 N: linear fits of force (N)
    and deformation (mm) against Δcounts."""
    force = np.linspace(*CALIBRATION_FORCES_N, 41)
    dcounts = b.sensor_gain_counts_per_n * force
    ff = np.polyfit(dcounts, force, 1)
    df = np.polyfit(dcounts, 1e3 * b.indentation_m(force), 1)
    return [float(ff[0]), float(ff[1])], [float(df[0]), float(df[1])]


def simulate_run_ivp(
    baseline: IvpBaseline,
    speed_deg_s: float,
    drift_ma_s: float,
    *,
    seed: int,
    run_index: int = 0,
    duration_s: float | None = None,
    effects: Sequence[IvpEffect] = (),
    name: str = "run00",
) -> IvpRun:
    """One run with its truth. The noise comes from ``(seed, run_index)`` only (not from the
    effects), so a run with and without an effect differs only by the effect."""
    b = baseline
    t_end = duration_s if duration_s is not None else case_duration_s([speed_deg_s])
    speed = float(deg_to_rad(speed_deg_s))
    model = _Model(b, effects, speed, float(ma_per_s_to_a_per_s(drift_ma_s)))
    n = round(t_end / CYCLE_S)
    cycle_t = np.arange(n) / round(1.0 / CYCLE_S)  # k/100: exact decimal stamps
    nrng = np.random.default_rng([int(seed), int(run_index), 9])
    e_i, e_q, e_qd = nrng.standard_normal((3, n))
    period = 1.0 / SENSOR_RATE_HZ
    phase0 = nrng.uniform(0.0, period)
    m = math.floor((t_end - phase0) / period) + 1
    true_t = phase0 + np.arange(m) * period
    true_t = true_t[true_t < t_end]
    e_s = nrng.standard_normal(true_t.size)
    e_j = nrng.standard_normal(true_t.size)
    noise_i = b.current_noise_a * e_i
    q0 = b.contact_angle_rad - float(deg_to_rad(APPROACH_DEG))
    pieces, t_contact, t_stop, t_brake, t_rest = _integrate(model, q0, t_end, noise_i, cycle_t)
    out = _sample(model, pieces, cycle_t, ["force", "x", "q_link", "current"])
    qm = out["q"]
    qd = _sample_state(model, pieces, cycle_t, 1)
    current = out["current"] + noise_i
    sensor_force = _sensor_force(model, pieces, t_end, true_t)
    stamps = true_t + b.clock_offset_s + b.clock_jitter_s * e_j
    if np.any(np.diff(stamps) <= 0.0):  # jitter ≪ period: never in practice
        stamps = true_t + b.clock_offset_s
    raw = np.rint(
        SENSOR_BASE_COUNTS + b.sensor_gain_counts_per_n * sensor_force + b.sensor_noise_counts * e_s
    )
    raw = np.clip(raw, 0, SENSOR_MAX_COUNTS).astype(np.int64)
    force_fit, deformation_fit = _device_fits(b)
    other = deg_to_rad(np.asarray(PAPER_POSE_DEG[1:], float))
    q_cols = np.column_stack([qm + b.q_noise_rad * e_q, np.tile(other, (n, 1))])
    zeros = np.zeros((n, 5))
    pose = (float(rad_to_deg(q0)), *PAPER_POSE_DEG[1:])
    bundle = bundle_from_arrays(
        t_s=cycle_t,
        q=q_cols,
        qd=np.column_stack([qd + b.qd_noise_rad_s * e_qd, zeros]),
        current=np.column_stack([current, zeros]),
        sensor_t_s=stamps,
        sensor_raw=raw,
        speed_deg_s=float(speed_deg_s),
        drift_ma_s=float(drift_ma_s),
        compensation=False,
        stop_current_a=STOP_CURRENT_A,
        stop_signal="measured",
        median_window=MEDIAN_WINDOW,
        cycle_s=CYCLE_S,
        pose_deg=pose,
        rate_hz=SENSOR_RATE_HZ,
        force_fit=force_fit,
        deformation_fit=deformation_fit,
        stop_time_s=None if math.isnan(t_stop) else t_stop,
        source="ivp-sim",
        name=name,
    )
    return IvpRun(
        bundle=bundle,
        t_s=cycle_t,
        q_motor_rad=qm,
        q_link_rad=out["q_link"],
        indentation_m=out["x"],
        force_n=out["force"],
        current_a=out["current"],
        sensor_true_t_s=true_t,
        sensor_force_n=sensor_force,
        contact_time_s=t_contact,
        stop_time_s=t_stop,
        brake_time_s=t_brake,
        rest_time_s=t_rest,
    )


def _sample_state(model: _Model, pieces, t, index: int) -> np.ndarray:
    t = np.asarray(t, float)
    out = np.zeros(t.size)
    done = np.zeros(t.size, bool)
    for i, pc in enumerate(pieces):
        m = ~done & ((t <= pc.t1) | (i == len(pieces) - 1))
        if m.any():
            out[m] = np.atleast_2d(pc.sol(np.clip(t[m], pc.t0, pc.t1)))[index]
            done |= m
    return out


def simulate_case_ivp(
    baseline: IvpBaseline,
    speeds_deg_s: Sequence[float],
    drifts_ma_s: Sequence[float],
    *,
    seed: int,
    effects: Sequence[IvpEffect] = (),
    name_prefix: str = "run",
) -> list[RunBundle]:
    """The runs of one case (one baseline, same effects), as validated bundles."""
    return [
        r.bundle
        for r in simulate_case_runs_ivp(
            baseline, speeds_deg_s, drifts_ma_s, seed=seed, effects=effects, name_prefix=name_prefix
        )
    ]


def simulate_case_runs_ivp(
    baseline: IvpBaseline,
    speeds_deg_s: Sequence[float],
    drifts_ma_s: Sequence[float],
    *,
    seed: int,
    effects: Sequence[IvpEffect] = (),
    name_prefix: str = "run",
) -> list[IvpRun]:
    """Like :func:`simulate_case_ivp`, with each run's noise-free truth (:class:`IvpRun`)."""
    if len(speeds_deg_s) != len(drifts_ma_s):
        raise ValueError("speeds_deg_s and drifts_ma_s must have the same length")
    t_end = case_duration_s(speeds_deg_s)
    return [
        simulate_run_ivp(
            baseline,
            float(v),
            float(d),
            seed=seed,
            run_index=i,
            duration_s=t_end,
            effects=effects,
            name=f"{name_prefix}{i:02d}",
        )
        for i, (v, d) in enumerate(zip(speeds_deg_s, drifts_ma_s, strict=True))
    ]


def _valid(runs: Sequence[IvpRun]) -> bool:
    """Every run touches the surrogate before its stop command, stops, and holds a force."""
    for r in runs:
        if math.isnan(r.stop_time_s) or math.isnan(r.contact_time_s):
            return False
        if r.contact_time_s >= r.stop_time_s or r.force_n[-1] < 5.0:
            return False
    return True


_KIND_SIZES = {"null": 0, "single": 1, "pair": 2}


def generate_ivp_case(
    rng: np.random.Generator, kind: str, effect_ids: list[str], *, seed: int
) -> tuple[list[RunBundle], dict]:
    """One benchmark case: random baseline, runs at ≈ 2, 4, 6, 4 °/s with drifts 0, 0, D/3, D
    (D ∈ {30, 60, 90} mA/s), the given concealed effects in this module's forms; returns the
    bundles and the label (never written next to the bundles).

    A draw whose runs do not all touch the surrogate before the stop command is redrawn
    (effects first, then the baseline)."""
    bundles, label, _ = generate_ivp_case_with_resimulation(rng, kind, effect_ids, seed=seed)
    return bundles, label


def generate_ivp_case_with_resimulation(
    rng: np.random.Generator, kind: str, effect_ids: list[str], *, seed: int
) -> tuple[list[RunBundle], dict, Callable[[Sequence[int]], list[RunBundle]]]:
    """:func:`generate_ivp_case`, and ``resimulate(keep)``: the same case (same baseline, runs
    and noise draws) with only the concealed effects at indices ``keep``."""
    if kind not in _KIND_SIZES or len(effect_ids) != _KIND_SIZES[kind]:
        raise ValueError(f"kind {kind!r} does not fit {len(effect_ids)} effect(s)")
    u = rng.uniform
    speeds = [2.0 + u(-0.3, 0.3), 4.0, 6.0 + u(-0.5, 0.5), 4.0]
    d_scale = float(rng.choice([30.0, 60.0, 90.0]))
    drifts = [0.0, 0.0, d_scale / 3.0, d_scale]
    speeds_rad = [float(deg_to_rad(v)) for v in speeds]
    for _ in range(10):
        baseline = draw_ivp_baseline(rng)
        for _ in range(5):
            effects = [draw_ivp_effect(eid, rng, baseline) for eid in effect_ids]
            effects = [
                replace(
                    e,
                    params={**e.params, "run_speeds_rad_s": speeds_rad},
                    magnitude=_magnitude(
                        e.effect_id, e.form, {**e.params, "run_speeds_rad_s": speeds_rad}, baseline
                    ),
                )
                if e.effect_id == "stop_latency"
                else e
                for e in effects
            ]
            runs = simulate_case_runs_ivp(baseline, speeds, drifts, seed=seed, effects=effects)
            if _valid(runs):
                label = {
                    "kind": kind,
                    "simulator": "ivp",
                    "speeds_deg_s": speeds,
                    "drifts_ma_s": drifts,
                    "baseline": baseline.to_dict(),
                    "effects": [
                        {
                            "id": e.effect_id,
                            "form": e.form,
                            "alternative": True,
                            "magnitude": e.magnitude,
                            "parameters": dict(e.params),
                        }
                        for e in effects
                    ],
                }

                def resimulate(keep: Sequence[int], effects=effects, baseline=baseline):
                    kept = [effects[j] for j in keep]
                    return simulate_case_ivp(baseline, speeds, drifts, seed=seed, effects=kept)

                return [r.bundle for r in runs], label, resimulate
    raise RuntimeError("no valid case drawn")
