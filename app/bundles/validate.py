"""Validation and parsing primitives of the ``driftguard-run/1`` recording-bundle format.

Pure functions, no I/O: CSV text in, checked ``float64`` tables out; ``run.json`` objects in,
checked values out. Every failure raises :class:`BundleError` naming the file, the 1-based line
(the header is line 1) and the column where applicable, e.g.
``robot.csv line 17, column actual_qd_0: 'abc' is not a number``. The first error in file order
(row-major: line, then column) is reported; nothing partial is returned.

Bounds (chosen to be physically plausible for a UR10 with an FDC2214 surrogate; all inclusive
unless noted):

==========================  ===================================================================
robot ``actual_q_i``        ``|q| ≤ 2π·1.01`` rad (UR joints span ±2π; 1 % slack)
robot ``actual_qd_i``       ``|qd| ≤ 3.5`` rad/s (above the UR10's 120–180 °/s joint limits)
robot ``actual_current_i``  ``|I| ≤ 20`` A
sensor ``raw``              integer, ``0 ≤ raw < 2**28`` (FDC2214 28-bit result)
controller currents         ``|I| ≤ 50`` A (measured current includes the injected drift)
controller speeds           ``|v| ≤ 1000`` °/s; ``v_pred_deg_s`` may be NaN ("no prediction",
                            e.g. with compensation off) but not ±inf
timestamps (every CSV)      finite, strictly increasing (s, robot clock); no sign constraint
other columns               finite
``speed_deg_s``             ``0 < v ≤ 180`` °/s
``drift_ma_s``              ``0 ≤ d ≤ 1000`` mA/s (the paper tests 0–90 mA/s)
``stop_current_a``          ``0 < I ≤ 20`` A
``median_window``           integer, ``1 ≤ n ≤ 100000`` samples
``cycle_s``                 ``0 < T ≤ 1`` s
``pose_deg``                6 numbers, ``|θ| ≤ 360·1.01`` °
``stop_time_s``             ``null`` or a finite number (s, robot clock)
``sensor.rate_hz``          ``0 < f ≤ 100000`` Hz
``sensor.*_fit``            2 finite numbers ``[slope, intercept]``
==========================  ===================================================================
"""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The format identifier stored in ``run.json["format"]``.
FORMAT = "driftguard-run/1"
#: Default largest accepted size of any one file of a bundle, in bytes (512 MiB).
DEFAULT_MAX_BYTES = 512 * 1024 * 1024
#: Minimum number of data rows in every CSV.
MIN_ROWS = 2
#: Joints of a bundle that does not state ``n_joints`` (a UR: the format's first arm).
N_JOINTS = 6
#: Most joints a bundle may state (``run.json["n_joints"]``).
MAX_JOINTS = 16
#: Exclusive upper bound of FDC2214 raw counts (28-bit).
RAW_LIMIT = 2**28

Q_MAX_RAD = 2.0 * math.pi * 1.01
QD_MAX_RAD_S = 3.5
CURRENT_MAX_A = 20.0
CONTROLLER_CURRENT_MAX_A = 50.0
CONTROLLER_SPEED_MAX_DEG_S = 1000.0
POSE_MAX_DEG = 360.0 * 1.01
SPEED_MAX_DEG_S = 180.0
DRIFT_MAX_MA_S = 1000.0
MEDIAN_WINDOW_MAX = 100_000
RATE_MAX_HZ = 100_000.0

STOP_SIGNALS = ("measured", "filtered")

ROBOT_FILE = "robot.csv"
SENSOR_FILE = "sensor.csv"
CONTROLLER_FILE = "controller.csv"
META_FILE = "run.json"

TIMESTAMP = "timestamp"


def q_columns(n_joints: int = N_JOINTS) -> tuple[str, ...]:
    """``robot.csv``'s joint position columns (rad) of an ``n_joints`` arm."""
    return tuple(f"actual_q_{i}" for i in range(n_joints))


