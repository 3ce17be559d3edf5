"""UR10 (CB3) geometry for the paper's pose: contact lever arm and inertia about joint 1.

The kinematics are :mod:`app.core.kinematics` (any arm); the UR10's links and the paper's pose
are in :mod:`app.core.robots.ur10`. This module keeps the UR10 names the twin, the replay and
the tests have always used (a new arm goes in :mod:`app.core.robots`, not here).
"""

from __future__ import annotations

import numpy as np

from .kinematics import DHLink as URLink
from .kinematics import dh_transform, inertia_about_joint1_kg_m2, lever_arm_m
from .kinematics import link_frames as _link_frames
from .robots.ur10 import PAPER_POSE_DEG, UR10, UR10_LINKS

__all__ = [
    "MODELLED_JOINTS",
    "PAPER_POSE_DEG",
    "UR10_LINKS",
    "URLink",
    "contact_lever_arm_m",
    "dh_transform",
    "joint1_inertia_kg_m2",
    "link_frames",
    "unmodelled_arm",
]


def link_frames(q_rad: np.ndarray, links: tuple[URLink, ...] = UR10_LINKS) -> list[np.ndarray]:
    """World transforms of DH frames 1..6 for joint angles ``q_rad`` (6,)."""
    return _link_frames(q_rad, links)


def contact_lever_arm_m(
    pose_deg: tuple[float, ...] = PAPER_POSE_DEG, cap_radial_offset_m: float = 0.0
) -> float:
    """Lever arm r (m): horizontal distance from the joint-1 axis to the UR10's elbow (DH
    frame 2 origin), plus ``cap_radial_offset_m`` (default 0)."""
    return lever_arm_m(pose_deg, UR10_LINKS, UR10.contact_frame, cap_radial_offset_m)


def joint1_inertia_kg_m2(
    pose_deg: tuple[float, ...] = PAPER_POSE_DEG, links: tuple[URLink, ...] = UR10_LINKS
) -> float:
    """Effective inertia J (kg·m²) of the arm (the UR10 by default) about the joint-1 axis."""
    return inertia_about_joint1_kg_m2(pose_deg, links)


#: Joints of the arm the mismatch replay models: the UR10, whose lever arm and joint-1 inertia
#: it reads from the recording's 6-joint pose.
MODELLED_JOINTS = 6


def unmodelled_arm(n_joints: int) -> str | None:
    """Why a recording of an ``n_joints`` arm cannot be replayed (None: it can)."""
    if n_joints == MODELLED_JOINTS:
        return None
    return (
        f"the recording is of a {n_joints}-joint arm; the mismatch analysis's twin models the "
        f"UR10 ({MODELLED_JOINTS} joints: its lever arm and joint-1 inertia come from the "
        "6-joint pose)"
    )
