"""Per-run pass/fail verdict of a measured force trace against an ISO/TS 15066 body region.

Convention (reference "Measurement practice", itself unconfirmed against ISO/PAS 5672): the
first ``transient_window_s`` seconds after first contact are the transient phase, whose peak is
compared with the transient limit (2 × quasi-static); the steady-state (sustained/clamping) force
is compared with the quasi-static limit. A value equal to its limit passes. Any contact with a
region where transient contact is not permissible (skull/forehead, face) fails.

Units: times in s, forces in N, margins in N and in % of the limit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from app.analysis.iso15066 import BodyRegion

DEFAULT_TRANSIENT_WINDOW_S = 0.5


@dataclass(frozen=True)
class Verdict:
    """Outcome of :func:`verdict` for one run.

    Margins are ``limit − value`` (positive = headroom, negative = exceedance) in N, and that
    margin as a percentage of the limit. Transient fields are ``None`` where the region has no
    transient limit. ``contact`` tells whether a contact time was given; without one the
    transient peak is the maximum of the whole trace.
    """

    region_id: str
    quasi_static_force_n: float
    quasi_static_limit_n: float
    quasi_static_margin_n: float
    quasi_static_margin_pct: float
    peak_transient_force_n: float
    transient_limit_n: float | None
    transient_margin_n: float | None
    transient_margin_pct: float | None
    transient_window_s: float
    contact: bool
    passed: bool
    reasons: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        """``"pass"`` or ``"fail"``."""
        return "pass" if self.passed else "fail"

    def to_dict(self) -> dict:
        """Plain dict of all fields plus ``label``."""
        data = asdict(self)
        data["reasons"] = list(self.reasons)
        data["label"] = self.label
        return data


def _as_finite_1d(values, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return arr


def _finite_float(value: float, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out!r}")
    return out


def _validate_trace(force_t_s, force_n) -> tuple[np.ndarray, np.ndarray]:
    t = _as_finite_1d(force_t_s, "force_t_s")
    f = _as_finite_1d(force_n, "force_n")
    if t.shape != f.shape:
        raise ValueError(
            f"force_t_s and force_n must have the same length, got {t.size} and {f.size}"
        )
    if np.any(np.diff(t) < 0.0):
        raise ValueError("force_t_s must be non-decreasing (sorted sample times)")
    return t, f


def peak_transient_force_n(
    force_t_s: np.ndarray,
    force_n: np.ndarray,
    contact_time_s: float | None,
    transient_window_s: float,
) -> float:
    """Maximum force in N within ``[contact_time_s, contact_time_s + transient_window_s]``
    (inclusive), or over the whole trace when ``contact_time_s`` is ``None``.

    Raises ``ValueError`` (naming ``contact_time_s``) if no sample lies in the window.
    """
    if contact_time_s is None:
        return float(np.max(force_n))
    in_window = (force_t_s >= contact_time_s) & (force_t_s <= contact_time_s + transient_window_s)
    if not np.any(in_window):
        raise ValueError(
            f"contact_time_s={contact_time_s:g} s: no force samples in the transient window "
            f"[{contact_time_s:g}, {contact_time_s + transient_window_s:g}] s "
            f"(trace spans {force_t_s[0]:g}–{force_t_s[-1]:g} s)"
        )
    return float(np.max(force_n[in_window]))


def _margin(limit_n: float, value_n: float) -> tuple[float, float]:
    margin_n = limit_n - value_n
    return margin_n, margin_n / limit_n * 100.0


def verdict(
    force_t_s,
    force_n,
    contact_time_s: float | None,
    steady_state_force_n: float,
    region: BodyRegion,
    transient_window_s: float = DEFAULT_TRANSIENT_WINDOW_S,
) -> Verdict:
    """Judge one run's force trace against ``region``.

    Args:
        force_t_s: sample times in s (1-D, finite, non-decreasing).
        force_n: force samples in N, same length as ``force_t_s``.
        contact_time_s: time of first contact in s, or ``None`` if no contact was detected (the
            transient peak is then the maximum of the whole trace, the conservative choice).
        steady_state_force_n: sustained (quasi-static) force in N, compared with the
            quasi-static limit.
        region: the body region whose limits apply.
        transient_window_s: length in s of the transient phase after contact (default 0.5 s).

    Returns:
        A :class:`Verdict`; ``passed`` is True only if both checks hold. On a region where
        transient contact is not permissible, any detected contact (``contact_time_s`` given)
        fails regardless of force.
    """
    t, f = _validate_trace(force_t_s, force_n)
    qs_force = _finite_float(steady_state_force_n, "steady_state_force_n")
    window = _finite_float(transient_window_s, "transient_window_s")
    if window <= 0.0:
        raise ValueError(f"transient_window_s must be > 0, got {window:g}")
    contact_t = None if contact_time_s is None else _finite_float(contact_time_s, "contact_time_s")

    peak = peak_transient_force_n(t, f, contact_t, window)
    qs_limit = region.force_quasi_static_n
    qs_margin_n, qs_margin_pct = _margin(qs_limit, qs_force)
    reasons: list[str] = []
    if qs_margin_n < 0.0:
        reasons.append(
            f"quasi-static force {qs_force:.1f} N exceeds the {region.name} limit "
            f"{qs_limit:.0f} N by {-qs_margin_n:.1f} N ({-qs_margin_pct:.1f} %)"
        )

    tr_limit = region.force_transient_n
    tr_margin_n: float | None = None
    tr_margin_pct: float | None = None
    if tr_limit is None:
        if contact_t is not None:
            reasons.append(
                f"contact with the {region.name} is not permissible "
                f"(contact at {contact_t:.3f} s, peak {peak:.1f} N)"
            )
    else:
        tr_margin_n, tr_margin_pct = _margin(tr_limit, peak)
        if tr_margin_n < 0.0:
            reasons.append(
                f"peak transient force {peak:.1f} N within {window:g} s of contact exceeds the "
                f"{region.name} transient limit {tr_limit:.0f} N by {-tr_margin_n:.1f} N "
                f"({-tr_margin_pct:.1f} %)"
            )

    return Verdict(
        region_id=region.region_id,
        quasi_static_force_n=qs_force,
        quasi_static_limit_n=qs_limit,
        quasi_static_margin_n=qs_margin_n,
        quasi_static_margin_pct=qs_margin_pct,
        peak_transient_force_n=peak,
        transient_limit_n=tr_limit,
        transient_margin_n=tr_margin_n,
        transient_margin_pct=tr_margin_pct,
        transient_window_s=window,
        contact=contact_t is not None,
        passed=not reasons,
        reasons=reasons,
    )
