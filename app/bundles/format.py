"""Recording bundles, format ``driftguard-run/1``: import, export, construction.

A *run* is a folder (or a zip of one) holding:

``run.json``
    ``{"format": "driftguard-run/1", "speed_deg_s", "drift_ma_s", "compensation",
    "stop_current_a", "stop_signal" ("measured" | "filtered"), "median_window", "cycle_s",
    "pose_deg" (J joint angles at start, °), "n_joints" (J, 1–16; optional, default 6: a UR),
    "stop_time_s" (controller stop command, robot clock, s; null if none), "sensor":
    {"rate_hz", "force_fit": [slope, intercept], "deformation_fit": [slope, intercept]},
    "body_region", "source", "notes"}``. The fits map Δcounts = raw − raw at the run's first
    sensor sample to force (N) and deformation (mm). Unknown keys, top level and inside
    ``sensor``, are kept on round trip. ``n_joints``, ``stop_time_s``, ``body_region``,
    ``source`` and ``notes`` may be absent on read (6 / null / ``""``); the writer writes every
    key but ``n_joints``, which it writes only for an arm of other than 6 joints (a UR's files
    are as they always were). Joint 0 is the collision axis the analyses read.
``robot.csv``
    UR RTDE ``record.py`` layout: space-delimited, a header of field names, at least
    ``timestamp actual_q_0..J-1 actual_qd_0..J-1 actual_current_0..J-1`` (``0..5`` for a UR);
    other RTDE columns are kept, in file order. SI units (s, rad, rad/s, A); the robot's own
    currents (no drift).
``sensor.csv``
    ``timestamp,raw``: raw FDC2214 counts (integers, ``0 ≤ raw < 2**28``), robot clock (s).
    Extra columns are kept (``RunBundle.sensor_extra``) and written after ``raw``.
``controller.csv`` (optional)
    ``timestamp,current_meas_a,current_filtered_a,v_pred_deg_s,v_cmd_deg_s`` (s, A, A, °/s,
    °/s); extra columns kept in order.

A *case* is a folder (or zip) of run folders; a single run read as a case is a case of one.

Writing is deterministic and bit-exact on round trip: floats are written in Python's shortest
round-trip form (``repr``); a float column whose values are all whole numbers (|v| < 2**53, no
−0.0) is written as integers; ``raw`` always as integers. Files use ``\\n`` line ends and end
with a newline; ``run.json`` is UTF-8 JSON with a one-space indent, keys in the order above
followed by unknown keys in their original order. Zips hold the files inside one folder named
after the run (entries in a fixed order, dated 1980-01-01, mode 0644, deflate level 6).

Bounds and error messages: see :mod:`app.bundles.validate`.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .validate import (
    CONTROLLER_FILE,
    CONTROLLER_REQUIRED,
    CURRENT_MAX_A,
    DEFAULT_MAX_BYTES,
    DRIFT_MAX_MA_S,
    FORMAT,
    MAX_JOINTS,
    MEDIAN_WINDOW_MAX,
    META_FILE,
    N_JOINTS,
    POSE_MAX_DEG,
    RATE_MAX_HZ,
    ROBOT_FILE,
    SENSOR_FILE,
    SENSOR_REQUIRED,
    SPEED_MAX_DEG_S,
    STOP_SIGNALS,
    TIMESTAMP,
    BundleError,
    MetaChecker,
    check_columns,
    controller_rule,
    current_columns,
    parse_json_object,
    parse_table,
    q_columns,
    qd_columns,
    robot_required,
    robot_rule,
    sensor_rule,
)

__all__ = [
    "DEFAULT_MAX_BYTES",
    "FORMAT",
    "BundleError",
    "RunBundle",
    "RunMeta",
    "bundle_from_arrays",
    "meta_from_dict",
    "meta_to_dict",
    "read_bundle",
    "read_case",
    "validate_bundle",
    "write_bundle",
    "write_case",
]

_META_KEYS = (
    "format",
    "speed_deg_s",
    "drift_ma_s",
    "compensation",
    "stop_current_a",
    "stop_signal",
    "median_window",
    "cycle_s",
    "pose_deg",
    "n_joints",
    "stop_time_s",
    "sensor",
    "body_region",
    "source",
    "notes",
)
_SENSOR_KEYS = ("rate_hz", "force_fit", "deformation_fit")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_ZIP_LEVEL = 6
_CHUNK_ROWS = 65_536
_NAME_RE = re.compile(r"[^/\\\x00]+")


# --------------------------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------------------------


@dataclass(kw_only=True)
class RunMeta:
    """The contents of ``run.json``, typed. Field names are the JSON keys.

    ``rate_hz`` (Hz), ``force_fit`` ([N/count, N]) and ``deformation_fit`` ([mm/count, mm]) are
    the ``sensor`` object's keys. ``n_joints``: the arm's joint count (``robot.csv`` has
    ``actual_q_i``, ``actual_qd_i``, ``actual_current_i`` for i < n_joints and ``pose_deg``
    n_joints angles; optional in ``run.json``, default 6 — a UR — and written only when it is
    not 6, so a 6-joint bundle's files are as before). ``extra``: unknown top-level keys;
    ``sensor_extra``: unknown keys inside ``sensor``; both kept, in order, on round trip.
    """

    speed_deg_s: float
    drift_ma_s: float
    compensation: bool
    stop_current_a: float
    stop_signal: str
    median_window: int
    cycle_s: float
    pose_deg: tuple[float, ...]
    rate_hz: float
    force_fit: tuple[float, float]
    deformation_fit: tuple[float, float]
    stop_time_s: float | None = None
    n_joints: int = N_JOINTS
    body_region: str = ""
    source: str = ""
    notes: str = ""
    format: str = FORMAT
    extra: dict[str, Any] = field(default_factory=dict)
    sensor_extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class RunBundle:
    """One run: metadata and streams, SI, timestamps on the robot clock (s).

    ``robot``: ``robot.csv`` column name → float64 array (rad, rad/s, A, s …), in
    ``robot_columns`` order (filled from ``robot``'s key order when left empty).
    ``sensor_t_s`` (s) and ``sensor_raw`` (int64 FDC2214 counts); ``sensor_extra``: further
    ``sensor.csv`` columns. ``controller``: ``controller.csv`` column → float64 array, or None.
    ``name``: the run folder's name (zip: the inner folder's, or the zip's stem).
    """

    meta: RunMeta
    robot: dict[str, np.ndarray]
    sensor_t_s: np.ndarray
    sensor_raw: np.ndarray
    controller: dict[str, np.ndarray] | None = None
    name: str = ""
    robot_columns: list[str] = field(default_factory=list)
    sensor_extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.robot_columns:
            self.robot_columns = list(self.robot)
        if sorted(self.robot_columns) != sorted(self.robot):
            raise ValueError("robot_columns must list exactly the keys of robot")

    @property
    def t_s(self) -> np.ndarray:
        """Robot timestamps (s, robot clock)."""
        return self.robot[TIMESTAMP]

    def q_rad(self, joint: int = 0) -> np.ndarray:
        """Actual position of ``joint`` (0 … ``meta.n_joints`` − 1), rad."""
        return self.robot[f"actual_q_{_joint(joint, self.meta.n_joints)}"]

    def qd_rad_s(self, joint: int = 0) -> np.ndarray:
        """Actual velocity of ``joint``, rad/s."""
        return self.robot[f"actual_qd_{_joint(joint, self.meta.n_joints)}"]

    def current_a(self, joint: int = 0) -> np.ndarray:
        """The robot's own current reading of ``joint``, A (no injected drift)."""
        return self.robot[f"actual_current_{_joint(joint, self.meta.n_joints)}"]

    def delta_counts(self) -> np.ndarray:
        """Δcounts = raw − raw at the first sensor sample, float64 (counts)."""
        return (self.sensor_raw - self.sensor_raw[0]).astype(np.float64)

    def force_n(self) -> np.ndarray:
        """Sensor force (N) from Δcounts via ``meta.force_fit``."""
        slope, intercept = self.meta.force_fit
        return slope * self.delta_counts() + intercept

    def deformation_mm(self) -> np.ndarray:
        """Sensor deformation (mm) from Δcounts via ``meta.deformation_fit``."""
        slope, intercept = self.meta.deformation_fit
        return slope * self.delta_counts() + intercept


def _joint(joint: int, n_joints: int) -> int:
    if not 0 <= joint < n_joints:
        raise IndexError(f"joint must be 0..{n_joints - 1}, got {joint}")
    return joint


# --------------------------------------------------------------------------------------------
# run.json ↔ RunMeta
# --------------------------------------------------------------------------------------------


def meta_from_dict(
    obj: Mapping[str, Any], *, file: str = META_FILE, where: str | None = None
) -> RunMeta:
    """Validate a decoded ``run.json`` object and build a :class:`RunMeta`.

    Raises :class:`BundleError` naming the key (e.g. ``run.json, key sensor.rate_hz: …``).
    """
    c = MetaChecker(file=file, where=where)
    fmt = c.require(obj, "format", "format")
    if fmt != FORMAT:
        raise c.fail("format", f"{fmt!r} is not {FORMAT!r}")
    sensor = c.mapping(c.require(obj, "sensor", "sensor"), "sensor")
    stop_time = obj.get("stop_time_s")
    stated = obj.get("n_joints")  # absent or null: a UR's 6
    n_joints = N_JOINTS if stated is None else c.integer(stated, "n_joints", lo=1, hi=MAX_JOINTS)
    meta = RunMeta(
        format=FORMAT,
        speed_deg_s=c.number(
            c.require(obj, "speed_deg_s", "speed_deg_s"),
            "speed_deg_s",
            lo=0.0,
            lo_open=True,
            hi=SPEED_MAX_DEG_S,
            unit="°/s",
        ),
        drift_ma_s=c.number(
            c.require(obj, "drift_ma_s", "drift_ma_s"),
            "drift_ma_s",
            lo=0.0,
            hi=DRIFT_MAX_MA_S,
            unit="mA/s",
        ),
        compensation=c.boolean(c.require(obj, "compensation", "compensation"), "compensation"),
        stop_current_a=c.number(
            c.require(obj, "stop_current_a", "stop_current_a"),
            "stop_current_a",
            lo=0.0,
            lo_open=True,
            hi=CURRENT_MAX_A,
            unit="A",
        ),
        stop_signal=c.choice(
            c.require(obj, "stop_signal", "stop_signal"), "stop_signal", STOP_SIGNALS
        ),
        median_window=c.integer(
            c.require(obj, "median_window", "median_window"),
            "median_window",
            lo=1,
            hi=MEDIAN_WINDOW_MAX,
        ),
        cycle_s=c.number(
            c.require(obj, "cycle_s", "cycle_s"), "cycle_s", lo=0.0, lo_open=True, hi=1.0, unit="s"
        ),
        pose_deg=c.numbers(
            c.require(obj, "pose_deg", "pose_deg"),
            "pose_deg",
            n_joints,
            lo=-POSE_MAX_DEG,
            hi=POSE_MAX_DEG,
            unit="°",
        ),
        stop_time_s=None if stop_time is None else c.number(stop_time, "stop_time_s", unit="s"),
        n_joints=n_joints,
        rate_hz=c.number(
            c.require(sensor, "rate_hz", "sensor.rate_hz"),
            "sensor.rate_hz",
            lo=0.0,
            lo_open=True,
            hi=RATE_MAX_HZ,
            unit="Hz",
        ),
        force_fit=c.numbers(  # type: ignore[arg-type]
            c.require(sensor, "force_fit", "sensor.force_fit"), "sensor.force_fit", 2
        ),
        deformation_fit=c.numbers(  # type: ignore[arg-type]
            c.require(sensor, "deformation_fit", "sensor.deformation_fit"),
            "sensor.deformation_fit",
            2,
        ),
        body_region=c.string(obj.get("body_region", ""), "body_region"),
        source=c.string(obj.get("source", ""), "source"),
        notes=c.string(obj.get("notes", ""), "notes"),
        extra={k: v for k, v in obj.items() if k not in _META_KEYS},
        sensor_extra={k: v for k, v in sensor.items() if k not in _SENSOR_KEYS},
    )
    return meta


def meta_to_dict(meta: RunMeta) -> dict[str, Any]:
    """The ``run.json`` object of ``meta``: known keys in format order, then unknown keys."""
    sensor: dict[str, Any] = {
        "rate_hz": meta.rate_hz,
        "force_fit": list(meta.force_fit),
        "deformation_fit": list(meta.deformation_fit),
    }
    sensor.update((k, v) for k, v in meta.sensor_extra.items() if k not in _SENSOR_KEYS)
    out: dict[str, Any] = {
        "format": meta.format,
        "speed_deg_s": meta.speed_deg_s,
        "drift_ma_s": meta.drift_ma_s,
        "compensation": meta.compensation,
        "stop_current_a": meta.stop_current_a,
        "stop_signal": meta.stop_signal,
        "median_window": meta.median_window,
        "cycle_s": meta.cycle_s,
        "pose_deg": list(meta.pose_deg),
        **({} if meta.n_joints == N_JOINTS else {"n_joints": meta.n_joints}),
        "stop_time_s": meta.stop_time_s,
        "sensor": sensor,
        "body_region": meta.body_region,
        "source": meta.source,
        "notes": meta.notes,
    }
    out.update((k, v) for k, v in meta.extra.items() if k not in _META_KEYS)
    return out


def _meta_bytes(meta: RunMeta) -> bytes:
    obj = _plain(meta_to_dict(meta))
    return (json.dumps(obj, indent=1, ensure_ascii=False, allow_nan=False) + "\n").encode()


def _plain(value: Any) -> Any:
    """Convert numpy scalars/arrays and tuples to JSON-native values (floats stay exact)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, float) and not isinstance(value, bool):
        return float(value)
    return value


# --------------------------------------------------------------------------------------------
# Sources: a folder or a zip, seen as relative POSIX paths
# --------------------------------------------------------------------------------------------


#: A zip entry that inflates more than this many times (and past 1 MiB) is refused as a zip
#: bomb: recordings' CSV text compresses 3–10×.
MAX_COMPRESSION_RATIO = 200


class _Source:
    """Read-only view of a folder or zip archive as relative POSIX paths.

    A zip is checked before anything is inflated: an entry whose name leaves the archive
    (``..``, an absolute or drive path) or that is a symbolic link, an entry that inflates more
    than :data:`MAX_COMPRESSION_RATIO` times, or entries whose sizes add up to more than
    ``max_total_bytes`` are refused. ``display``: the name messages use for the archive
    (an upload's own file name rather than a server's temporary path)."""

    def __init__(
        self,
        path: Path,
        max_bytes: int,
        *,
        max_total_bytes: int | None = None,
        display: str | None = None,
    ) -> None:
        self.path = path
        self.display = display or str(path)
        self.max_bytes = max_bytes
        self.zip: zipfile.ZipFile | None = None
        self._infos: dict[str, zipfile.ZipInfo] = {}
        if path.is_dir():
            self.stem = path.resolve().name
        elif path.is_file():
            try:
                self.zip = zipfile.ZipFile(path)
            except (zipfile.BadZipFile, OSError) as exc:
                raise BundleError(
                    f"not a run folder or a readable zip archive ({exc})", file=self.display
                ) from None
            total = 0
            for info in self.zip.infolist():
                name = info.filename.replace("\\", "/")
                while name.startswith("./"):
                    name = name[2:]
                if info.is_dir() or name.startswith("__MACOSX/"):
                    continue
                self._check_entry(info, name)
                total += info.file_size
                if max_total_bytes is not None and total > max_total_bytes:
                    raise BundleError(
                        f"its files inflate to more than {max_total_bytes} bytes in all",
                        file=self.display,
                    )
                self._infos[name] = info
            self.stem = path.stem
        else:
            raise BundleError("no such folder or zip file", file=self.display)

    def _check_entry(self, info: zipfile.ZipInfo, name: str) -> None:
        parts = PurePosixPath(name).parts
        if name.startswith("/") or ".." in parts or (parts and ":" in parts[0]):
            raise BundleError(
                f"entry {name!r} points outside the archive (path traversal)", file=self.display
            )
        if (info.external_attr >> 16) & 0o170000 == 0o120000:
            raise BundleError(f"entry {name!r} is a symbolic link", file=self.display)
        if info.file_size > 2**20 and info.file_size > MAX_COMPRESSION_RATIO * max(
            info.compress_size, 1
        ):
            raise BundleError(
                f"entry {name!r} inflates {info.file_size // max(info.compress_size, 1)}-fold "
                f"({info.compress_size} → {info.file_size} bytes): refused as a zip bomb",
                file=self.display,
            )

    def close(self) -> None:
        if self.zip is not None:
            self.zip.close()

    def label(self, rel_dir: str) -> str:
        """Human-readable location of the run folder ``rel_dir``."""
        if self.zip is not None:
            return f"{self.display}!{rel_dir}/" if rel_dir else self.display
        return f"{self.display}/{rel_dir}" if rel_dir else self.display

    def run_dirs(self) -> list[str]:
        """Relative folders (``""`` = root, at most 2 levels deep) that hold a ``run.json``."""
        if self.zip is not None:
            found = {
                n.rsplit("/", 1)[0] if "/" in n else ""
                for n in self._infos
                if PurePosixPath(n).name == META_FILE and n.count("/") <= 2
            }
            return sorted(found)
        dirs: list[str] = []
        if (self.path / META_FILE).is_file():
            dirs.append("")
        for sub in sorted(p for p in self.path.iterdir() if p.is_dir()):
            if (sub / META_FILE).is_file():
                dirs.append(sub.name)
            for sub2 in sorted(p for p in sub.iterdir() if p.is_dir()):
                if (sub2 / META_FILE).is_file():
                    dirs.append(f"{sub.name}/{sub2.name}")
        return dirs

    def read(self, rel: str, *, display: str, where: str) -> bytes | None:
        """The bytes of file ``rel``, ``None`` if absent; refuses files over ``max_bytes``."""
        if self.zip is not None:
            info = self._infos.get(rel)
            if info is None:
                return None
            self._check_size(info.file_size, display, where)
            with self.zip.open(info) as fh:
                data = fh.read(self.max_bytes + 1)
        else:
            p = self.path / rel
            if not p.is_file():
                return None
            self._check_size(p.stat().st_size, display, where)
            with p.open("rb") as fh:
                data = fh.read(self.max_bytes + 1)
        self._check_size(len(data), display, where)
        return data

    def _check_size(self, size: int, display: str, where: str) -> None:
        if size > self.max_bytes:
            raise BundleError(
                f"{size} bytes is larger than max_bytes={self.max_bytes}", file=display, where=where
            )


def _read_run(src: _Source, rel_dir: str, *, prefix: str = "") -> RunBundle:
    """Read and validate the run in ``rel_dir`` of ``src``; ``prefix`` is shown before names."""
    where = src.label(rel_dir)

    def rel(name: str) -> str:
        return f"{rel_dir}/{name}" if rel_dir else name

    def need(name: str) -> bytes:
        data = src.read(rel(name), display=prefix + name, where=where)
        if data is None:
            raise BundleError("required file is missing", file=prefix + name, where=where)
        return data

    meta_raw = need(META_FILE)
    meta = meta_from_dict(
        parse_json_object(meta_raw, file=prefix + META_FILE, where=where),
        file=prefix + META_FILE,
        where=where,
    )
    robot = parse_table(
        need(ROBOT_FILE),
        file=prefix + ROBOT_FILE,
        delimiter=None,
        required=robot_required(meta.n_joints),
        rule_of=robot_rule,
        where=where,
    )
    sensor = parse_table(
        need(SENSOR_FILE),
        file=prefix + SENSOR_FILE,
        delimiter=",",
        required=SENSOR_REQUIRED,
        rule_of=sensor_rule,
        where=where,
    )
    ctrl_raw = src.read(rel(CONTROLLER_FILE), display=prefix + CONTROLLER_FILE, where=where)
    controller = None
    if ctrl_raw is not None:
        ctrl = parse_table(
            ctrl_raw,
            file=prefix + CONTROLLER_FILE,
            delimiter=",",
            required=CONTROLLER_REQUIRED,
            rule_of=controller_rule,
            where=where,
        )
        controller = {c: ctrl.column(c) for c in ctrl.columns}
    name = PurePosixPath(rel_dir).name if rel_dir else src.stem
    return RunBundle(
        meta=meta,
        robot={c: robot.column(c) for c in robot.columns},
        robot_columns=list(robot.columns),
        sensor_t_s=sensor.column(TIMESTAMP),
        sensor_raw=sensor.column("raw").astype(np.int64),
        sensor_extra={c: sensor.column(c) for c in sensor.columns if c not in SENSOR_REQUIRED},
        controller=controller,
        name=name,
    )


def read_bundle(path: str | os.PathLike[str], *, max_bytes: int = DEFAULT_MAX_BYTES) -> RunBundle:
    """Read and validate one run from a folder or a ``.zip``.

    A zip may hold the files at its top level or inside one folder. Every file larger than
    ``max_bytes`` (bytes) is refused. Raises :class:`BundleError` on any problem.
    """
    src = _Source(Path(path), max_bytes)
    try:
        dirs = src.run_dirs()
        if "" in dirs:
            return _read_run(src, "")
        if len(dirs) == 1:
            return _read_run(src, dirs[0])
        if not dirs:
            raise BundleError("required file is missing", file=META_FILE, where=src.label(""))
        raise BundleError(
            f"holds {len(dirs)} runs ({', '.join(dirs[:5])}{', …' if len(dirs) > 5 else ''}); "
            "read it with read_case",
            where=src.label(""),
        )
    finally:
        src.close()


def read_case(
    path: str | os.PathLike[str],
    *,
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_total_bytes: int | None = None,
    display: str | None = None,
) -> list[RunBundle]:
    """Read a case: a folder or zip of run folders (sorted by name), or a single run (→ 1 run).

    The run folders may sit at the top level or inside one folder (a zip of a case folder).
    Error messages name the file as ``<run>/robot.csv``, and the archive as ``display`` when
    given (an upload's name). ``max_total_bytes``: the most a zip may inflate to in all.
    """
    src = _Source(Path(path), max_bytes, max_total_bytes=max_total_bytes, display=display)
    try:
        dirs = src.run_dirs()
        if "" in dirs:
            return [_read_run(src, "")]
        if not dirs:
            raise BundleError(
                "no run folders (folders holding a run.json) found", where=src.label("")
            )
        depth = min(d.count("/") for d in dirs)
        chosen = [d for d in dirs if d.count("/") == depth]
        if len({d.split("/")[0] for d in chosen}) > 1 and depth > 0:
            raise BundleError(
                "run folders are spread over several folders; expected one case folder",
                where=src.label(""),
            )
        return [_read_run(src, d, prefix=f"{PurePosixPath(d).name}/") for d in chosen]
    finally:
        src.close()


# --------------------------------------------------------------------------------------------
# Validation of in-memory bundles
# --------------------------------------------------------------------------------------------


def _robot_matrix(bundle: RunBundle) -> np.ndarray:
    return _stack([bundle.robot[c] for c in bundle.robot_columns])


def _sensor_columns(bundle: RunBundle) -> tuple[list[str], list[np.ndarray]]:
    names = [TIMESTAMP, "raw", *bundle.sensor_extra]
    cols = [
        np.asarray(bundle.sensor_t_s, dtype=np.float64),
        np.asarray(bundle.sensor_raw),
        *(np.asarray(v, dtype=np.float64) for v in bundle.sensor_extra.values()),
    ]
    return names, cols


def _stack(cols: Sequence[np.ndarray]) -> np.ndarray:
    lengths = {np.shape(c) for c in cols}
    if len(lengths) != 1 or len(next(iter(lengths))) != 1:
        raise ValueError(f"columns must be 1-D arrays of equal length, got shapes {lengths}")
    return np.column_stack([np.asarray(c, dtype=np.float64) for c in cols])


def validate_bundle(bundle: RunBundle) -> None:
    """Check an in-memory bundle against the format, as reading its written files would.

    Raises :class:`BundleError` with the file, line and column the problem would have in the
    written files.
    """
    meta_from_dict(_plain(meta_to_dict(bundle.meta)))
    raw = np.asarray(bundle.sensor_raw)
    if raw.dtype.kind not in "iu":
        raise BundleError("sensor_raw must be an integer array", file=SENSOR_FILE, column="raw")
    tables: list[tuple[str, list[str], np.ndarray, Any, Sequence[str]]] = [
        (
            ROBOT_FILE,
            list(bundle.robot_columns),
            _robot_matrix(bundle),
            robot_rule,
            robot_required(bundle.meta.n_joints),
        )
    ]
    s_names, s_cols = _sensor_columns(bundle)
    tables.append((SENSOR_FILE, s_names, _stack(s_cols), sensor_rule, SENSOR_REQUIRED))
    if bundle.controller is not None:
        c_names = list(bundle.controller)
        c_data = _stack([bundle.controller[c] for c in c_names])
        tables.append((CONTROLLER_FILE, c_names, c_data, controller_rule, CONTROLLER_REQUIRED))
    for file, names, data, rule_of, required in tables:
        for req in required:
            if req not in names:
                raise BundleError("missing required column", file=file, line=1, column=req)
        found = check_columns(data, names, rule_of)
        if found is not None:
            r, j, detail = found
            prev = repr(repr(float(data[r - 1, j]))) if r > 0 else ""
            raise BundleError(
                detail.format(cell=repr(repr(float(data[r, j]))), prev=prev),
                file=file,
                line=r + 2,
                column=names[j],
            )
        if data.shape[0] < 2:
            raise BundleError(f"{data.shape[0]} data row(s); at least 2 are required", file=file)


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _as_text_column(values: np.ndarray) -> list[Any]:
    """Python values whose ``repr`` is the exact, shortest text of each element."""
    if values.dtype.kind in "iub":
        return values.astype(np.int64).tolist()
    v = values.astype(np.float64, copy=False)
    if (
        v.size
        and np.all(np.isfinite(v))
        and np.all(v == np.floor(v))
        and np.all(np.abs(v) < 2.0**53)
        and not np.any(np.signbit(v) & (v == 0))
    ):
        return v.astype(np.int64).tolist()
    return v.tolist()


def _table_bytes(names: Sequence[str], cols: Sequence[np.ndarray], delimiter: str) -> bytes:
    """Header + rows, ``delimiter``-separated, ``\\n`` line ends, values via ``repr``."""
    n = len(cols[0]) if cols else 0
    parts = [delimiter.join(names), "\n"]
    for a in range(0, n, _CHUNK_ROWS):
        chunk = [_as_text_column(np.asarray(c[a : a + _CHUNK_ROWS])) for c in cols]
        parts.append("\n".join(delimiter.join(map(repr, row)) for row in zip(*chunk, strict=True)))
        parts.append("\n")
    return "".join(parts).encode("ascii")


def _bundle_files(bundle: RunBundle, *, validate: bool = True) -> list[tuple[str, bytes]]:
    if validate:
        validate_bundle(bundle)
    files = [(META_FILE, _meta_bytes(bundle.meta))]
    files.append(
        (
            ROBOT_FILE,
            _table_bytes(
                bundle.robot_columns,
                [np.asarray(bundle.robot[c]) for c in bundle.robot_columns],
                " ",
            ),
        )
    )
    s_names, s_cols = _sensor_columns(bundle)
    s_cols[1] = np.asarray(bundle.sensor_raw).astype(np.int64)
    files.append((SENSOR_FILE, _table_bytes(s_names, s_cols, ",")))
    if bundle.controller is not None:
        names = list(bundle.controller)
        cols = [np.asarray(bundle.controller[c], dtype=np.float64) for c in names]
        files.append((CONTROLLER_FILE, _table_bytes(names, cols, ",")))
    return files


def _folder_name(bundle: RunBundle) -> str:
    name = bundle.name
    if not name or name in (".", "..") or not _NAME_RE.fullmatch(name):
        return "run"
    return name


def _write_zip(path: Path, entries: Iterable[tuple[str, bytes]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".zip", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w") as zf:
            for name, data in entries:
                info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.create_system = 3
                info.external_attr = 0o100644 << 16
                zf.writestr(info, data, compresslevel=_ZIP_LEVEL)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_folder(path: Path, files: Iterable[tuple[str, bytes]], overwrite: bool) -> None:
    files = list(files)
    if path.exists() and not path.is_dir():
        raise FileExistsError(f"{path} exists and is not a folder")
    known = (META_FILE, ROBOT_FILE, SENSOR_FILE, CONTROLLER_FILE)
    if not overwrite and any((path / k).exists() for k in known):
        raise FileExistsError(f"{path} already holds a run (pass overwrite=True)")
    path.mkdir(parents=True, exist_ok=True)
    written = {name for name, _ in files}
    for name, data in files:
        (path / name).write_bytes(data)
    for stale in known:
        if stale not in written:
            (path / stale).unlink(missing_ok=True)


def _is_zip_path(path: Path) -> bool:
    return path.suffix.lower() == ".zip"


def write_bundle(
    bundle: RunBundle,
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    validate: bool = True,
) -> Path:
    """Write ``bundle`` to a folder, or to a zip when ``path`` ends in ``.zip``; returns the path.

    The zip holds one folder named ``bundle.name`` (``"run"`` when empty or unusable). An
    existing target is refused unless ``overwrite``; ``validate`` (default) first checks the
    bundle with :func:`validate_bundle`, so every written bundle reads back.
    """
    target = Path(path)
    files = _bundle_files(bundle, validate=validate)
    if _is_zip_path(target):
        if target.exists() and not overwrite:
            raise FileExistsError(f"{target} exists (pass overwrite=True)")
        folder = _folder_name(bundle)
        _write_zip(target, ((f"{folder}/{n}", d) for n, d in files))
    else:
        _write_folder(target, files, overwrite)
    return target


def write_case(
    bundles: Sequence[RunBundle],
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    validate: bool = True,
) -> Path:
    """Write runs as a case: one folder per run, named ``bundle.name`` (names must be unique).

    ``path`` ending in ``.zip`` gives a zip whose top level holds the run folders.
    """
    target = Path(path)
    names = [b.name for b in bundles]
    for b in bundles:
        if _folder_name(b) != b.name:
            raise ValueError(f"run name {b.name!r} cannot be used as a folder name")
    if len(set(names)) != len(names):
        raise ValueError(f"run names must be unique, got {names}")
    all_files = [(b.name, _bundle_files(b, validate=validate)) for b in bundles]
    if _is_zip_path(target):
        if target.exists() and not overwrite:
            raise FileExistsError(f"{target} exists (pass overwrite=True)")
        _write_zip(target, ((f"{run}/{n}", d) for run, files in all_files for n, d in files))
    else:
        if target.exists() and not target.is_dir():
            raise FileExistsError(f"{target} exists and is not a folder")
        for run, files in all_files:
            _write_folder(target / run, files, overwrite)
    return target


# --------------------------------------------------------------------------------------------
# Construction from arrays
# --------------------------------------------------------------------------------------------


def _vec(x: ArrayLike, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{what} must be 1-D, got shape {a.shape}")
    return np.ascontiguousarray(a)


def _joints(x: ArrayLike, n: int, n_joints: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n, n_joints):
        raise ValueError(f"{what} must have shape ({n}, {n_joints}), got {a.shape}")
    return a


def bundle_from_arrays(
    *,
    t_s: ArrayLike,
    q: ArrayLike,
    qd: ArrayLike,
    current: ArrayLike,
    sensor_t_s: ArrayLike,
    sensor_raw: ArrayLike,
    speed_deg_s: float,
    drift_ma_s: float,
    compensation: bool,
    stop_current_a: float,
    stop_signal: str,
    median_window: int,
    cycle_s: float,
    pose_deg: Sequence[float],
    rate_hz: float,
    force_fit: Sequence[float],
    deformation_fit: Sequence[float],
    stop_time_s: float | None = None,
    body_region: str = "",
    source: str = "",
    notes: str = "",
    controller: Mapping[str, ArrayLike] | None = None,
    robot_extra: Mapping[str, ArrayLike] | None = None,
    extra: Mapping[str, Any] | None = None,
    sensor_extra: Mapping[str, Any] | None = None,
    name: str = "",
    validate: bool = True,
) -> RunBundle:
    """Build a :class:`RunBundle` from arrays (the simulator's exporter).

    ``t_s`` (N,) s; ``q`` (N, J) rad; ``qd`` (N, J) rad/s; ``current`` (N, J) A (the robot's
    reading, no drift) for an arm of J joints (J from ``q``'s shape; 6 for a UR, written as
    ``run.json["n_joints"]`` otherwise; ``pose_deg`` has J angles); ``sensor_t_s`` (M,) s on the
    robot clock; ``sensor_raw`` (M,) integer counts (float input must be whole numbers).
    ``controller``: optional mapping with the ``controller.csv`` columns (``timestamp`` s,
    ``current_meas_a`` A, ``current_filtered_a`` A, ``v_pred_deg_s`` °/s, ``v_cmd_deg_s`` °/s;
    extra columns kept in order). ``robot_extra``: further RTDE columns (N,), written after the
    required ones. The remaining keywords are the ``run.json`` fields (see :class:`RunMeta`);
    ``extra``/``sensor_extra`` its unknown keys.
    ``validate`` (default) runs :func:`validate_bundle` and raises :class:`BundleError`.
    """
    t = _vec(t_s, "t_s")
    n = t.size
    q_in = np.asarray(q, dtype=np.float64)
    n_joints = q_in.shape[1] if q_in.ndim == 2 else N_JOINTS
    if not 1 <= n_joints <= MAX_JOINTS:
        raise ValueError(f"q must have 1..{MAX_JOINTS} joint columns, got {n_joints}")
    qm = _joints(q_in, n, n_joints, "q")
    qdm, im = _joints(qd, n, n_joints, "qd"), _joints(current, n, n_joints, "current")
    robot: dict[str, np.ndarray] = {TIMESTAMP: t}
    cols_of = (q_columns(n_joints), qd_columns(n_joints), current_columns(n_joints))
    for mat, cols in zip((qm, qdm, im), cols_of, strict=True):
        for j, c in enumerate(cols):
            robot[c] = np.ascontiguousarray(mat[:, j])
    for c, v in (robot_extra or {}).items():
        if c in robot:
            raise ValueError(f"robot_extra column {c!r} duplicates a required column")
        robot[c] = _vec(v, f"robot_extra[{c!r}]")
        if robot[c].size != n:
            raise ValueError(f"robot_extra[{c!r}] must have {n} values")
    raw_in = np.asarray(sensor_raw)
    if raw_in.dtype.kind == "f":
        if not np.all(np.isfinite(raw_in)) or not np.all(raw_in == np.round(raw_in)):
            raise BundleError(
                "sensor_raw must hold whole numbers of counts", file=SENSOR_FILE, column="raw"
            )
    raw = raw_in.astype(np.int64)
    st = _vec(sensor_t_s, "sensor_t_s")
    if raw.shape != st.shape:
        raise ValueError(f"sensor_raw shape {raw.shape} != sensor_t_s shape {st.shape}")
    ctrl = None
    if controller is not None:
        ctrl = {c: _vec(v, f"controller[{c!r}]") for c, v in controller.items()}
    meta = RunMeta(
        speed_deg_s=float(speed_deg_s),
        drift_ma_s=float(drift_ma_s),
        compensation=bool(compensation),
        stop_current_a=float(stop_current_a),
        stop_signal=stop_signal,
        median_window=int(median_window),
        cycle_s=float(cycle_s),
        pose_deg=tuple(float(x) for x in pose_deg),
        n_joints=n_joints,
        stop_time_s=None if stop_time_s is None else float(stop_time_s),
        rate_hz=float(rate_hz),
        force_fit=tuple(float(x) for x in force_fit),  # type: ignore[arg-type]
        deformation_fit=tuple(float(x) for x in deformation_fit),  # type: ignore[arg-type]
        body_region=body_region,
        source=source,
        notes=notes,
        extra=dict(extra or {}),
        sensor_extra=dict(sensor_extra or {}),
    )
    bundle = RunBundle(
        meta=meta,
        robot=robot,
        robot_columns=list(robot),
        sensor_t_s=st,
        sensor_raw=raw,
        controller=ctrl,
        name=name,
    )
    if validate:
        validate_bundle(bundle)
    return bundle
