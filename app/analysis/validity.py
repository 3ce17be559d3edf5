"""Test validity: is a recorded run a collision test whose force may be judged at all?

A verdict (pass/fail against ISO/TS 15066) is only meaningful for a run that made contact, was
ended by the stop rule, held long enough to reach a steady state, had a working sensor and had
the drift applied that was commanded. :func:`check_validity` checks these on the recording
alone — the stored series and the run's conditions — so a physical, an imported and a simulated
run are checked alike. Pure: arrays and dicts in, a :class:`Validity` out (no HTTP, no SQL).

Reasons a run is **invalid** (ids are stable, machine-readable):

``no_contact``
    The calibrated force never exceeds :data:`CONTACT_THRESHOLD_N`.
``no_stop``
    No stop at all (the stop rule never fired and nothing else stopped the run).
``stopped_otherwise``
    The run records a stop reason other than the stop rule (fail-safe, operator stop,
    maximum duration): the force is not the one the stop rule would have produced.
``hold_too_short``
    No steady state: the hold after the stop command is shorter than the steady-state window
    (:data:`HOLD_WINDOW_S`), or the force still changes by more than
    :data:`HOLD_MAX_SLOPE_N_PER_S` (least-squares slope over that window).
``sensor_stalled``
    At least :data:`STALL_MIN_S` of identical consecutive sensor samples (a real FDC2214
    reading carries hundreds of counts of noise; the twin's σ is 500 counts).
``sensor_saturated``
    Counts at the FDC2214's 28-bit cap (2²⁸ − 1) or at 0: the reading is clipped.
``drift_mismatch``
    The slope of raw − measured current against time differs from the commanded drift rate
    by more than max(:data:`DRIFT_TOL_ABS_A_PER_S`, :data:`DRIFT_TOL_REL` × |commanded|).

**Flags** (shown next to the verdict, they do not invalidate):

``extrapolated``
    The calibration is used outside the force range it was fitted on (peak force above the
    range's top, or an in-contact steady-state force below its bottom): the value says how far
    (``max_force_n / fit top``). Kept a flag because the fits are straight lines through the
    device's own indentation data and extrapolating them is a stated uncertainty, not a broken
    test; a report must show it. A calibration without a recorded range gets the flag with
    ``range_known: false``.

Units: s, N, A, A/s, counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.physics import FDC2214_MAX_COUNTS

#: Force (N) the calibrated sensor must exceed for the run to count as a contact. The twin's
#: sensor noise is σ ≈ 0.26 N (500 counts at 1900 counts/N), so 5 N is ≈ 19 σ and never reached
#: by noise; it is < 8 % of the lowest permissible limit (face, 65 N), so a real contact that
#: matters is never missed. (The contact *onset* time stays the metrics' 2 N crossing.)
CONTACT_THRESHOLD_N = 5.0

#: Steady-state window at the end of the hold (s): the same window the metrics average over.
HOLD_WINDOW_S = 1.0

#: Largest |dF/dt| (N/s) over the steady-state window for a steady state. 1 N/s changes the
#: force by 1 N across the window (< 1 % of the forearm's 160 N limit); the least-squares slope
#: of pure sensor noise over 1 s at 250 Hz has a standard error of ≈ 0.06 N/s.
HOLD_MAX_SLOPE_N_PER_S = 1.0

#: Shortest run of identical consecutive sensor samples (s) that counts as a stalled sensor:
#: the FDC2214 reader's own stall timeout (0.1 s, 25 samples at 250 Hz).
STALL_MIN_S = 0.1
#: ... and never fewer samples than this (a coarse rate would make 0.1 s one or two samples).
STALL_MIN_SAMPLES = 5

#: Drift tolerance: 1 mA/s absolute (1/30 of the smallest drift step of the paper's plan,
#: 30 mA/s) or 5 % of the commanded rate, whichever is larger.
DRIFT_TOL_ABS_A_PER_S = 1e-3
DRIFT_TOL_REL = 0.05

#: Stop reasons that are the stop rule firing (executor id; the scorer's text for sim runs).
STOP_RULE_REASONS = frozenset({"current_threshold", "current above stop threshold"})
#: Stop reasons that mean "no stop" rather than "stopped otherwise".
NO_STOP_REASONS = frozenset({"no stop before run end"})

#: Reason ids, in the order they are checked (and listed).
REASON_IDS = (
    "sensor_saturated",
    "sensor_stalled",
    "no_contact",
    "no_stop",
    "stopped_otherwise",
    "hold_too_short",
    "drift_mismatch",
)
FLAG_IDS = ("extrapolated",)


@dataclass(frozen=True)
class Finding:
    """One reason or flag: ``id`` (see the module docstring), a sentence, numbers behind it."""

    id: str
    message: str
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "message": self.message, "details": _plain(self.details)}


@dataclass(frozen=True)
class Validity:
    """``valid`` iff no reason; ``flags`` never invalidate; ``criteria`` are the thresholds."""

    reasons: list[Finding]
    flags: list[Finding]
    criteria: dict[str, Any]

    @property
    def valid(self) -> bool:
        return not self.reasons

    def to_dict(self) -> dict[str, Any]:
        return {
            "valid": self.valid,
            "reasons": [r.to_dict() for r in self.reasons],
            "flags": [f.to_dict() for f in self.flags],
            "criteria": dict(self.criteria),
            "checked": "recording",
        }


def criteria() -> dict[str, Any]:
    """The thresholds every report states."""
    return {
        "contact_threshold_n": CONTACT_THRESHOLD_N,
        "hold_window_s": HOLD_WINDOW_S,
        "hold_max_slope_n_per_s": HOLD_MAX_SLOPE_N_PER_S,
        "stall_min_s": STALL_MIN_S,
        "sensor_cap_counts": FDC2214_MAX_COUNTS,
        "drift_tol_abs_a_per_s": DRIFT_TOL_ABS_A_PER_S,
        "drift_tol_rel": DRIFT_TOL_REL,
    }


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _longest_constant_run(raw: np.ndarray) -> tuple[int, int]:
    """(length, start index) of the longest run of identical consecutive values."""
    if raw.size == 0:
        return 0, 0
    change = np.flatnonzero(np.diff(raw) != 0) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [raw.size]))
    lengths = ends - starts
    k = int(np.argmax(lengths))
    return int(lengths[k]), int(starts[k])


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    if t.size < 2 or float(np.ptp(t)) == 0.0:
        return float("nan")
    tc = t - t.mean()
    return float(np.sum(tc * (y - y.mean())) / np.sum(tc * tc))


def _sensor_findings(sensor_t_s: np.ndarray, raw: np.ndarray) -> list[Finding]:
    out: list[Finding] = []
    clipped = (raw >= FDC2214_MAX_COUNTS) | (raw <= 0)
    if clipped.any():
        i = int(np.flatnonzero(clipped)[0])
        out.append(
            Finding(
                "sensor_saturated",
                f"sensor counts clipped at the FDC2214 28-bit range ({int(clipped.sum())} "
                f"samples at {FDC2214_MAX_COUNTS} or 0, first at {sensor_t_s[i]:.3f} s)",
                {"n_samples": int(clipped.sum()), "first_t_s": float(sensor_t_s[i])},
            )
        )
    dt = float(np.median(np.diff(sensor_t_s))) if sensor_t_s.size > 1 else float("nan")
    need = STALL_MIN_SAMPLES
    if math.isfinite(dt) and dt > 0.0:
        need = max(STALL_MIN_SAMPLES, math.ceil(STALL_MIN_S / dt - 1e-9))
    unclipped = np.where(clipped, -1 - np.arange(raw.size), raw)  # clipped runs: not a stall
    length, start = _longest_constant_run(unclipped)
    if length >= need:
        out.append(
            Finding(
                "sensor_stalled",
                f"sensor flat-lined: {length} identical samples ({int(raw[start])} counts) "
                f"from {sensor_t_s[start]:.3f} s (≥ {need} samples = {STALL_MIN_S:g} s is a "
                "stall)",
                {
                    "n_samples": length,
                    "start_t_s": float(sensor_t_s[start]),
                    "counts": int(raw[start]),
                    "min_samples": need,
                },
            )
        )
    return out


def check_validity(
    *,
    t_s,
    sensor_t_s,
    sensor_raw,
    force_n,
    stop_time_s: float | None,
    stop_reason: str | None = None,
    current_raw_a=None,
    current_meas_a=None,
    drift_a_per_s: float | None = None,
    force_range_n: tuple[float, float] | None = None,
) -> Validity:
    """Check one run (see the module docstring).

    Args:
        t_s: robot-stream times (s from run start).
        sensor_t_s, sensor_raw, force_n: sensor times (s, same clock), FDC2214 counts and the
            calibrated force (N) at those times.
        stop_time_s: the stop command's time (s), ``None``/NaN if no stop.
        stop_reason: why the run stopped, as recorded (executor id, or the scorer's sentence);
            ``None``: the stop rule if there was a stop.
        current_raw_a, current_meas_a: the robot's current and the drifted reading (A) on
            ``t_s``; the drift check is skipped when either is missing.
        drift_a_per_s: commanded drift rate (A/s; readings drift low), ``None`` to skip.
        force_range_n: (low, high) force range (N) of the calibration fit, ``None`` if unknown.
    """
    t = np.asarray(t_s, dtype=float)
    st = np.asarray(sensor_t_s, dtype=float)
    raw = np.asarray(sensor_raw)
    force = np.asarray(force_n, dtype=float)
    stop = float("nan") if stop_time_s is None else float(stop_time_s)
    stopped = math.isfinite(stop)
    reasons = _sensor_findings(st, raw)

    peak = float(np.max(force)) if force.size else float("nan")
    contact = math.isfinite(peak) and peak > CONTACT_THRESHOLD_N
    if not contact:
        reasons.append(
            Finding(
                "no_contact",
                f"no contact: the force never exceeds {CONTACT_THRESHOLD_N:g} N "
                f"(peak {peak:.2f} N)",
                {"peak_force_n": peak, "threshold_n": CONTACT_THRESHOLD_N},
            )
        )

    reason = (stop_reason or "").strip()
    other = bool(reason) and reason not in STOP_RULE_REASONS and reason not in NO_STOP_REASONS
    by_rule = stopped and not other
    if other:
        at = f" at {stop:.3f} s" if stopped else ""
        reasons.append(
            Finding(
                "stopped_otherwise",
                f"stopped by {reason}{at}, not by the stop rule",
                {"stop_reason": reason, "stop_time_s": stop},
            )
        )
    elif not stopped:
        reasons.append(
            Finding(
                "no_stop",
                "the stop rule never fired: no stop command before the run ended",
                {"stop_reason": reason or None},
            )
        )

    if by_rule and t.size:
        t_end = float(t[-1])
        hold = t_end - stop
        window = st >= st[-1] - HOLD_WINDOW_S if st.size else np.zeros(0, bool)
        slope = _slope(st[window], force[window]) if st.size else float("nan")
        short = hold < HOLD_WINDOW_S
        moving = not math.isfinite(slope) or abs(slope) > HOLD_MAX_SLOPE_N_PER_S
        if short or moving:
            why = (
                f"the hold after the stop is {hold:.2f} s, shorter than the {HOLD_WINDOW_S:g} s "
                "steady-state window"
                if short
                else f"the force still changes by {slope:+.2f} N/s over the last "
                f"{HOLD_WINDOW_S:g} s (steady state: |dF/dt| ≤ {HOLD_MAX_SLOPE_N_PER_S:g} N/s)"
            )
            reasons.append(
                Finding(
                    "hold_too_short",
                    f"no steady state: {why}",
                    {
                        "hold_s": hold,
                        "slope_n_per_s": slope,
                        "window_s": HOLD_WINDOW_S,
                        "max_slope_n_per_s": HOLD_MAX_SLOPE_N_PER_S,
                    },
                )
            )

    if current_raw_a is not None and current_meas_a is not None and drift_a_per_s is not None:
        diff = np.asarray(current_raw_a, float) - np.asarray(current_meas_a, float)
        ok = np.isfinite(diff)
        applied = _slope(t[ok], diff[ok]) if ok.sum() > 1 else float("nan")
        commanded = float(drift_a_per_s)
        tol = max(DRIFT_TOL_ABS_A_PER_S, DRIFT_TOL_REL * abs(commanded))
        if math.isfinite(applied) and abs(applied - commanded) > tol:
            reasons.append(
                Finding(
                    "drift_mismatch",
                    f"drift applied {applied * 1e3:.1f} mA/s, commanded "
                    f"{commanded * 1e3:.1f} mA/s (tolerance ±{tol * 1e3:.1f} mA/s)",
                    {
                        "applied_a_per_s": applied,
                        "commanded_a_per_s": commanded,
                        "tolerance_a_per_s": tol,
                    },
                )
            )

    flags: list[Finding] = []
    if contact:
        flags.extend(_extrapolation(force, st, peak, force_range_n))
    order = {rid: i for i, rid in enumerate(REASON_IDS)}
    reasons.sort(key=lambda r: order[r.id])
    return Validity(reasons=reasons, flags=flags, criteria=criteria())


def _extrapolation(
    force: np.ndarray, st: np.ndarray, peak: float, force_range_n: tuple[float, float] | None
) -> list[Finding]:
    if force_range_n is None:
        return [
            Finding(
                "extrapolated",
                "the calibration's fitted force range is not recorded: whether the forces lie "
                "inside it is unknown",
                {"range_known": False, "max_force_n": peak},
            )
        ]
    lo, hi = (float(v) for v in force_range_n)
    window = st >= st[-1] - HOLD_WINDOW_S
    steady = float(np.mean(force[window])) if window.any() else float("nan")
    above = peak > hi
    below = math.isfinite(steady) and CONTACT_THRESHOLD_N < steady < lo
    if not (above or below):
        return []
    parts = []
    if above:
        parts.append(f"peak {peak:.1f} N is {peak / hi:.2f} × the fit's top ({hi:g} N)")
    if below:
        parts.append(f"steady-state {steady:.1f} N lies below the fit's bottom ({lo:g} N)")
    return [
        Finding(
            "extrapolated",
            f"calibration extrapolated beyond its {lo:g}–{hi:g} N fit: " + "; ".join(parts),
            {
                "range_known": True,
                "fit_range_n": [lo, hi],
                "max_force_n": peak,
                "max_over_fit_top": peak / hi if hi > 0 else None,
                "steady_state_force_n": steady,
                "below_range": below,
            },
        )
    ]


# --- verdicts routed through validity --------------------------------------------------------


def judged_verdict(verdict: dict[str, Any], validity: dict[str, Any]) -> dict[str, Any]:
    """A stored verdict dict with its validity and, where assessed, its uncertainty.

    An invalid run gets ``label`` ``"invalid"``, ``passed`` ``None`` (neither pass nor fail)
    and its validity messages as ``reasons``. A valid run with an ``uncertainty`` section
    (:func:`app.analysis.uncertainty.assess`) takes that section's label — ``pass`` (F + U ≤
    limit), ``fail`` (F − U > limit) or ``inconclusive`` (``passed`` ``None``) — and an
    inconclusive run's first reason names the force whose band straddles its limit.
    """
    from .uncertainty import inconclusive_reason

    out = dict(verdict)
    out["validity"] = validity
    if not validity.get("valid", True):
        out["label"] = "invalid"
        out["passed"] = None
        out["reasons"] = [str(r.get("message", r.get("id"))) for r in validity.get("reasons", [])]
        return out
    unc = out.get("uncertainty")
    if unc:
        label = unc["label"]
        out["label"] = label
        out["passed"] = {"pass": True, "fail": False}.get(label)
        base = [r for r in out.get("reasons", []) if not str(r).startswith("inconclusive")]
        out["reasons"] = [inconclusive_reason(unc), *base] if label == "inconclusive" else base
    return out


def reassess_verdict(stored: dict[str, Any], repeatability) -> dict[str, Any]:
    """A stored verdict re-assessed with a campaign's repeatability (its per-run budget kept);
    a verdict without a budget (stored before uncertainty was assessed) is returned as is."""
    from .uncertainty import assess

    budget = stored.get("uncertainty_budget")
    if not budget or "validity" not in stored:
        return dict(stored)
    point = dict(stored)
    point["passed"] = (
        stored.get("uncertainty", {}).get("point_label", stored.get("label")) == "pass"
    )
    point["uncertainty"] = assess(point, budget, repeatability)
    return judged_verdict(point, stored["validity"])


def _legacy_validity(verdict: dict[str, Any], metrics: dict[str, Any] | None) -> dict[str, Any]:
    """What can still be told of a verdict stored before validity was checked."""
    m = metrics or {}
    reasons = []
    peak = m.get("peak_force_n")
    if verdict.get("contact") is False or (peak is not None and peak <= CONTACT_THRESHOLD_N):
        reasons.append(
            {
                "id": "no_contact",
                "message": f"no contact: the force never exceeds {CONTACT_THRESHOLD_N:g} N",
                "details": {"peak_force_n": peak},
            }
        )
    if m.get("stopped") is False:
        reasons.append({"id": "no_stop", "message": "the stop rule never fired", "details": {}})
    return {
        "valid": not reasons,
        "reasons": reasons,
        "flags": [],
        "criteria": criteria(),
        "checked": "partial: scored before validity checks (contact and stop only)",
    }


def verdict_view(
    verdict: dict[str, Any] | None, metrics: dict[str, Any] | None = None
) -> dict[str, Any] | None:
    """The one way every surface (API, pages, PDF, exports, summaries) reads a stored verdict.

    ``label`` is ``"pass"``, ``"fail"``, ``"inconclusive"`` or ``"invalid"``; ``validity`` is
    always there (a
    verdict stored before validity was checked gets what its metrics still tell).
    """
    if verdict is None:
        return None
    if "validity" in verdict:
        return dict(verdict)
    return judged_verdict(verdict, _legacy_validity(verdict, metrics))


def verdict_label(verdict: dict[str, Any] | None, metrics: dict[str, Any] | None = None) -> str:
    """``"pass"``, ``"fail"``, ``"inconclusive"``, ``"invalid"`` or ``""`` (no verdict)."""
    v = verdict_view(verdict, metrics)
    return "" if v is None else str(v.get("label", ""))


def split_valid(verdicts: list[dict[str, Any] | None]) -> tuple[list[int], list[int]]:
    """Indices of valid and of invalid verdicts (``None`` entries are in neither)."""
    valid, invalid = [], []
    for i, v in enumerate(verdicts):
        if v is None:
            continue
        (invalid if verdict_view(v).get("label") == "invalid" else valid).append(i)
    return valid, invalid
