"""The arms the twin can model: DH links with masses and inertias, the test pose, the point
that meets the surrogate, and joint 1's current-level identification where one is published.

An arm is one module here (``app/core/robots/<arm>.py``) that builds an :class:`Arm` and calls
:func:`register_arm`; :meth:`app.core.params.PlantParams.for_arm` gives the twin's plant for
it (J and r from the links at the pose, the rest the calibrated defaults unless overridden).
The package imports the built-in arms (:mod:`.ur10`). A test registers a toy arm from outside
the package without editing a module (``tests/test_arms.py``).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

from app.core.kinematics import DHLink, inertia_about_joint1_kg_m2, lever_arm_m


@dataclass(frozen=True)
class Arm:
    """A serial arm for the twin.

    Attributes:
        name: registry id (``"ur10"``).
        model: what reports call it (``"UR10 CB3"``).
        links: its DH links, base first.
        test_pose_deg: the fixed pose of the collision test (°; joint 1 is driven).
        contact_frame: the DH frame (0-based) whose origin meets the surrogate.
    """

    name: str
    model: str
    links: tuple[DHLink, ...]
    test_pose_deg: tuple[float, ...]
    contact_frame: int

    def __post_init__(self) -> None:
        if len(self.test_pose_deg) != len(self.links):
            raise ValueError(f"arm {self.name!r}: one pose angle per link")
        if not 0 <= self.contact_frame < len(self.links):
            raise ValueError(
                f"arm {self.name!r}: contact_frame outside its {len(self.links)} frames"
            )

    @property
    def n_joints(self) -> int:
        """Joints (one per DH link)."""
        return len(self.links)

    def lever_arm_m(
        self, pose_deg: Sequence[float] | None = None, cap_radial_offset_m: float = 0.0
    ) -> float:
        """r (m) from the joint-1 axis to the contact point at ``pose_deg`` (the test pose)."""
        pose = self.test_pose_deg if pose_deg is None else tuple(pose_deg)
        return lever_arm_m(pose, self.links, self.contact_frame, cap_radial_offset_m)

    def inertia_kg_m2(self, pose_deg: Sequence[float] | None = None) -> float:
        """J (kg·m²) of the arm about joint 1 at ``pose_deg`` (the test pose)."""
        pose = self.test_pose_deg if pose_deg is None else tuple(pose_deg)
        return inertia_about_joint1_kg_m2(pose, self.links)


_LOCK = threading.Lock()
ARMS: dict[str, Arm] = {}


def register_arm(arm: Arm) -> Arm:
    """Add ``arm``; another arm under the same name is refused."""
    with _LOCK:
        if arm.name in ARMS and ARMS[arm.name] != arm:
            raise ValueError(f"an arm named {arm.name!r} is registered")
        ARMS[arm.name] = arm
    return arm


def unregister_arm(name: str) -> None:
    """Remove an arm (for tests that register a toy one)."""
    with _LOCK:
        ARMS.pop(name, None)


def get_arm(name: str) -> Arm:
    """The registered arm ``name`` (ValueError naming the known ones otherwise)."""
    try:
        return ARMS[name]
    except KeyError:
        raise ValueError(f"unknown arm {name!r}; known: {', '.join(sorted(ARMS))}") from None


from app.core.robots import ur10 as _ur10  # noqa: E402, F401  (registers the UR10)
