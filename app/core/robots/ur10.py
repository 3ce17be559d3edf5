"""The UR10 (CB3) of the paper: DH parameters, link masses, centres of mass and inertias
(``shared/reference/ur10_rtde_fdc2214.md``; inertias as extracted from URSim by UR's ROS 2
description) and the paper's test pose.

Assumption: each link's inertia tensor is taken about its CoM and expressed in the DH link frame;
the UR description gives them in its own link frames, so J carries an error of the order of the
small link-inertia terms (the m·ρ² terms dominate). The contact point is the elbow (DH frame 2's
origin): joints 2 and 3 are horizontal and tangential to the rotation about joint 1, so the
elbow cap faces the direction of motion and a tangential force acts with moment arm equal to its
radial distance.
"""

from __future__ import annotations

import math

from app.core.kinematics import DHLink
from app.core.kinematics import diag_inertia as _I
from app.core.robots import Arm, register_arm

#: The paper's fixed joints 2–6, degrees (θ1 is driven).
PAPER_POSE_DEG: tuple[float, ...] = (0.0, -162.73, 55.77, -166.63, -90.00, 0.00)

#: UR10 CB3 links 1..6.
UR10_LINKS: tuple[DHLink, ...] = (
    DHLink(0.0, 0.1273, math.pi / 2, 7.1, (0.021, 0.0, 0.027), _I(0.03408, 0.03529, 0.02156)),
    DHLink(-0.612, 0.0, 0.0, 12.7, (0.38, 0.0, 0.158), _I(0.02814, 0.77068, 0.76943, -0.01561)),
    DHLink(-0.5723, 0.0, 0.0, 4.27, (0.24, 0.0, 0.068), _I(0.01014, 0.30928, 0.30646, 0.00916)),
    DHLink(0.0, 0.163941, math.pi / 2, 2.0, (0.0, 0.007, 0.018), _I(0.00296, 0.00222, 0.00258)),
    DHLink(0.0, 0.1157, -math.pi / 2, 2.0, (0.0, 0.007, 0.018), _I(0.00296, 0.00222, 0.00258)),
    DHLink(0.0, 0.0922, 0.0, 0.365, (0.0, 0.0, -0.026), _I(0.00040, 0.00041, 0.00034)),
)  # fmt: skip

UR10 = register_arm(
    Arm(
        name="ur10",
        model="UR10 CB3",
        links=UR10_LINKS,
        test_pose_deg=PAPER_POSE_DEG,
        contact_frame=1,
    )
)
