"""``stream_latency``: a time offset between the sensor and robot streams.

Fitter form: y(t) = F(t − Δ). Alternative form: the delay plus the FDC's conversion averaging
(a boxcar). A constant offset within the fitted clock offset's bound is a nuisance parameter of
the baseline, not this effect.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .base import (
    CandidateInfo,
    Effect,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    plus_minus,
    register_library_effect,
)


class _SensorHistory(Effect):
    """Keeps the force at past sensor samples (for delays and averaging)."""

    def bind(self, n_runs: int) -> None:
        self._hist: list[np.ndarray] = []

    def _past(self, force_n, delay_samples: float):
        self._hist.append(np.array(np.broadcast_to(force_n, np.shape(force_n)), float))
        n = len(self._hist) - 1
        pos = n - delay_samples
        i0 = int(np.floor(pos))
        frac = pos - i0
        if i0 < 0:
            return np.zeros_like(self._hist[-1])
        f0 = self._hist[i0]
        f1 = self._hist[min(i0 + 1, n)]
        return (1.0 - frac) * f0 + frac * f1


class StreamLatencyAveraging(_SensorHistory):
    """Alternative form: delay plus the FDC's conversion averaging (boxcar over ``window_s``)."""

    effect_id: ClassVar[str] = "stream_latency"

    def __init__(self, delay_s: float, window_s: float):
        self.delay_s, self.window_s = float(delay_s), float(window_s)

    def sensor_force_n(self, force_n, dt_s):
        self._past(force_n, 0.0)
        n = len(self._hist) - 1
        d = int(np.rint(self.delay_s / dt_s))
        w = max(1, int(np.rint(self.window_s / dt_s)))
        idx = [i for i in range(n - d - w + 1, n - d + 1) if i >= 0]
        if not idx:
            return np.zeros_like(self._hist[-1])
        return np.mean([self._hist[i] for i in idx], axis=0) * (len(idx) / w)

    def magnitude(self) -> float:
        return self.delay_s + 0.5 * self.window_s


@register_library_effect
class StreamLatency(_SensorHistory, LibraryEffect):
    """Fitter form: the sensor stream lags the robot stream by Δ: y(t) = F(t − Δ).

    ``delay_s`` Δ (s): clock offset + pipeline latency; linear interpolation between samples.
    """

    effect_id: ClassVar[str] = "stream_latency"
    library_rank: ClassVar[int] = 6
    info: ClassVar[CandidateInfo] = CandidateInfo(
        "stream_latency",
        "time offset between sensor and robot streams",
        "The force sensor's stream lags the robot's (clock offset, pipeline, conversion "
        "averaging): the sensor's onset and stop come later than the current's.",
        "y(t) = F(t − Δ)",
        ("delay plus boxcar conversion averaging",),
        (ParameterRange("delay_s", "s", 0.005, 0.2, "stream delay Δ (tens of ms)"),),
        (("sensor", "P2"), ("sensor", "P3"), ("sensor", "P4")),
        "effective delay",
        "s",
    )
    alternatives: ClassVar[tuple[type[Effect], ...]] = (StreamLatencyAveraging,)
    fit_params: ClassVar[tuple[ParamSpec, ...]] = (ParamSpec("delay_s", "s", 0.0, 0.4, 0.005),)
    fit_null: ClassVar = {"delay_s": 0.0}
    replay_stage: ClassVar[str] = "sensor"
    example: ClassVar = {"delay_s": 0.036}
    #: below one sensor sample a delay cannot be told from the fitted clock offset
    min_resolved_delay_s: ClassVar[float | None] = 0.004

    def __init__(self, delay_s: float = 0.04):
        if delay_s < 0:
            raise ValueError("stream_latency delay_s must be ≥ 0")
        self.delay_s = float(delay_s)

    def sensor_force_n(self, force_n, dt_s):
        return self._past(force_n, self.delay_s / dt_s)

    def magnitude(self) -> float:
        return self.delay_s

    @staticmethod
    def replay_sensor(force_n, sensor_t_s, p):
        return np.interp(sensor_t_s - p["delay_s"], sensor_t_s, force_n, left=0.0)

    @classmethod
    def describe(cls, p, u):
        return (
            f"The sensor stream lags the robot stream by {plus_minus(p, u, 'delay_s', '.1f', 1000)}"
            " ms: the sensor's onset and stop come later than the current's."
        )

    @classmethod
    def sample(cls, rng, ctx, alternative):
        u = rng.uniform
        if not alternative:
            return cls(delay_s=u(0.02, 0.08))
        return StreamLatencyAveraging(u(0.01, 0.05), u(0.02, 0.06))