def qd_columns(n_joints: int = N_JOINTS) -> tuple[str, ...]:
    """``robot.csv``'s joint velocity columns (rad/s)."""
    return tuple(f"actual_qd_{i}" for i in range(n_joints))


def current_columns(n_joints: int = N_JOINTS) -> tuple[str, ...]:
    """``robot.csv``'s joint current columns (A, the robot's own reading)."""
    return tuple(f"actual_current_{i}" for i in range(n_joints))


def robot_required(n_joints: int = N_JOINTS) -> tuple[str, ...]:
    """Every column ``robot.csv`` must have for an ``n_joints`` arm."""
    return (TIMESTAMP, *q_columns(n_joints), *qd_columns(n_joints), *current_columns(n_joints))


Q_COLUMNS = q_columns()
QD_COLUMNS = qd_columns()
CURRENT_COLUMNS = current_columns()
ROBOT_REQUIRED = robot_required()
_JOINT_COLUMN = re.compile(r"actual_(q|qd|current)_(\d{1,2})")
SENSOR_REQUIRED = (TIMESTAMP, "raw")
CONTROLLER_REQUIRED = (
    TIMESTAMP,
    "current_meas_a",
    "current_filtered_a",
    "v_pred_deg_s",
    "v_cmd_deg_s",
)

_NUM = r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)"
_NUM_RE = re.compile(_NUM, re.IGNORECASE)
_BLOCK_LINES = 65_536


class BundleError(ValueError):
    """A bundle failed validation.

    Attributes: ``file`` (the file as shown, e.g. ``"robot.csv"`` or ``"run2/robot.csv"``),
    ``line`` (1-based, header = 1; ``None`` when not line-specific), ``column`` (CSV column name
    or ``run.json`` key path such as ``"sensor.rate_hz"``; ``None`` when not applicable),
    ``detail`` (what is wrong).
    """

    def __init__(
        self,
        detail: str,
        *,
        file: str | None = None,
        line: int | None = None,
        column: str | None = None,
        where: str | None = None,
    ) -> None:
        self.detail = detail
        self.file = file
        self.line = line
        self.column = column
        self.where = where
        super().__init__(self._compose())

    def _compose(self) -> str:
        head = self.file or ""
        if self.line is not None:
            head += f" line {self.line}"
        if self.column is not None:
            if self.file == META_FILE or (self.file or "").endswith("/" + META_FILE):
                head += f"{',' if head else ''} key {self.column}"
            else:
                head += f"{',' if self.line is not None else ''} column {self.column}"
        msg = f"{head}: {self.detail}" if head else self.detail
        if self.where:
            msg += f" (in {self.where})"
        return msg

    def located(self, *, file: str | None = None, where: str | None = None) -> BundleError:
        """A copy with the file name and/or location replaced (used when reading a case)."""
        return BundleError(
            self.detail,
            file=file if file is not None else self.file,
            line=self.line,
            column=self.column,
            where=where if where is not None else self.where,
        )


# --------------------------------------------------------------------------------------------
# Column rules
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ColumnRule:
    """Plausibility rule of one CSV column: ``lo ≤ v ≤ hi`` (``v < hi`` if not ``hi_inclusive``).

    ``integer``: values must be whole numbers. ``allow_nan``: NaN cells are accepted (±inf never).
    ``unit``: shown in messages.
    """

    lo: float = -math.inf
    hi: float = math.inf
    hi_inclusive: bool = True
    integer: bool = False
    allow_nan: bool = False
    unit: str = ""

    def describe(self) -> str:
        """The allowed range as text, e.g. ``'-3.5 ≤ value ≤ 3.5 rad/s'``."""
        upper = "≤" if self.hi_inclusive else "<"
        unit = f" {self.unit}" if self.unit else ""
        if math.isinf(self.lo):
            return f"value {upper} {self.hi:g}{unit}"
        if math.isinf(self.hi):
            return f"value ≥ {self.lo:g}{unit}"
        return f"{self.lo:g} ≤ value {upper} {self.hi:g}{unit}"


