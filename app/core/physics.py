"""Elementary physics of the baseline twin. Every function is numpy-broadcastable over runs.

SI throughout: angles rad, speeds rad/s, torques N·m, forces N, indentation m, current A.
"""

from __future__ import annotations

import numpy as np

#: UR10 joint 1 friction identified at current level (Petrone, Ferrentino, Chiacchio, IEEE TII
#: 2025; shared/reference/ur10_rtde_fdc2214.md): i_f(ω) = f_v·ω + f_o + f_c/(1 + e^(−α(ω + ν))).
UR10_J1_FRICTION = {
    "f_v_a_s_per_rad": 1.0640,
    "f_o_a": -1.0066,
    "f_c_a": 2.0506,
    "alpha_s_per_rad": 7.947,
    "nu_rad_s": -0.01848,
}
#: The identification's current → torque gain of joint 1 (N·m/A).
UR10_J1_TORQUE_CONSTANT_NM_PER_A = 13.5841
#: The identification's joint-1 inertia in current units at the paper's pose (A·s²/rad).
UR10_J1_INERTIA_A_S2_PER_RAD = 0.623


def identified_friction_torque_nm(qd_rad_s):
    """The identified UR10 joint-1 friction as a torque (N·m) at speed ``qd_rad_s`` (rad/s).

    Sigmoid + viscous in current units (:data:`UR10_J1_FRICTION`) times the identification's
    own gain: ≈ 0.03 / 0.30 / 0.55 A (0.4 / 4.1 / 7.5 N·m) at 1 / 4 / 7 °/s. Not zeroed at
    standstill here (see :func:`friction_torque_nm`).
    """
    w = np.asarray(qd_rad_s, dtype=float)
    p = UR10_J1_FRICTION
    i_f = (
        p["f_v_a_s_per_rad"] * w
        + p["f_o_a"]
        + p["f_c_a"] / (1.0 + np.exp(-p["alpha_s_per_rad"] * (w + p["nu_rad_s"])))
    )
    return UR10_J1_TORQUE_CONSTANT_NM_PER_A * i_f


def friction_torque_nm(qd_rad_s, coulomb_nm, viscous_nm_s_per_rad, identified_scale=0.0):
    """Joint friction while moving, exactly 0 at standstill (N·m):
    τ_f = τ_c·sign(q̇) + b·q̇ + s·τ_id(q̇), with τ_id the identified UR10 sigmoid model
    (:func:`identified_friction_torque_nm`) scaled by ``identified_scale`` s (0: the paper-fit
    Coulomb + viscous form; 1 with τ_c = b = 0: the identified robot)."""
    qd = np.asarray(qd_rad_s, dtype=float)
    tau = coulomb_nm * np.sign(qd) + viscous_nm_s_per_rad * qd
    if np.any(np.asarray(identified_scale) != 0.0):
        tau = tau + identified_scale * identified_friction_torque_nm(qd)
    return np.where(qd != 0.0, tau, 0.0)


def indentation_m(q_rad, contact_angle_rad, lever_arm_m):
    """Surrogate indentation x = max(0, r·(q − q_c)) in m."""
    return np.maximum(0.0, lever_arm_m * (np.asarray(q_rad, dtype=float) - contact_angle_rad))


def surrogate_force_n(x_m, stiffness_a_n, stiffness_b_per_m):
    """Elastic, rate-independent, stiffening surrogate force F(x) = a·(e^{b·x} − 1) in N.

    ``stiffness_a_n`` (N) scales the force, ``stiffness_b_per_m`` (1/m) sets the stiffening;
    the small-indentation stiffness is a·b (N/m).
    """
    return stiffness_a_n * np.expm1(stiffness_b_per_m * np.asarray(x_m, dtype=float))


def surrogate_indentation_m(force_n, stiffness_a_n, stiffness_b_per_m):
    """Inverse of :func:`surrogate_force_n`: indentation (m) that produces ``force_n``."""
    return np.log1p(np.asarray(force_n, dtype=float) / stiffness_a_n) / stiffness_b_per_m


def motor_current_a(
    inertia_kg_m2, qdd_rad_s2, friction_nm, lever_arm_m, contact_force_n, torque_constant
):
    """Joint-1 motor current I = (J·q̈ + τ_f + r·F) / k_t in A (k_t in N·m/A)."""
    return (inertia_kg_m2 * qdd_rad_s2 + friction_nm + lever_arm_m * contact_force_n) / (
        torque_constant
    )


def servo_acceleration_rad_s2(qd_rad_s, qd_cmd_rad_s, time_constant_s, accel_limit_rad_s2):
    """Velocity servo: first-order lag τ_v towards the command, clipped to ±accel limit."""
    # minimum(maximum(…)) is np.clip's arithmetic without its per-call overhead
    return np.minimum(
        np.maximum((qd_cmd_rad_s - qd_rad_s) / time_constant_s, -accel_limit_rad_s2),
        accel_limit_rad_s2,
    )


def braking_acceleration_rad_s2(qd_rad_s, stop_decel_rad_s2, dt_s):
    """Deceleration at a_stop towards rest, ending exactly at rest within the step (rad/s²)."""
    qd = np.asarray(qd_rad_s, dtype=float)
    return -np.sign(qd) * np.minimum(stop_decel_rad_s2, np.abs(qd) / dt_s)


def sensor_counts(force_n, baseline_counts, gain_counts_per_n):
    """Noise-free FDC2214 raw counts (float): baseline + gain·F, linear in force."""
    return baseline_counts + gain_counts_per_n * np.asarray(force_n, dtype=float)


FDC2214_MAX_COUNTS = 2**28 - 1


def quantise_counts(counts):
    """Round to the FDC2214's 28-bit integer range."""
    return np.clip(np.rint(counts), 0, FDC2214_MAX_COUNTS).astype(np.int64)
