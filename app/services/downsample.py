"""Stateless server-side downsampling for display (plotly-resampler style).

:func:`downsample` takes a time axis and values, an optional x-range ``[t0_s, t1_s]`` and a
point budget, and returns at most ``max_points`` points of that range: MinMaxLTTB (tsdownsample)
per contiguous segment, segments separated by a *gap break* — a point whose value is NaN
(``null`` in JSON), so Plotly does not draw a line across missing data. Segments end where the
time step exceeds ``gap_factor`` × the median step, and around non-finite values (e.g. the net's
prediction while compensation is off). Nothing is kept between calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from tsdownsample import MinMaxLTTBDownsampler

#: A time step larger than this many median steps is a gap.
DEFAULT_GAP_FACTOR = 4.0
#: MinMaxLTTB pre-selection ratio (tsdownsample's default).
MINMAX_RATIO = 4
#: Fewest points MinMaxLTTB accepts.
_MIN_LTTB_POINTS = 3


@dataclass(frozen=True)
class Downsampled:
    """Result: ``t_s`` and ``values`` (NaN = gap break), ``n_in_range`` raw samples in range,
    whether anything was dropped."""

    t_s: np.ndarray
    values: np.ndarray
    n_in_range: int
    downsampled: bool


def _segments(t: np.ndarray, finite: np.ndarray, gap_factor: float) -> list[tuple[int, int]]:
    """[start, stop) index ranges of finite samples without time gaps."""
    n = t.size
    if n == 0:
        return []
    cut = np.zeros(n + 1, dtype=bool)
    if n > 1:
        dt = np.diff(t)
        step = float(np.median(dt))
        if step > 0:
            cut[1:n][dt > gap_factor * step] = True
    edges = np.diff(np.concatenate(([0], finite.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    out: list[tuple[int, int]] = []
    gap_idx = np.flatnonzero(cut[1:n]) + 1
    for a, b in zip(starts, stops, strict=True):
        inner = gap_idx[(gap_idx > a) & (gap_idx < b)]
        bounds = [int(a), *inner.tolist(), int(b)]
        out += list(pairwise(bounds))
    return out


def _pick(t: np.ndarray, y: np.ndarray, n_out: int) -> np.ndarray:
    n = t.size
    if n <= n_out:
        return np.arange(n)
    if n_out < _MIN_LTTB_POINTS:
        return np.array([0, n - 1][:n_out], dtype=np.int64)
    idx = MinMaxLTTBDownsampler().downsample(
        t, y, n_out=n_out, minmax_ratio=MINMAX_RATIO, parallel=False
    )
    return np.asarray(idx, dtype=np.int64)


def downsample(
    t_s: np.ndarray,
    values: np.ndarray,
    *,
    max_points: int,
    t0_s: float | None = None,
    t1_s: float | None = None,
    gap_factor: float = DEFAULT_GAP_FACTOR,
) -> Downsampled:
    """At most ``max_points`` points (gap breaks included) of ``[t0_s, t1_s]``; ``t_s`` must be
    non-decreasing (s)."""
    if max_points < 2:
        raise ValueError(f"max_points must be ≥ 2, got {max_points}")
    t = np.asarray(t_s, dtype=np.float64)
    y = np.asarray(values)
    lo = 0 if t0_s is None else int(np.searchsorted(t, t0_s, side="left"))
    hi = t.size if t1_s is None else int(np.searchsorted(t, t1_s, side="right"))
    t, y = t[lo:hi], y[lo:hi]
    yf = y.astype(np.float64, copy=False)
    finite = np.isfinite(yf)
    segs = _segments(t, finite, gap_factor)
    n_in = int(t.size)
    if len(segs) > max_points // 4:  # too fragmented: one segment of the finite samples
        keep = np.flatnonzero(finite)
        segs = [(0, keep.size)] if keep.size else []
        t, yf = t[keep], yf[keep]
    n_finite = sum(b - a for a, b in segs)
    budget = max_points - max(len(segs) - 1, 0)
    ts: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    for k, (a, b) in enumerate(segs):
        share = budget if n_finite <= budget else max(1, int(budget * (b - a) / n_finite))
        idx = _pick(t[a:b], yf[a:b], min(share, b - a)) + a
        if k:
            ts.append(np.array([0.5 * (t[a - 1] + t[a]) if a > 0 else t[a]]))
            vs.append(np.array([np.nan]))
        ts.append(t[idx])
        vs.append(yf[idx])
    if not ts:
        return Downsampled(np.empty(0), np.empty(0), n_in, n_in > 0)
    t_out, v_out = np.concatenate(ts), np.concatenate(vs)
    if t_out.size > max_points:  # rounding safety: never exceed the budget
        t_out, v_out = t_out[:max_points], v_out[:max_points]
    return Downsampled(t_out, v_out, n_in, bool(n_finite > budget))