_FINITE = ColumnRule()


def robot_rule(name: str) -> ColumnRule:
    """Rule of a ``robot.csv`` column (any joint's; unknown RTDE columns: finite only)."""
    m = _JOINT_COLUMN.fullmatch(name)
    if m is None or int(m.group(2)) >= MAX_JOINTS:
        return _FINITE
    kind = m.group(1)
    if kind == "q":
        return ColumnRule(-Q_MAX_RAD, Q_MAX_RAD, unit="rad")
    if kind == "qd":
        return ColumnRule(-QD_MAX_RAD_S, QD_MAX_RAD_S, unit="rad/s")
    return ColumnRule(-CURRENT_MAX_A, CURRENT_MAX_A, unit="A")


def sensor_rule(name: str) -> ColumnRule:
    """Rule of a ``sensor.csv`` column."""
    if name == "raw":
        return ColumnRule(0.0, float(RAW_LIMIT), hi_inclusive=False, integer=True, unit="counts")
    return _FINITE


def controller_rule(name: str) -> ColumnRule:
    """Rule of a ``controller.csv`` column."""
    if name in ("current_meas_a", "current_filtered_a"):
        lim = CONTROLLER_CURRENT_MAX_A
        return ColumnRule(-lim, lim, unit="A")
    if name == "v_cmd_deg_s":
        lim = CONTROLLER_SPEED_MAX_DEG_S
        return ColumnRule(-lim, lim, unit="°/s")
    if name == "v_pred_deg_s":
        lim = CONTROLLER_SPEED_MAX_DEG_S
        return ColumnRule(-lim, lim, allow_nan=True, unit="°/s")
    return _FINITE


# --------------------------------------------------------------------------------------------
# CSV tables
# --------------------------------------------------------------------------------------------


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return [c.strip() for c in line.split(delimiter)]


def _line_pattern(m: int, delimiter: str | None) -> re.Pattern[str]:
    if delimiter is None:
        body = _NUM + r"(?:[ \t]+" + _NUM + r"){" + str(m - 1) + "}"
    else:
        d = re.escape(delimiter)
        body = _NUM + r"(?:[ \t]*" + d + r"[ \t]*" + _NUM + r"){" + str(m - 1) + "}"
    return re.compile(r"[ \t]*" + body + r"[ \t]*", re.IGNORECASE)


def _load(text: str, delimiter: str | None, m: int) -> np.ndarray:
    if not text:
        return np.empty((0, m), dtype=np.float64)
    return np.loadtxt(
        io.StringIO(text),
        delimiter=delimiter,
        dtype=np.float64,
        comments=None,
        ndmin=2,
        encoding=None,
    )


def _first_true(mask: np.ndarray) -> int | None:
    if mask.size == 0:
        return None
    i = int(np.argmax(mask))
    return i if mask[i] else None


