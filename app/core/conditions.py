"""The conditions a stored run was commanded under, as a typed record.

A run row keeps its conditions as JSON (``run.conditions``: what the campaign planned, what an
imported bundle stated). :class:`RunConditions` is the one typed view of that JSON: the stop
rule, the hold, the seed and stream, the controller and sensor rates, the backend and the
device calibration snapshot, with the defaults stated once here (the paper's rule: stop when
the measured current exceeds 1.75 A, median window 40 samples, 7 s hold). Every reader goes
through :meth:`RunConditions.from_json`; keys it does not know are kept in ``extra`` and
written back by :meth:`RunConditions.to_json`, so a round trip loses nothing.

SI units: seconds, amperes, hertz.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .control import StopRule

#: Hold after the expected stop before the run ends (s): the steady state is read at its end.
HOLD_S = 7.0
#: The controller cycle of the paper's UR10 (CB3, 125 Hz is 8 ms; the twin and the campaign
#: plans use 10 ms), s.
CYCLE_S = 0.01
#: The FDC2214 read-out rate of the paper's device, Hz.
SENSOR_RATE_HZ = 250.0

#: The JSON keys :class:`RunConditions` types (everything else goes to ``extra``).
TYPED_KEYS = (
    "stop_current_a",
    "stop_signal",
    "median_window",
    "hold_s",
    "seed",
    "stream_id",
    "phase",
    "cycle_s",
    "sensor_rate_hz",
    "backend",
    "calibration",
)


class ConditionsError(ValueError):
    """A stored or submitted ``conditions`` object with a bad value; names the key."""

    def __init__(self, key: str, message: str):
        super().__init__(f"conditions.{key}: {message}")
        self.key = key


def _number(d: Mapping, key: str, default: float, *, positive: bool = False) -> float:
    v = d.get(key)
    if v is None:
        return default
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ConditionsError(key, f"expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v) or (positive and v <= 0):
        raise ConditionsError(
            key, f"expected a finite{' positive' if positive else ''} number, got {v!r}"
        )
    return v


def _integer(d: Mapping, key: str, default: int | None) -> int | None:
    v = d.get(key)
    if v is None:
        return default
    if isinstance(v, numbers.Integral) and not isinstance(v, bool):
        return int(v)  # exact: a large seed is not rounded through a float
    if (
        isinstance(v, bool)
        or not isinstance(v, numbers.Real)
        or not math.isfinite(float(v))
        or float(v) != int(v)
    ):
        raise ConditionsError(key, f"expected an integer, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class RunConditions:
    """Typed view of a run's ``conditions`` JSON (see the module docstring).

    ``stop``: the stop rule (threshold A, signal, median window in samples); ``hold_s``: hold
    after the expected stop (s); ``seed`` / ``stream_id``: the simulated run's noise stream
    (None where the run was recorded); ``phase``: the campaign stage (``calibration``,
    ``evaluation``, ``main``); ``cycle_s``: controller cycle (s); ``sensor_rate_hz``: sensor
    rate (Hz); ``backend``: ``sim`` or ``physical`` (None: not stated); ``calibration``: the
    device-calibration snapshot the run was scored with (JSON, None: not stated);
    ``extra``: every other key, kept as it was.
    """

    stop: StopRule = field(default_factory=StopRule)
    hold_s: float = HOLD_S
    seed: int | None = None
    stream_id: int | None = None
    phase: str | None = None
    cycle_s: float = CYCLE_S
    sensor_rate_hz: float = SENSOR_RATE_HZ
    backend: str | None = None
    calibration: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    # the stop rule's fields under the names the JSON, the forms and the pages use
    @property
    def stop_current_a(self) -> float:
        return self.stop.threshold_a

    @property
    def stop_signal(self) -> str:
        return self.stop.signal

    @property
    def median_window(self) -> int:
        return self.stop.median_window

    @classmethod
    def from_json(cls, d: Mapping[str, Any] | None) -> RunConditions:
        """Parse ``run.conditions``; a missing key takes its default, a bad value raises
        :class:`ConditionsError` naming the key."""
        d = dict(d or {})
        default = StopRule()
        signal = d.get("stop_signal")
        signal = default.signal if signal is None else signal
        if not isinstance(signal, str):
            raise ConditionsError("stop_signal", f"expected a string, got {signal!r}")
        window = _integer(d, "median_window", default.median_window)
        assert window is not None
        threshold = _number(d, "stop_current_a", default.threshold_a, positive=True)
        try:
            stop = StopRule(threshold_a=threshold, signal=signal, median_window=window)
        except ValueError as exc:  # StopRule's own checks (signal, window)
            key = "stop_signal" if "signal" in str(exc) else "median_window"
            raise ConditionsError(key, str(exc)) from exc
        for key in ("phase", "backend"):
            if d.get(key) is not None and not isinstance(d[key], str):
                raise ConditionsError(key, f"expected a string, got {d[key]!r}")
        cal = d.get("calibration")
        if cal is not None and not isinstance(cal, Mapping):
            raise ConditionsError("calibration", f"expected an object, got {type(cal).__name__}")
        hold = _number(d, "hold_s", HOLD_S)
        if hold < 0:
            raise ConditionsError("hold_s", f"expected ≥ 0 s, got {hold!r}")
        return cls(
            stop=stop,
            hold_s=hold,
            seed=_integer(d, "seed", None),
            stream_id=_integer(d, "stream_id", None),
            phase=d.get("phase"),
            cycle_s=_number(d, "cycle_s", CYCLE_S, positive=True),
            sensor_rate_hz=_number(d, "sensor_rate_hz", SENSOR_RATE_HZ, positive=True),
            backend=d.get("backend"),
            calibration=None if cal is None else dict(cal),
            extra={k: v for k, v in d.items() if k not in TYPED_KEYS},
        )

    def to_json(self) -> dict[str, Any]:
        """The JSON object (``extra`` first, the typed keys over it; None values left out)."""
        out: dict[str, Any] = dict(self.extra)
        out.update(
            {
                "stop_current_a": float(self.stop.threshold_a),
                "stop_signal": self.stop.signal,
                "median_window": int(self.stop.median_window),
                "hold_s": float(self.hold_s),
                "cycle_s": float(self.cycle_s),
                "sensor_rate_hz": float(self.sensor_rate_hz),
            }
        )
        for key in ("seed", "stream_id", "phase", "backend"):
            if (v := getattr(self, key)) is not None:
                out[key] = v
        if self.calibration is not None:
            out["calibration"] = dict(self.calibration)
        return out
