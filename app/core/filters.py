"""Causal running median (the paper's 40-point window filter of the measured current).

A causal N-point running median lags a ramp by (N − 1)/2 samples: 19.5 samples = 195 ms for
N = 40 at the 10 ms cycle. Before N samples exist, the median is taken over those available.
"""

from __future__ import annotations

import numpy as np


class BatchedCausalMedian:
    """Running median over the last ``window`` samples for ``n_runs`` runs at once.

    ``update(x)`` takes one new sample per run (shape ``(n_runs,)``) and returns the median of
    the samples seen so far within the window. For even windows the median is the mean of the
    two middle order statistics (as MATLAB's ``median`` and numpy's).
    """

    def __init__(self, n_runs: int, window: int):
        if window < 1:
            raise ValueError(f"median window must be ≥ 1 sample, got {window}")
        self.window = int(window)
        self._buf = np.zeros((n_runs, self.window))
        self._count = 0

    def update(self, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Push one sample per run; return the running medians. ``rows`` (a boolean mask over
        runs): compute the median only there (NaN elsewhere) — every run's window is still
        updated, so a row asked for later gets its exact median."""
        w = self.window
        self._buf[:, self._count % w] = x
        self._count += 1
        n = min(self._count, w)
        data = self._buf[:, :n] if n < w else self._buf
        if rows is None:
            return _median_rows(data)
        out = np.full(data.shape[0], np.nan)
        if rows.any():
            out[rows] = _median_rows(data[rows])
        return out


def _median_rows(data: np.ndarray) -> np.ndarray:
    # a full sort of each short row is ≈ 3× faster than np.partition with the two middle
    # order statistics as kth (40-sample rows, numpy 2), and gives the same numbers
    n = data.shape[1]
    mid = n // 2
    ordered = np.sort(data, axis=1)
    if n % 2:
        return ordered[:, mid]
    return 0.5 * (ordered[:, mid - 1] + ordered[:, mid])


def causal_median(x: np.ndarray, window: int) -> np.ndarray:
    """Offline causal running median of a 1-D signal (same semantics as the batched filter)."""
    x = np.asarray(x, dtype=float)
    filt = BatchedCausalMedian(1, window)
    return np.array([filt.update(np.array([v]))[0] for v in x])
