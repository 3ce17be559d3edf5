"""``sensor_creep``: the capacitive sensor's reading creeping at constant force.

Fitter form: y = F + β·F̃ (F̃ a first-order low-pass of F), extended by the fitter with a second
term. Alternative forms: two creep terms, logarithmic creep (box spectrum).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .base import (
    HOLD_REF_S,
    CandidateInfo,
    Effect,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    box_spectrum,
    plus_minus,
    register_library_effect,
)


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
        return float(np.sum(self.beta * -np.expm1(-HOLD_REF_S / self.tau)))


class SensorCreepLogarithmic(Effect):
    """Alternative form: logarithmic creep (box spectrum of creep times τ_min–τ_max, 10 terms)."""

    effect_id: ClassVar[str] = "sensor_creep"

    def __init__(self, beta_total: float, tau_min_s: float, tau_max_s: float):
        self.beta_total, self.tau_min_s, self.tau_max_s = beta_total, tau_min_s, tau_max_s
        self._b, self._tau = box_spectrum(beta_total, tau_min_s, tau_max_s)

    def bind(self, n_runs: int) -> None:
        self._slow = np.zeros((self._b.size, n_runs))

    def sensor_force_n(self, force_n, dt_s):
        alpha = (-np.expm1(-dt_s / self._tau))[:, None]
        self._slow = self._slow + alpha * (force_n - self._slow)
        return force_n + (self._b[:, None] * self._slow).sum(axis=0)

    def magnitude(self) -> float:
        return float(np.sum(self._b * -np.expm1(-HOLD_REF_S / self._tau)))


@register_library_effect
class SensorCreep(LibraryEffect):
    """Fitter form: the capacitive reading creeps at constant force, y = F + β·F̃ with F̃ a
    first-order low-pass of F (time constant τ). ``beta`` (fraction), ``tau_s`` (s)."""

    effect_id: ClassVar[str] = "sensor_creep"
    library_rank: ClassVar[int] = 9
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "sensor_creep",
        "capacitive sensor reading creeping at constant force",
        "The soft capacitive sensor's reading drifts while the force is constant: the sensor "
        "changes in the hold but the robot's current (the force) does not.",
        "y = F + β·F̃, F̃ first-order low-pass of F (τ)",
        ("two creep terms β1·F̃_τ1 + β2·F̃_τ2", "logarithmic creep (box spectrum)"),
        (
            ParameterRange("beta", "1", -0.3, 0.3, "creep fraction (few % to > 10 % FS)"),
            ParameterRange("tau_s", "s", 0.1, 20.0, "creep time constant"),
        ),
        (("sensor", "P5"),),
        "fraction crept 5 s after a step",
        "1",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (SensorCreepTwoTerm, SensorCreepLogarithmic)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("beta", "1", -0.6, 0.6, 0.03),
        ParamSpec("tau_s", "s", 0.03, 40.0, 2.0, log=True),
    )
    fit_extension: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("beta2", "1", -0.6, 0.6, 0.0),
        ParamSpec("tau2_s", "s", 0.03, 40.0, 6.0, log=True),
    )
    fit_null: ClassVar = {"beta": 0.0}
    replay_stage: ClassVar[str] = "sensor"
    example: ClassVar = {"beta": 0.1, "tau_s": 2.0}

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
        return float(self.beta * -np.expm1(-HOLD_REF_S / self.tau_s))

    @staticmethod
    def replay_sensor(force_n, sensor_t_s, p):
        from scipy.signal import lfilter  # scipy.signal costs ≈ 1 s to import: only where used

        dt_s = float(np.median(np.diff(sensor_t_s))) if sensor_t_s.size > 1 else 4e-3
        terms = [(p["beta"], p["tau_s"])]
        if "beta2" in p:
            terms.append((p["beta2"], p["tau2_s"]))
        out = force_n
        for beta, tau in terms:
            alpha = -np.expm1(-dt_s / tau)
            out = out + beta * lfilter([alpha], [1.0, alpha - 1.0], force_n)
        return out

    @classmethod
    def from_fit(cls, params, base, lever_arm_m):
        if "beta2" in params:
            return SensorCreepTwoTerm(
                params["beta"], params["tau_s"], params["beta2"], params["tau2_s"]
            )
        return cls(**params)

    @classmethod
    def describe(cls, p, u):
        return (
            f"The sensor reading creeps by {plus_minus(p, u, 'beta', '.1f', 100)} % of the force "
            f"with a time constant of {plus_minus(p, u, 'tau_s', '.2f')} s while the force (and "
            "the current) stay constant."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        if not alternative:
            return cls(beta=u(0.05, 0.2), tau_s=u(0.5, 4.0))
        if rng.random() < 0.5:
            return SensorCreepTwoTerm(u(0.03, 0.1), u(0.2, 1.0), u(0.03, 0.1), u(2.0, 8.0))
        return SensorCreepLogarithmic(u(0.08, 0.25), u(0.1, 0.5), u(4.0, 12.0))
