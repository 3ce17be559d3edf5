"""Serial-arm kinematics in UR's DH convention (``T_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)``):
link transforms, the contact lever arm and the inertia about joint 1 of any arm given as DH
links (:class:`DHLink`). The arms themselves are in :mod:`app.core.robots`. Pure, SI inside,
poses in degrees at the edge (the paper states its pose in degrees).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .units import deg_to_rad


@dataclass(frozen=True)
class DHLink:
    """One DH link: a, d in m; alpha in rad; mass in kg; CoM in m (DH link frame);
    inertia 3×3 in kg·m² about the CoM (DH link frame)."""

    a_m: float
    d_m: float
    alpha_rad: float
    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kg_m2: tuple[tuple[float, float, float], ...]


def diag_inertia(
    ixx: float, iyy: float, izz: float, ixz: float = 0.0
) -> tuple[tuple[float, ...], ...]:
    """A link inertia tensor (kg·m²) from its diagonal and its xz product."""
    return ((ixx, 0.0, ixz), (0.0, iyy, 0.0), (ixz, 0.0, izz))


def dh_transform(theta_rad: float, link: DHLink) -> np.ndarray:
    """Homogeneous 4×4 transform of one DH link."""
    ct, st = math.cos(theta_rad), math.sin(theta_rad)
    ca, sa = math.cos(link.alpha_rad), math.sin(link.alpha_rad)
    return np.array(
        [
            [ct, -st * ca, st * sa, link.a_m * ct],
            [st, ct * ca, -ct * sa, link.a_m * st],
            [0.0, sa, ca, link.d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def link_frames(q_rad: np.ndarray, links: Sequence[DHLink]) -> list[np.ndarray]:
    """World transforms of the DH frames 1..n for joint angles ``q_rad`` (n,)."""
    frames = []
    t = np.eye(4)
    for theta, link in zip(q_rad, links, strict=True):
        t = t @ dh_transform(float(theta), link)
        frames.append(t)
    return frames


def lever_arm_m(
    pose_deg: Sequence[float],
    links: Sequence[DHLink],
    contact_frame: int,
    cap_radial_offset_m: float = 0.0,
) -> float:
    """Lever arm r (m): horizontal distance from the joint-1 axis to the origin of DH frame
    ``contact_frame`` (0-based: 1 is frame 2, the UR10's elbow), plus ``cap_radial_offset_m``.
    Valid where the contact force acts tangentially at that point (the paper's set-up)."""
    frames = link_frames(deg_to_rad(np.asarray(pose_deg, dtype=float)), links)
    point = frames[contact_frame][:3, 3]
    return float(math.hypot(point[0], point[1]) + cap_radial_offset_m)


def inertia_about_joint1_kg_m2(pose_deg: Sequence[float], links: Sequence[DHLink]) -> float:
    """Effective inertia J (kg·m²) of the whole arm about the joint-1 axis for the pose.

    J = Σ_i [ m_i·(x_ci² + y_ci²) + ẑᵀ R_i I_i R_iᵀ ẑ ] with CoMs and inertias in world axes.
    Motor/gear rotor inertia reflected to the output is not included (not published).
    """
    frames = link_frames(deg_to_rad(np.asarray(pose_deg, dtype=float)), links)
    total = 0.0
    for frame, link in zip(frames, links, strict=True):
        rot = frame[:3, :3]
        com_world = frame @ np.array([*link.com_m, 1.0])
        inertia_world = rot @ np.asarray(link.inertia_kg_m2) @ rot.T
        total += link.mass_kg * (com_world[0] ** 2 + com_world[1] ** 2) + inertia_world[2, 2]
    return float(total)
