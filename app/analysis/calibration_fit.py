"""Biofidelic device calibration from indentation-test data (paper §3.2, Fig. 7).

An indentation test records, per load step, the change in FDC2214 raw counts from the unloaded
start (Δcounts), the applied force in N and the device's deformation in mm. Both force and
deformation are fitted as straight lines in Δcounts by ordinary least squares, and returned as a
:class:`app.core.calibration.DeviceCalibration`.

CSV format: a header row with the columns ``delta_counts`` (alias ``counts``), ``force_n`` and
``deformation_mm`` (any order, extra columns ignored, surrounding whitespace and a UTF-8 BOM
tolerated, blank lines skipped), then one numeric row per load step.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from app.core.calibration import DeviceCalibration, LinearFit

COUNTS_COLUMN = "delta_counts"
COUNTS_ALIASES = ("counts",)
FORCE_COLUMN = "force_n"
DEFORMATION_COLUMN = "deformation_mm"
REQUIRED_COLUMNS = (COUNTS_COLUMN, FORCE_COLUMN, DEFORMATION_COLUMN)
MIN_ROWS = 3


class CalibrationDataError(ValueError):
    """Invalid indentation-test data. ``source``, ``line`` (1-based, header = 1) and ``column``
    locate the problem where known (``None`` otherwise) and appear in the message."""

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        line: int | None = None,
        column: str | None = None,
    ) -> None:
        self.source = source
        self.line = line
        self.column = column
        self.reason = message
        where = []
        if source is not None:
            where.append(str(source))
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(f"column {column!r}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


def ols_fit(x: np.ndarray, y: np.ndarray) -> LinearFit:
    """OLS line y = slope·x + intercept with R² (NaN when y is constant). Needs x not constant."""
    x_mean = float(np.mean(x))
    y_mean = float(np.mean(y))
    sxx = float(np.sum((x - x_mean) ** 2))
    slope = float(np.sum((x - x_mean) * (y - y_mean)) / sxx)
    intercept = y_mean - slope * x_mean
    sse = float(np.sum((y - (slope * x + intercept)) ** 2))
    sst = float(np.sum((y - y_mean) ** 2))
    r2 = 1.0 - sse / sst if sst > 0.0 else float("nan")
    n = x.size
    covariance = None
    if n > 2:
        # OLS covariance of (slope, intercept): s²·(XᵀX)⁻¹ with s² = SSE/(n − 2)
        s2 = sse / (n - 2)
        var_slope = s2 / sxx
        covariance = (
            (var_slope, -x_mean * var_slope),
            (-x_mean * var_slope, s2 * (1.0 / n + x_mean * x_mean / sxx)),
        )
    return LinearFit(slope=slope, intercept=intercept, r2=r2, covariance=covariance)


def _column_array(values, column: str, source: str | None) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise CalibrationDataError(
            f"must be one-dimensional, got shape {arr.shape}", source=source, column=column
        )
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise CalibrationDataError(
            f"non-finite value at index {int(bad[0])}", source=source, column=column
        )
    return arr


def fit_calibration(
    delta_counts: Sequence[float] | np.ndarray,
    force_n: Sequence[float] | np.ndarray,
    deformation_mm: Sequence[float] | np.ndarray,
    name: str,
    date: str = "",
    *,
    source: str = "indentation test arrays",
) -> DeviceCalibration:
    """Fit force (N) and deformation (mm) as lines in Δcounts (counts) and return the calibration.

    Raises :class:`CalibrationDataError` (a ``ValueError``) naming the column for unequal
    lengths, non-finite values, fewer than 3 points or Δcounts all equal.
    """
    counts = _column_array(delta_counts, COUNTS_COLUMN, None)
    force = _column_array(force_n, FORCE_COLUMN, None)
    deformation = _column_array(deformation_mm, DEFORMATION_COLUMN, None)
    for column, arr in ((FORCE_COLUMN, force), (DEFORMATION_COLUMN, deformation)):
        if arr.size != counts.size:
            raise CalibrationDataError(
                f"has {arr.size} values but {COUNTS_COLUMN} has {counts.size}", column=column
            )
    if counts.size < MIN_ROWS:
        raise CalibrationDataError(
            f"need at least {MIN_ROWS} points, got {counts.size}", column=COUNTS_COLUMN
        )
    if float(np.ptp(counts)) == 0.0:
        raise CalibrationDataError(
            f"all values are equal ({counts[0]:g}); the fit needs varying counts",
            column=COUNTS_COLUMN,
        )
    return DeviceCalibration(
        name=name,
        force_fit=ols_fit(counts, force),
        deformation_fit=ols_fit(counts, deformation),
        date=date,
        source=source,
        force_range_n=(float(np.min(force)), float(np.max(force))),
    )


def _header_index(header: list[str], source: str) -> dict[str, int]:
    """Map each required column to its index in the header (line 1)."""
    names = [h.strip().lower() for h in header]
    index: dict[str, int] = {}
    counts_names = [n for n in (COUNTS_COLUMN, *COUNTS_ALIASES) if n in names]
    if len(counts_names) > 1:
        raise CalibrationDataError(
            f"both {' and '.join(map(repr, counts_names))} present; give only one",
            source=source,
            line=1,
            column=COUNTS_COLUMN,
        )
    if counts_names:
        index[COUNTS_COLUMN] = names.index(counts_names[0])
    for column in (FORCE_COLUMN, DEFORMATION_COLUMN):
        if column in names:
            index[column] = names.index(column)
    missing = [c for c in REQUIRED_COLUMNS if c not in index]
    if missing:
        raise CalibrationDataError(
            f"missing required column(s) {', '.join(missing)} (header has: "
            f"{', '.join(h.strip() for h in header) or 'nothing'})",
            source=source,
            line=1,
            column=missing[0],
        )
    return index


def _parse_cell(text: str, source: str, line: int, column: str) -> float:
    try:
        value = float(text.strip())
    except ValueError:
        raise CalibrationDataError(
            f"{text.strip()!r} is not a number", source=source, line=line, column=column
        ) from None
    if not math.isfinite(value):
        raise CalibrationDataError(
            f"{text.strip()!r} is not finite", source=source, line=line, column=column
        )
    return value


def _read_rows(path: Path) -> tuple[dict[str, list[float]], list[int]]:
    """Parse and validate the CSV; returns the columns and each data row's line number."""
    source = path.name
    columns: dict[str, list[float]] = {c: [] for c in REQUIRED_COLUMNS}
    lines: list[int] = []
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise CalibrationDataError(
            f"byte {exc.start} is not UTF-8 text (save the CSV as UTF-8)", source=source, line=line
        ) from None
    with io.StringIO(text, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise CalibrationDataError("file is empty (no header row)", source=source, line=1)
        index = _header_index(header, source)
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue
            line = reader.line_num
            for column, i in index.items():
                if i >= len(row) or not row[i].strip():
                    raise CalibrationDataError(
                        "value is missing", source=source, line=line, column=column
                    )
                columns[column].append(_parse_cell(row[i], source, line, column))
            lines.append(line)
    return columns, lines


def load_calibration_csv(
    path: str | Path, name: str | None = None, date: str = ""
) -> DeviceCalibration:
    """Read an indentation-test CSV and fit the device calibration.

    Args:
        path: CSV file (see module docstring for the format).
        name: calibration/device name; defaults to the file's stem.
        date: ISO date of the indentation test.

    Returns:
        A :class:`DeviceCalibration` with ``source="indentation test CSV <file name>"``.

    Raises:
        CalibrationDataError: missing columns, non-numeric/non-finite/missing cells (message names
            file, line and column), fewer than 3 data rows, or Δcounts all equal.
        OSError: the file cannot be read.
    """
    path = Path(path)
    source = path.name
    columns, lines = _read_rows(path)
    if len(lines) < MIN_ROWS:
        raise CalibrationDataError(
            f"need at least {MIN_ROWS} data rows, got {len(lines)}",
            source=source,
            line=lines[-1] if lines else 1,
            column=COUNTS_COLUMN,
        )
    counts = columns[COUNTS_COLUMN]
    if min(counts) == max(counts):
        raise CalibrationDataError(
            f"all values are equal ({counts[0]:g}) on lines {lines[0]}–{lines[-1]}; the fit "
            "needs varying counts",
            source=source,
            line=lines[0],
            column=COUNTS_COLUMN,
        )
    return fit_calibration(
        counts,
        columns[FORCE_COLUMN],
        columns[DEFORMATION_COLUMN],
        name=path.stem if name is None else name,
        date=date,
        source=f"indentation test CSV {source}",
    )
