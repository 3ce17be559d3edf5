"""Pluggable physics ("plant") of the fake UR controller.

The controller calls :meth:`FakeURPlant.step` once per control tick (8 ms on a CB3, 2 ms on an
e-Series) with the joint speeds commanded by URScript and the acceleration to reach them with,
then reads the state properties to fill the RTDE outputs. Everything is SI: rad, rad/s, rad/s², A,
s. Joint index 0 is the base joint (joint 1 in UR numbering, the one driven in the collision
tests).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from app.devices.config import UR10_RATED_JOINT_SPEED_DEG_S

_PAPER_POSE_DEG = (0.0, -162.73, 55.77, -166.63, -90.0, 0.0)
PAPER_POSE_Q_RAD: np.ndarray = np.deg2rad(np.array(_PAPER_POSE_DEG))
"""The paper's pose q = [0, −162.73°, 55.77°, −166.63°, −90°, 0°] in rad (read-only array)."""
PAPER_POSE_Q_RAD.flags.writeable = False

UR10_MAX_JOINT_SPEED_RAD_S: np.ndarray = np.deg2rad(np.array(UR10_RATED_JOINT_SPEED_DEG_S))
"""UR10 joint speed limits (base, shoulder 120 °/s; elbow, wrists 180 °/s) in rad/s."""
UR10_MAX_JOINT_SPEED_RAD_S.flags.writeable = False


@runtime_checkable
class FakeURPlant(Protocol):
    """What the fake controller needs from a plant. All vectors are 6 joints, SI units."""

    def reset(self, q0_rad: np.ndarray) -> None:
        """Put the arm at rest at joint positions ``q0_rad`` (rad)."""
        ...

    def step(self, dt_s: float, qd_cmd_rad_s: np.ndarray, accel_rad_s2: float) -> None:
        """Advance ``dt_s`` seconds towards the commanded speeds ``qd_cmd_rad_s`` (rad/s),
        changing speed at most at ``accel_rad_s2`` (rad/s², leading axis)."""
        ...

    @property
    def q_rad(self) -> np.ndarray:
        """Measured joint positions, rad."""
        ...

    @property
    def qd_rad_s(self) -> np.ndarray:
        """Measured joint speeds, rad/s."""
        ...

    @property
    def current_a(self) -> np.ndarray:
        """Measured joint motor currents, A."""
        ...

    @property
    def target_q_rad(self) -> np.ndarray:
        """Target (trajectory-generator) joint positions, rad."""
        ...

    @property
    def target_qd_rad_s(self) -> np.ndarray:
        """Target joint speeds, rad/s."""
        ...


def _vec6(value: float | np.ndarray, what: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite")
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    out = arr.copy()
    out.flags.writeable = False
    return out


class KinematicPlant:
    """Kinematic arm: an acceleration-limited trajectory generator plus first-order velocity servo.

    Per step: the target speed ramps towards the command at most at ``accel`` (scaled per joint so
    all joints arrive together, the commanded leading axis at ``accel``); the measured speed
    follows the target speed with time constant ``servo_time_constant_s``; positions integrate the
    speeds. Currents are a constant offset plus Gaussian noise (no dynamics).

    Args:
        q0_rad: initial joint positions, rad (default: the paper's pose).
        servo_time_constant_s: velocity servo time constant, s (0 = measured equals target).
        current_offset_a: constant motor current per joint (scalar or 6-vector), A.
        current_noise_a: standard deviation of the current noise, A (0 = noiseless).
        max_speed_rad_s: joint speed limits, rad/s (commands are clipped to them).
        seed: seed of the noise generator (deterministic by default).
    """

    def __init__(
        self,
        q0_rad: np.ndarray | None = None,
        *,
        servo_time_constant_s: float = 0.01,
        current_offset_a: float | np.ndarray = 0.05,
        current_noise_a: float = 0.002,
        max_speed_rad_s: np.ndarray | None = None,
        seed: int | None = 0,
    ) -> None:
        if servo_time_constant_s < 0 or current_noise_a < 0:
            raise ValueError("time constant and noise must be non-negative")
        self._tau = float(servo_time_constant_s)
        self._offset = _vec6(current_offset_a, "current offset")
        self._noise = float(current_noise_a)
        self._vmax = _vec6(
            UR10_MAX_JOINT_SPEED_RAD_S if max_speed_rad_s is None else max_speed_rad_s, "limits"
        )
        self._rng = np.random.default_rng(seed)
        self._q = np.zeros(6)
        self._qd = np.zeros(6)
        self._target_q = np.zeros(6)
        self._target_qd = np.zeros(6)
        self._current = self._offset.copy()
        self.reset(PAPER_POSE_Q_RAD if q0_rad is None else q0_rad)

    def reset(self, q0_rad: np.ndarray) -> None:
        """At rest at ``q0_rad`` (rad)."""
        q0 = _vec6(q0_rad, "q0")
        self._q = q0.copy()
        self._target_q = q0.copy()
        self._qd = np.zeros(6)
        self._target_qd = np.zeros(6)
        self._current = self._sample_current()

    def step(self, dt_s: float, qd_cmd_rad_s: np.ndarray, accel_rad_s2: float) -> None:
        """Advance ``dt_s`` s towards ``qd_cmd_rad_s`` (rad/s) at ≤ ``accel_rad_s2`` (rad/s²)."""
        if not dt_s > 0:
            raise ValueError(f"dt must be positive, got {dt_s}")
        cmd = np.clip(_vec6(qd_cmd_rad_s, "qd command"), -self._vmax, self._vmax)
        accel = float(accel_rad_s2)
        if not (math.isfinite(accel) and accel > 0):
            raise ValueError(f"acceleration must be finite and positive, got {accel_rad_s2}")
        err = cmd - self._target_qd
        lead = float(np.max(np.abs(err)))
        if lead > 0:
            per_joint = accel * np.abs(err) / lead  # leading-axis scaling
            dv = np.clip(err, -per_joint * dt_s, per_joint * dt_s)
        else:
            dv = np.zeros(6)
        old_target_qd = self._target_qd
        self._target_qd = old_target_qd + dv
        self._target_q = self._target_q + 0.5 * (old_target_qd + self._target_qd) * dt_s
        old_qd = self._qd
        alpha = 1.0 if self._tau == 0 else 1.0 - math.exp(-dt_s / self._tau)
        self._qd = old_qd + alpha * (self._target_qd - old_qd)
        self._q = self._q + 0.5 * (old_qd + self._qd) * dt_s
        self._current = self._sample_current()

    def _sample_current(self) -> np.ndarray:
        if self._noise == 0:
            return self._offset.copy()
        return self._offset + self._rng.normal(0.0, self._noise, 6)

    @property
    def q_rad(self) -> np.ndarray:
        """Measured joint positions, rad."""
        return _readonly(self._q)

    @property
    def qd_rad_s(self) -> np.ndarray:
        """Measured joint speeds, rad/s."""
        return _readonly(self._qd)

    @property
    def current_a(self) -> np.ndarray:
        """Joint motor currents, A."""
        return _readonly(self._current)

    @property
    def target_q_rad(self) -> np.ndarray:
        """Target joint positions, rad."""
        return _readonly(self._target_q)

    @property
    def target_qd_rad_s(self) -> np.ndarray:
        """Target joint speeds, rad/s."""
        return _readonly(self._target_qd)
