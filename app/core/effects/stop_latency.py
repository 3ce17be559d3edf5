"""``stop_latency``: an extra reaction delay before braking, one per run.

Fitter form: braking starts d_i after the stop command. Alternative form: a delay growing with
speed plus per-run jitter.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from .base import (
    CandidateInfo,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    plus_minus,
    register_library_effect,
)


@register_library_effect
class StopLatency(LibraryEffect):
    """Fitter form: extra reaction delay before braking, per run (s); the servo is commanded to
    0 at the stop command but braking at a_stop starts ``delay_s`` later.

    ``delay_s``: a float (all runs) or one value per run.
    """

    effect_id: ClassVar[str] = "stop_latency"
    library_rank: ClassVar[int] = 7
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "stop_latency",
        "extra reaction delay before braking",
        "The robot starts braking later than the stop command: more travel after the stop, "
        "the servo coasts down before the brake deceleration takes over.",
        "braking starts d_i after the stop command (one delay per run)",
        ("delay growing with speed plus per-run jitter",),
        (ParameterRange("delay_s", "s", 0.0, 0.3, "reaction delay (UR cat 1/2 ≤ 24 ms nominal)"),),
        (("position", "P4"), ("velocity", "P4"), ("current", "P4")),
        "mean delay",
        "s",
    )
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec("delay_s", "s", 0.0, 0.5, 0.0, per_run=True),
    )
    replay_stage: ClassVar[str] = "stop"
    example: ClassVar = {"delay_s": np.array([0.05, 0.1, 0.07, 0.02])}
    #: below half a robot cycle a delay cannot be told from the recording's time steps
    min_resolved_delay_s: ClassVar[float | None] = 0.005

    def __init__(self, delay_s: float | Sequence[float] = 0.1):
        self.delay_s = np.asarray(delay_s, float)
        if np.any(self.delay_s < 0):
            raise ValueError("stop_latency delay_s must be ≥ 0")

    def stop_delay_s(self):
        return self.delay_s

    def magnitude(self) -> float:
        return float(np.mean(self.delay_s))

    @staticmethod
    def replay_stop_delay(p, run_index):
        a = np.asarray(p["delay_s"], float)
        return float(a) if a.ndim == 0 else float(a[run_index])

    @classmethod
    def describe(cls, p, u):
        return (
            f"Braking starts on average {plus_minus(p, u, 'delay_s', '.0f', 1000)} ms after the "
            "stop command, so the robot travels further into the surrogate after the stop."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        if not alternative:
            return cls(delay_s=u(0.03, 0.12))
        n = len(ctx.speeds_rad_s)
        return StopLatencyJitter(
            u(0.03, 0.1), u(2.0, 8.0), ctx.speeds_rad_s, rng.normal(0, 0.005, n)
        )


class StopLatencyJitter(StopLatency):
    """Alternative form: delay growing with speed plus per-run jitter.

    d_i = d0·(1 + κ·ω_i) + ε_i (s): κ (s/rad) is the relative delay increase per rad/s of
    speed, ε_i the per-run jitter (s).
    """

    def __init__(self, base_delay_s: float, speed_gain_s_per_rad: float, speeds_rad_s, jitter_s):
        delays = base_delay_s * (1.0 + speed_gain_s_per_rad * np.asarray(speeds_rad_s, float))
        super().__init__(np.maximum(delays + np.asarray(jitter_s, float), 0.0))


StopLatency.alternatives = (StopLatencyJitter,)