def check_columns(
    data: np.ndarray,
    columns: Sequence[str],
    rule_of: Callable[[str], ColumnRule],
    *,
    last_row_cols: int | None = None,
) -> tuple[int, int, str] | None:
    """First semantic error of a table, in row-major order, or ``None``.

    ``data`` is (rows × columns) float64. Checks: finite (NaN only where the rule allows),
    whole numbers, range, and a strictly increasing ``timestamp`` column. ``last_row_cols``
    limits the checks of the last row to its first columns (a partially parsed row).
    Returns ``(row, column_index, detail_template)``; the template has a ``{cell}`` slot for the
    cell's text as written in the file.
    """
    n = data.shape[0]
    best: tuple[int, int, str] | None = None
    for j, name in enumerate(columns):
        col = data[:, j]
        rule = rule_of(name)
        finite = np.isfinite(col)
        ok_missing = np.isnan(col) if rule.allow_nan else np.zeros(n, dtype=bool)
        checks: list[tuple[np.ndarray, str]] = [(~finite & ~ok_missing, "{cell} is not finite")]
        with np.errstate(invalid="ignore"):
            if rule.integer:
                checks.append((finite & (col != np.floor(col)), "{cell} is not an integer"))
            upper = col > rule.hi if rule.hi_inclusive else col >= rule.hi
            checks.append(
                (finite & ((col < rule.lo) | upper), "{cell} is out of range: " + rule.describe())
            )
            if name == TIMESTAMP and n > 1:
                dec = np.zeros(n, dtype=bool)
                dec[1:] = col[1:] <= col[:-1]
                checks.append(
                    (
                        dec,
                        "{cell} is not greater than the previous timestamp {prev}; "
                        "timestamps must be strictly increasing",
                    )
                )
        limit = n
        if last_row_cols is not None and j >= last_row_cols:
            limit = n - 1
        col_best: tuple[int, str] | None = None
        for mask, detail in checks:  # checks in priority order: a cell's first failure wins
            r = _first_true(mask[:limit])
            if r is not None and (col_best is None or r < col_best[0]):
                col_best = (r, detail)
        if col_best is not None and (best is None or (col_best[0], j) < best[:2]):
            best = (col_best[0], j, col_best[1])
    return best


@dataclass(frozen=True)
class Table:
    """A parsed CSV: column names in file order and a (rows × columns) float64 array."""

    columns: tuple[str, ...]
    data: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """One column as a contiguous float64 array."""
        return np.ascontiguousarray(self.data[:, self.columns.index(name)])


def parse_table(
    raw: bytes,
    *,
    file: str,
    delimiter: str | None,
    required: Sequence[str],
    rule_of: Callable[[str], ColumnRule],
    where: str | None = None,
) -> Table:
    """Parse and validate one CSV file of a bundle.

    ``delimiter`` ``None`` means runs of spaces/tabs (RTDE ``record.py`` style), else a single
    character such as ``","``. ``raw`` is the file's bytes (UTF-8, optional BOM; LF, CRLF or CR
    line ends; trailing blank lines allowed, blank lines inside the data are not).
    """

    def fail(detail: str, line: int | None = None, column: str | None = None) -> BundleError:
        return BundleError(detail, file=file, line=line, column=column, where=where)

    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise fail("is not valid UTF-8 text", line) from None
    if "\r" in text:
        text = text.replace("\r\r\n", "\n").replace("\r\n", "\n").replace("\r", "\n")
    cut = text.find("\n")
    header_line, body = (text, "") if cut < 0 else (text[:cut], text[cut + 1 :])
    if not header_line.strip():
        raise fail("the header line (column names) is empty", 1)
    columns = tuple(_split(header_line, delimiter))
    for name in columns:
        if not name:
            raise fail(f"empty column name in header {header_line.strip()!r}", 1)
    seen: set[str] = set()
    for name in columns:
        if name in seen:
            raise fail("duplicate column name", 1, name)
        seen.add(name)
    for name in required:
        if name not in seen:
            hint = "space-delimited" if delimiter is None else f"{delimiter!r}-delimited"
            raise fail(
                f"missing required column (header: {header_line.strip()!r}; {file.split('/')[-1]} "
                f"is {hint})",
                1,
                name,
            )
    m = len(columns)
    body = body.rstrip()
    n_lines = body.count("\n") + 1 if body else 0

    data: np.ndarray | None
    try:
        data = _load(body, delimiter, m)
    except ValueError:
        data = None
    if data is not None and data.shape != (n_lines, m):
        data = None

    lines: list[str] | None = None

    def cell_text(row: int, col: int) -> str:
        nonlocal lines
        if lines is None:
            lines = body.split("\n")
        return _split(lines[row], delimiter)[col]

    def semantic(found: tuple[int, int, str]) -> BundleError:
        r, j, detail = found
        prev = repr(cell_text(r - 1, j)) if r > 0 else ""
        return fail(detail.format(cell=repr(cell_text(r, j)), prev=prev), r + 2, columns[j])

    if data is None:
        # Error path: locate the first line that is not `m` numbers, then diagnose it.
        # Blocks are parsed with loadtxt; only the first failing block is scanned line by line.
        lines = body.split("\n")
        pattern = _line_pattern(m, delimiter)
        good: list[np.ndarray] = []
        k: int | None = None
        for a in range(0, len(lines), _BLOCK_LINES):
            block = lines[a : a + _BLOCK_LINES]
            try:
                arr = _load("\n".join(block), delimiter, m)
            except ValueError:
                arr = None
            if arr is not None and arr.shape == (len(block), m):
                good.append(arr)
                continue
            k = next((a + i for i, ln in enumerate(block) if not pattern.fullmatch(ln)), None)
            if k is None:  # pragma: no cover - loadtxt and the pattern disagree
                raise fail("could not be parsed as numbers")
            good.append(_load("\n".join(lines[a:k]), delimiter, m))
            break
        if k is None:  # pragma: no cover - the whole text failed but every block parsed
            raise fail("could not be parsed as numbers")
        bad = lines[k]
        cells = _split(bad, delimiter)
        syntax: tuple[int, str, str | None]  # (column index, detail, column name)
        if not bad.strip():
            syntax = (0, "blank line inside the data", None)
        elif len(cells) != m:
            syntax = (0, f"{len(cells)} values, but the header has {m} columns", None)
        else:
            j = next(i for i, c in enumerate(cells) if not _NUM_RE.fullmatch(c))
            syntax = (j, f"{cells[j]!r} is not a number", columns[j])
        before = np.vstack(good) if good else np.empty((0, m))
        partial = np.full((1, m), np.nan)
        ncols = syntax[0] if syntax[2] is not None else 0
        for i in range(ncols):
            partial[0, i] = float(cells[i])
        found = check_columns(np.vstack([before, partial]), columns, rule_of, last_row_cols=ncols)
        if found is not None and (found[0] < k or (found[0] == k and found[1] < ncols)):
            raise semantic(found)
        raise fail(syntax[1], k + 2, syntax[2])

    found = check_columns(data, columns, rule_of)
    if found is not None:
        raise semantic(found)
    if n_lines < MIN_ROWS:
        raise fail(f"{n_lines} data row(s); at least {MIN_ROWS} are required")
    return Table(columns, data)


