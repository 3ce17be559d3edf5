"""UR10 (CB3) forward kinematics for the fake controller's TCP/elbow outputs (SI: m, rad).

UR DH convention: ``T_i = Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)``; the TCP is the flange (no tool
offset) and poses are ``[x, y, z, rx, ry, rz]`` with a rotation vector, like ``actual_TCP_pose``.
"""

from __future__ import annotations

import math

import numpy as np

UR10_DH_A_M = (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)
UR10_DH_D_M = (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
UR10_DH_ALPHA_RAD = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def joint_frames(q_rad: np.ndarray) -> list[np.ndarray]:
    """Homogeneous transforms base→frame i for i = 1..6 (4×4 each)."""
    frames = []
    t = np.eye(4)
    for theta, d, a, alpha in zip(
        np.asarray(q_rad, dtype=float), UR10_DH_D_M, UR10_DH_A_M, UR10_DH_ALPHA_RAD, strict=True
    ):
        t = t @ _dh(float(theta), d, a, alpha)
        frames.append(t)
    return frames


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Axis-angle (rotation) vector of the 3×3 rotation matrix ``r``, rad."""
    cos_angle = max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    if angle < 1e-9:
        return np.zeros(3)
    if math.pi - angle < 1e-6:
        # near π: axis from the diagonal of (R + I) / 2
        m = (r + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(m), 0.0, None))
        k = int(np.argmax(axis))
        for j in range(3):
            if j != k and m[k, j] < 0:
                axis[j] = -axis[j]
        return axis / np.linalg.norm(axis) * angle
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return w / (2.0 * math.sin(angle)) * angle


def tcp_and_elbow(q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(flange pose 6-vector, flange rotation matrix 3×3, elbow position 3-vector) in m/rad.

    The elbow position is the origin of the elbow joint frame (frame 2).
    """
    frames = joint_frames(q_rad)
    t = frames[-1]
    pose = np.concatenate([t[:3, 3], rotation_vector(t[:3, :3])])
    return pose, t[:3, :3].copy(), frames[1][:3, 3].copy()