# --------------------------------------------------------------------------------------------
# run.json
# --------------------------------------------------------------------------------------------


#: Deepest nesting of objects and arrays accepted in run.json (the format needs 3).
MAX_JSON_DEPTH = 16
#: Longest integer literal accepted in run.json (digits): 64-bit values need at most 19.
MAX_JSON_INT_DIGITS = 19


def _json_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_JSON_INT_DIGITS:
        raise ValueError(
            f"integer {text[:12]}… has {len(text.lstrip('-'))} digits; numbers in run.json must "
            f"fit in {MAX_JSON_INT_DIGITS} digits"
        )
    return int(text)


def _json_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:24]} is out of range (numbers must be finite)")
    return value


def _json_depth(obj: object) -> int:
    """Nesting depth of decoded JSON (iterative: no recursion limit)."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, depth)
            values = item.values() if isinstance(item, dict) else item
            stack.extend((v, depth + 1) for v in values if isinstance(v, dict | list))
    return deepest


def parse_json_object(raw: bytes, *, file: str = META_FILE, where: str | None = None) -> dict:
    """Decode ``run.json`` bytes into a dict (duplicate keys: the last wins, as in ``json``).

    Refused with :class:`BundleError`: text that is not UTF-8, invalid JSON, NaN/Infinity,
    numbers out of range (an integer of more than 19 digits, a float that overflows), nesting
    deeper than :data:`MAX_JSON_DEPTH`."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise BundleError("is not valid UTF-8 text", file=file, line=line, where=where) from None
    try:
        obj = json.loads(
            text, parse_constant=_reject_constant, parse_int=_json_int, parse_float=_json_float
        )
    except RecursionError:
        raise BundleError(
            f"nesting is deeper than the parser allows (at most {MAX_JSON_DEPTH} levels)",
            file=file,
            where=where,
        ) from None
    except json.JSONDecodeError as exc:
        raise BundleError(
            f"invalid JSON at column {exc.colno}: {exc.msg}",
            file=file,
            line=exc.lineno,
            where=where,
        ) from None
    except ValueError as exc:
        raise BundleError(str(exc), file=file, where=where) from None
    if not isinstance(obj, dict):
        raise BundleError("must contain a JSON object", file=file, where=where)
    if _json_depth(obj) > MAX_JSON_DEPTH:
        raise BundleError(f"nesting is deeper than {MAX_JSON_DEPTH} levels", file=file, where=where)
    return obj


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed in run.json (numbers must be finite)")


class MetaChecker:
    """Typed accessors of ``run.json`` values that raise :class:`BundleError` naming the key."""

    def __init__(self, *, file: str = META_FILE, where: str | None = None) -> None:
        self.file = file
        self.where = where

    def fail(self, key: str, detail: str) -> BundleError:
        """The error for ``key`` (a dotted path)."""
        return BundleError(detail, file=self.file, column=key, where=self.where)

    def require(self, obj: Mapping[str, Any], name: str, key: str) -> Any:
        """``obj[name]``, or an error when missing."""
        if name not in obj:
            raise self.fail(key, "required key is missing")
        return obj[name]

    def number(
        self,
        value: Any,
        key: str,
        *,
        lo: float = -math.inf,
        hi: float = math.inf,
        lo_open: bool = False,
        hi_open: bool = False,
        unit: str = "",
    ) -> float:
        """A finite JSON number (not a boolean) within the bounds, as float."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"{value!r} is not a number")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(key, f"{value!r} is not finite")
        below = v <= lo if lo_open else v < lo
        above = v >= hi if hi_open else v > hi
        if below or above:
            lo_s = "" if math.isinf(lo) else f"{lo:g} {'<' if lo_open else '≤'} "
            hi_s = "" if math.isinf(hi) else f" {'<' if hi_open else '≤'} {hi:g}"
            u = f" {unit}" if unit else ""
            raise self.fail(key, f"{value!r} is out of range: {lo_s}value{hi_s}{u}")
        return v

    def integer(self, value: Any, key: str, *, lo: int, hi: int) -> int:
        """A JSON integer (not a boolean) with ``lo ≤ value ≤ hi``."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"{value!r} is not an integer")
        if not lo <= value <= hi:
            raise self.fail(key, f"{value!r} is out of range: {lo} ≤ value ≤ {hi}")
        return int(value)

    def boolean(self, value: Any, key: str) -> bool:
        """A JSON boolean."""
        if not isinstance(value, bool):
            raise self.fail(key, f"{value!r} is not a boolean (true/false)")
        return value

    def string(self, value: Any, key: str) -> str:
        """A JSON string."""
        if not isinstance(value, str):
            raise self.fail(key, f"{value!r} is not a string")
        return value

    def choice(self, value: Any, key: str, options: Sequence[str]) -> str:
        """A string among ``options``."""
        if not isinstance(value, str) or value not in options:
            allowed = ", ".join(repr(o) for o in options)
            raise self.fail(key, f"{value!r} must be one of {allowed}")
        return value

    def numbers(self, value: Any, key: str, count: int, **bounds: Any) -> tuple[float, ...]:
        """A JSON array of exactly ``count`` finite numbers."""
        if not isinstance(value, list) or len(value) != count:
            raise self.fail(key, f"{value!r} must be a list of {count} numbers")
        return tuple(self.number(v, f"{key}[{i}]", **bounds) for i, v in enumerate(value))

    def mapping(self, value: Any, key: str) -> dict:
        """A JSON object."""
        if not isinstance(value, dict):
            raise self.fail(key, f"{value!r} is not an object")
        return value
