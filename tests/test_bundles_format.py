"""Tests of the driftguard-run/1 recording-bundle format (app.bundles.format)."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from app.bundles.format import (
    BundleError,
    RunBundle,
    bundle_from_arrays,
    read_bundle,
    read_case,
    validate_bundle,
    write_bundle,
    write_case,
)
from app.bundles.validate import CONTROLLER_REQUIRED, ROBOT_REQUIRED

# shared/ lies beside the repository (development machines and CI alike)
EXAMPLE = Path(__file__).resolve().parents[2] / "shared" / "examples" / "run-bundle-4dps-30mAs"
FILES = ("run.json", "robot.csv", "sensor.csv", "controller.csv")


def make_bundle(
    seed: int = 0,
    n: int = 200,
    m: int = 300,
    *,
    name: str = "run-a",
    controller: bool = True,
    n_joints: int = 6,
) -> RunBundle:
    """A random but valid bundle: full-precision float64 data in every column."""
    rng = np.random.default_rng(seed)
    t = 1000.0 + np.cumsum(rng.uniform(0.001, 0.02, n))
    st = 999.99 + np.cumsum(rng.uniform(0.001, 0.01, m))
    ctrl = None
    if controller:
        ctrl = {
            "timestamp": t.copy(),
            "current_meas_a": rng.uniform(-30, 30, n),
            "current_filtered_a": rng.uniform(-30, 30, n),
            "v_pred_deg_s": rng.uniform(-200, 200, n),
            "v_cmd_deg_s": rng.uniform(-200, 200, n),
        }
    return bundle_from_arrays(
        t_s=t,
        q=rng.uniform(-6.2, 6.2, (n, n_joints)),
        qd=rng.uniform(-3.4, 3.4, (n, n_joints)),
        current=rng.uniform(-19.0, 19.0, (n, n_joints)),
        sensor_t_s=st,
        sensor_raw=rng.integers(0, 2**28, m),
        speed_deg_s=float(rng.uniform(0.5, 10)),
        drift_ma_s=float(rng.uniform(0, 90)),
        compensation=bool(seed % 2),
        stop_current_a=1.75,
        stop_signal="filtered",
        median_window=40,
        cycle_s=0.008,
        pose_deg=[0.0, -162.73, 55.77, -166.63, -90.0, 0.0, 12.5, -30.0][:n_joints],
        rate_hz=250.0,
        force_fit=[float(rng.normal()), float(rng.normal())],
        deformation_fit=[float(rng.normal()), float(rng.normal())],
        stop_time_s=float(t[n // 2]),
        body_region="lower_arm_wrist",
        source="test",
        notes="random ✓",
        controller=ctrl,
        robot_extra={"speed_scaling": rng.uniform(0, 1, n), "robot_mode": np.full(n, 7.0)},
        name=name,
    )


def assert_same(a: RunBundle, b: RunBundle) -> None:
    """Bit-exact equality of two bundles."""
    assert a.meta == b.meta
    assert a.robot_columns == b.robot_columns
    for c in a.robot_columns:
        assert b.robot[c].dtype == np.float64
        assert np.array_equal(a.robot[c], b.robot[c]), c
        assert np.array_equal(a.robot[c].view(np.uint64), b.robot[c].view(np.uint64)), c
    assert np.array_equal(a.sensor_t_s, b.sensor_t_s)
    assert b.sensor_raw.dtype == np.int64
    assert np.array_equal(a.sensor_raw, b.sensor_raw)
    assert (a.controller is None) == (b.controller is None)
    if a.controller is not None and b.controller is not None:
        assert list(a.controller) == list(b.controller)
        for c in a.controller:
            assert np.array_equal(a.controller[c], b.controller[c]), c


def folder_bytes(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def set_cell(path: Path, line: int, column: str, value: str, delimiter: str | None) -> None:
    """Replace one cell (1-based line, header = 1) of a CSV in place."""
    lines = path.read_text().split("\n")
    sep = " " if delimiter is None else delimiter
    header = lines[0].split(sep)
    cells = lines[line - 1].split(sep)
    cells[header.index(column)] = value
    lines[line - 1] = sep.join(cells)
    path.write_text("\n".join(lines))


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    return write_bundle(make_bundle(), tmp_path / "run-a")


# --------------------------------------------------------------------------------------------
# Reading the shared example
# --------------------------------------------------------------------------------------------


@pytest.mark.skipif(not EXAMPLE.is_dir(), reason="shared example bundle not present")
def test_reads_shared_example(tmp_path: Path) -> None:
    b = read_bundle(EXAMPLE)
    assert b.name == EXAMPLE.name
    assert b.meta.speed_deg_s == 4.0 and b.meta.drift_ma_s == 30.0
    assert b.meta.stop_signal == "measured" and b.meta.median_window == 40
    assert b.meta.rate_hz == 250.0 and len(b.meta.pose_deg) == 6
    assert b.robot_columns == list(ROBOT_REQUIRED)
    assert b.t_s.size == 577 and b.sensor_t_s.size == 1440
    assert b.sensor_raw.dtype == np.int64 and b.controller is None
    assert np.all(np.diff(b.t_s) > 0)
    assert b.q_rad(1)[0] == pytest.approx(np.deg2rad(-162.73), abs=1e-3)
    assert b.current_a(0).shape == b.qd_rad_s(0).shape == b.t_s.shape
    assert b.delta_counts()[0] == 0.0
    assert b.force_n()[0] == pytest.approx(b.meta.force_fit[1])
    # Exported and re-imported, the example is unchanged.
    out = write_bundle(b, tmp_path / "copy")
    assert_same(b, read_bundle(out))


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------


def test_round_trip_folder_bit_exact(tmp_path: Path) -> None:
    b = make_bundle(1)
    p1 = write_bundle(b, tmp_path / "one")
    r1 = read_bundle(p1)
    assert_same(b, r1)
    assert r1.name == "one"
    p2 = write_bundle(r1, tmp_path / "two")
    assert folder_bytes(p1) == folder_bytes(p2)
    assert sorted(folder_bytes(p1)) == sorted(FILES)


def test_round_trip_zip_bit_exact_and_deterministic(tmp_path: Path) -> None:
    b = make_bundle(2)
    z1 = write_bundle(b, tmp_path / "a.zip")
    r1 = read_bundle(z1)
    assert_same(b, r1)
    assert r1.name == b.name
    z2 = write_bundle(r1, tmp_path / "sub" / "b.zip")
    assert z1.read_bytes() == z2.read_bytes()
    with zipfile.ZipFile(z1) as zf:
        infos = zf.infolist()
    assert [i.filename for i in infos] == [f"run-a/{f}" for f in FILES]
    assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in infos)
    with pytest.raises(FileExistsError):
        write_bundle(b, z1)


def test_round_trip_random_floats_and_special_values(tmp_path: Path) -> None:
    b = make_bundle(3, n=50, m=50, controller=False)
    # Extreme but valid float64 values: subnormals, -0.0, large exponents, whole numbers.
    b.robot["speed_scaling"][:5] = [5e-324, -0.0, 1e300, -1.5e-300, 123456789.0]
    b.robot["robot_mode"][3] = -0.0  # a -0.0 in a whole-number column keeps its sign
    p = write_bundle(b, tmp_path / "x")
    r = read_bundle(p)
    assert_same(b, r)
    assert np.signbit(r.robot["speed_scaling"][1]) and np.signbit(r.robot["robot_mode"][3])
    # A whole-number column is written as integers, raw always.
    b2 = make_bundle(3, n=50, m=50, controller=False)
    text = write_bundle(b2, tmp_path / "y").joinpath("robot.csv").read_text()
    assert text.split("\n")[1].split(" ")[-1] == "7"


def test_overwrite_folder_removes_stale_controller(tmp_path: Path) -> None:
    p = write_bundle(make_bundle(4), tmp_path / "r")
    with pytest.raises(FileExistsError):
        write_bundle(make_bundle(4), p)
    write_bundle(make_bundle(5, controller=False), p, overwrite=True)
    assert not (p / "controller.csv").exists()
    assert read_bundle(p).controller is None


def test_unknown_keys_kept(run_dir: Path, tmp_path: Path) -> None:
    obj = json.loads((run_dir / "run.json").read_text())
    obj["operator"] = {"name": "A. B.", "ids": [1, 2.5, None]}
    obj["sensor"]["serial"] = "FDC-0042"
    obj["sensor"]["channel"] = 0
    (run_dir / "run.json").write_text(json.dumps(obj))
    b = read_bundle(run_dir)
    assert b.meta.extra == {"operator": {"name": "A. B.", "ids": [1, 2.5, None]}}
    assert b.meta.sensor_extra == {"serial": "FDC-0042", "channel": 0}
    out = json.loads((write_bundle(b, tmp_path / "out") / "run.json").read_text())
    assert out["operator"] == obj["operator"]
    assert out["sensor"] == obj["sensor"]
    assert list(out)[:14] == list(obj)[:14]


def test_optional_meta_keys_default(run_dir: Path) -> None:
    obj = json.loads((run_dir / "run.json").read_text())
    for k in ("stop_time_s", "body_region", "source", "notes"):
        del obj[k]
    (run_dir / "run.json").write_text(json.dumps(obj))
    meta = read_bundle(run_dir).meta
    assert meta.stop_time_s is None and meta.notes == ""


# --------------------------------------------------------------------------------------------
# RTDE record.py files
# --------------------------------------------------------------------------------------------


def record_py_robot_csv(n: int = 20) -> tuple[list[str], str]:
    """A robot.csv in UR's examples/record.py layout (scalars, vectors, ints, CRLF ends)."""
    names = ["timestamp"]
    for vec in ("target_q", "actual_q", "actual_qd", "actual_current"):
        names += [f"{vec}_{i}" for i in range(6)]
    names += ["robot_mode", "safety_mode", "speed_scaling"]
    rows = []
    for k in range(n):
        t = 100.0 + 0.008 * k
        q = [0.01 * k, -2.84, 0.97, -2.9, -1.57, 0.0]
        row = [t, *q, *q, 0.0174, 0, 0, 0, 0, 0, 0.5, 2.8, 0.8, 0.3, 0.05, 0.02, 7, 1, 1.0]
        rows.append(" ".join(str(v) for v in row))
    return names, "\r\n".join([" ".join(names), *rows]) + "\r\n"


def test_record_py_style_robot_csv_imports(run_dir: Path, tmp_path: Path) -> None:
    names, text = record_py_robot_csv()
    (run_dir / "robot.csv").write_bytes(text.encode())
    (run_dir / "controller.csv").unlink()
    b = read_bundle(run_dir)
    assert b.robot_columns == names
    assert np.all(b.robot["robot_mode"] == 7) and np.all(b.robot["safety_mode"] == 1)
    assert b.q_rad(0)[3] == pytest.approx(0.03)
    assert b.robot["target_q_0"][2] == pytest.approx(0.02)
    r = read_bundle(write_bundle(b, tmp_path / "out"))
    assert_same(b, r)
    assert (tmp_path / "out" / "robot.csv").read_text().split("\n")[0] == " ".join(names)


def test_extra_rtde_columns_kept_in_order(tmp_path: Path) -> None:
    b = make_bundle(6, controller=False)
    order = list(reversed(b.robot_columns))
    b.robot_columns = order
    r = read_bundle(write_bundle(b, tmp_path / "rev"))
    assert r.robot_columns == order
    assert_same(b, r)


# --------------------------------------------------------------------------------------------
# Rejections
# --------------------------------------------------------------------------------------------


def _edit_json(key: str, value: object):
    def edit(d: Path) -> None:
        obj = json.loads((d / "run.json").read_text())
        target = obj
        parts = key.split(".")
        for p in parts[:-1]:
            target = target[p]
        target[parts[-1]] = value
        (d / "run.json").write_text(json.dumps(obj, indent=1))

    return edit


def _drop_column(file: str, column: str, delimiter: str | None):
    def edit(d: Path) -> None:
        sep = " " if delimiter is None else delimiter
        lines = (d / file).read_text().rstrip("\n").split("\n")
        j = lines[0].split(sep).index(column)
        out = []
        for ln in lines:
            cells = ln.split(sep)
            del cells[j]
            out.append(sep.join(cells))
        (d / file).write_text("\n".join(out) + "\n")

    return edit


def _ragged(d: Path) -> None:
    lines = (d / "robot.csv").read_text().split("\n")
    lines[8] = lines[8].rsplit(" ", 1)[0]
    (d / "robot.csv").write_text("\n".join(lines))


def _blank_line(d: Path) -> None:
    lines = (d / "sensor.csv").read_text().split("\n")
    lines.insert(6, "")
    (d / "sensor.csv").write_text("\n".join(lines))


def _swap_time(d: Path) -> None:
    lines = (d / "robot.csv").read_text().split("\n")
    t_prev = lines[10].split(" ")[0]
    set_cell(d / "robot.csv", 12, "timestamp", t_prev, None)


def _truncate(d: Path) -> None:
    lines = (d / "sensor.csv").read_text().split("\n")
    (d / "sensor.csv").write_text("\n".join(lines[:2]) + "\n")


BAD_CASES = [
    # (id, edit, file, line, column, message part)
    (
        "non-numeric",
        lambda d: set_cell(d / "robot.csv", 17, "actual_qd_0", "abc", None),
        "robot.csv",
        17,
        "actual_qd_0",
        "robot.csv line 17, column actual_qd_0: 'abc' is not a number",
    ),
    (
        "nan",
        lambda d: set_cell(d / "sensor.csv", 5, "timestamp", "nan", ","),
        "sensor.csv",
        5,
        "timestamp",
        "sensor.csv line 5, column timestamp: 'nan' is not finite",
    ),
    (
        "inf-current",
        lambda d: set_cell(d / "robot.csv", 3, "actual_current_2", "-inf", None),
        "robot.csv",
        3,
        "actual_current_2",
        "'-inf' is not finite",
    ),
    (
        "non-monotonic",
        _swap_time,
        "robot.csv",
        12,
        "timestamp",
        "robot.csv line 12, column timestamp:",
    ),
    (
        "missing-column",
        _drop_column("robot.csv", "actual_current_3", None),
        "robot.csv",
        1,
        "actual_current_3",
        "robot.csv line 1, column actual_current_3: missing required column",
    ),
    (
        "missing-sensor-column",
        _drop_column("sensor.csv", "raw", ","),
        "sensor.csv",
        1,
        "raw",
        "sensor.csv line 1, column raw: missing required column",
    ),
    (
        "missing-controller-column",
        _drop_column("controller.csv", "v_cmd_deg_s", ","),
        "controller.csv",
        1,
        "v_cmd_deg_s",
        "missing required column",
    ),
    (
        "missing-file",
        lambda d: (d / "sensor.csv").unlink(),
        "sensor.csv",
        None,
        None,
        "sensor.csv: required file is missing",
    ),
    (
        "missing-run-json",
        lambda d: (d / "run.json").unlink(),
        "run.json",
        None,
        None,
        "run.json: required file is missing",
    ),
    (
        "bad-stop-signal",
        _edit_json("stop_signal", "raw"),
        "run.json",
        None,
        "stop_signal",
        "run.json, key stop_signal: 'raw' must be one of 'measured', 'filtered'",
    ),
    (
        "raw-too-large",
        lambda d: set_cell(d / "sensor.csv", 4, "raw", str(2**28), ","),
        "sensor.csv",
        4,
        "raw",
        "sensor.csv line 4, column raw: '268435456' is out of range",
    ),
    (
        "raw-negative",
        lambda d: set_cell(d / "sensor.csv", 6, "raw", "-1", ","),
        "sensor.csv",
        6,
        "raw",
        "'-1' is out of range",
    ),
    (
        "raw-fraction",
        lambda d: set_cell(d / "sensor.csv", 7, "raw", "12.5", ","),
        "sensor.csv",
        7,
        "raw",
        "'12.5' is not an integer",
    ),
    (
        "ragged",
        _ragged,
        "robot.csv",
        9,
        None,
        "robot.csv line 9: 20 values, but the header has 21 columns",
    ),
    ("blank-line", _blank_line, "sensor.csv", 7, None, "blank line"),
    (
        "qd-range",
        lambda d: set_cell(d / "robot.csv", 20, "actual_qd_4", "3.6", None),
        "robot.csv",
        20,
        "actual_qd_4",
        "'3.6' is out of range",
    ),
    (
        "q-range",
        lambda d: set_cell(d / "robot.csv", 2, "actual_q_5", "7", None),
        "robot.csv",
        2,
        "actual_q_5",
        "out of range",
    ),
    (
        "controller-nan-current",
        lambda d: set_cell(d / "controller.csv", 3, "current_meas_a", "nan", ","),
        "controller.csv",
        3,
        "current_meas_a",
        "'nan' is not finite",
    ),
    ("too-few-rows", _truncate, "sensor.csv", None, None, "at least 2"),
    ("format", _edit_json("format", "driftguard-run/2"), "run.json", None, "format", "format"),
    ("speed", _edit_json("speed_deg_s", 0), "run.json", None, "speed_deg_s", "out of range"),
    ("drift", _edit_json("drift_ma_s", -1), "run.json", None, "drift_ma_s", "out of range"),
    ("window", _edit_json("median_window", 0), "run.json", None, "median_window", "range"),
    ("window-type", _edit_json("median_window", 4.5), "run.json", None, "median_window", "integer"),
    ("cycle", _edit_json("cycle_s", 2.0), "run.json", None, "cycle_s", "out of range"),
    ("pose", _edit_json("pose_deg", [0, 1, 2, 3, 4]), "run.json", None, "pose_deg", "6 numbers"),
    ("fit", _edit_json("sensor.force_fit", [1]), "run.json", None, "sensor.force_fit", "2 numbers"),
    ("rate", _edit_json("sensor.rate_hz", 0), "run.json", None, "sensor.rate_hz", "out of range"),
    ("compensation", _edit_json("compensation", 1), "run.json", None, "compensation", "boolean"),
    ("stop-time", _edit_json("stop_time_s", "soon"), "run.json", None, "stop_time_s", "number"),
    (
        "json-syntax",
        lambda d: (d / "run.json").write_text('{"format": \n  "driftguard-run/1",,}'),
        "run.json",
        2,
        None,
        "invalid JSON",
    ),
]


@pytest.mark.parametrize(
    ("edit", "file", "line", "column", "message"),
    [c[1:] for c in BAD_CASES],
    ids=[c[0] for c in BAD_CASES],
)
def test_bad_input_rejected(
    run_dir: Path, edit, file: str, line: int | None, column: str | None, message: str
) -> None:
    edit(run_dir)
    with pytest.raises(BundleError) as info:
        read_bundle(run_dir)
    err = info.value
    assert isinstance(err, ValueError)
    assert message in str(err)
    assert (err.file, err.line, err.column) == (file, line, column)
    assert str(run_dir) in str(err)


def test_first_error_in_file_order(run_dir: Path) -> None:
    set_cell(run_dir / "robot.csv", 5, "actual_q_3", "nan", None)
    set_cell(run_dir / "robot.csv", 10, "actual_q_1", "abc", None)
    with pytest.raises(BundleError, match="line 5, column actual_q_3: 'nan' is not finite"):
        read_bundle(run_dir)
    set_cell(run_dir / "robot.csv", 5, "actual_q_3", "0.5", None)
    set_cell(run_dir / "robot.csv", 10, "actual_q_4", "nan", None)  # after 'abc' in the row
    with pytest.raises(BundleError, match="line 10, column actual_q_1: 'abc' is not a number"):
        read_bundle(run_dir)
    set_cell(run_dir / "robot.csv", 10, "actual_q_1", "0.5", None)
    set_cell(run_dir / "robot.csv", 10, "timestamp", "1e9", None)  # same row, earlier column
    with pytest.raises(BundleError, match="line 10, column actual_q_4: 'nan' is not finite"):
        read_bundle(run_dir)  # before line 11's timestamp, which is now below line 10's 1e9
    set_cell(run_dir / "robot.csv", 10, "actual_q_4", "0.5", None)
    with pytest.raises(BundleError, match=r"line 11, column timestamp: .* previous timestamp"):
        read_bundle(run_dir)
    set_cell(run_dir / "robot.csv", 10, "actual_q_0", "x", None)
    with pytest.raises(BundleError, match="line 10, column actual_q_0: 'x' is not a number"):
        read_bundle(run_dir)


def test_v_pred_nan_allowed(run_dir: Path) -> None:
    set_cell(run_dir / "controller.csv", 4, "v_pred_deg_s", "nan", ",")
    b = read_bundle(run_dir)
    assert b.controller is not None and np.isnan(b.controller["v_pred_deg_s"][2])
    assert list(b.controller) == list(CONTROLLER_REQUIRED)


def test_max_bytes_refused(run_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(BundleError, match=r"robot\.csv: \d+ bytes is larger than max_bytes=4096"):
        read_bundle(run_dir, max_bytes=4096)
    z = shutil.make_archive(str(tmp_path / "z"), "zip", run_dir)
    with pytest.raises(BundleError, match="max_bytes=4096"):
        read_bundle(z, max_bytes=4096)


def test_no_such_path(tmp_path: Path) -> None:
    with pytest.raises(BundleError, match="no such folder"):
        read_bundle(tmp_path / "nope")
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(BundleError, match="zip"):
        read_bundle(tmp_path / "junk.zip")


def test_crlf_and_bom_accepted(run_dir: Path) -> None:
    for f in ("robot.csv", "sensor.csv"):
        data = (run_dir / f).read_bytes().replace(b"\n", b"\r\n")
        (run_dir / f).write_bytes(b"\xef\xbb\xbf" + data)
    assert read_bundle(run_dir).t_s.size == 200


def test_validate_on_construction_and_write(tmp_path: Path) -> None:
    b = make_bundle(7, controller=False)
    b.robot["actual_q_2"][4] = np.nan
    with pytest.raises(BundleError, match=r"robot\.csv line 6, column actual_q_2: 'nan'"):
        validate_bundle(b)
    with pytest.raises(BundleError):
        write_bundle(b, tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    with pytest.raises(BundleError, match="stop_signal"):
        bundle_from_arrays(**{**_kwargs(), "stop_signal": "both"})


def _kwargs() -> dict:
    n = 3
    return {
        "t_s": [0.0, 0.008, 0.016],
        "q": np.zeros((n, 6)),
        "qd": np.zeros((n, 6)),
        "current": np.zeros((n, 6)),
        "sensor_t_s": [0.0, 0.004],
        "sensor_raw": [1, 2],
        "speed_deg_s": 4,
        "drift_ma_s": 0,
        "compensation": False,
        "stop_current_a": 1.75,
        "stop_signal": "measured",
        "median_window": 40,
        "cycle_s": 0.008,
        "pose_deg": [0] * 6,
        "rate_hz": 250,
        "force_fit": [1, 0],
        "deformation_fit": [1, 0],
    }


def test_bundle_from_arrays_minimal(tmp_path: Path) -> None:
    b = bundle_from_arrays(**_kwargs())
    assert b.robot_columns == list(ROBOT_REQUIRED) and b.controller is None
    assert b.meta.stop_time_s is None and b.name == ""
    z = write_bundle(b, tmp_path / "m.zip")
    with zipfile.ZipFile(z) as zf:
        assert zf.namelist()[0] == "run/run.json"
    assert_same(b, read_bundle(z))
    with pytest.raises(ValueError, match="shape"):
        bundle_from_arrays(**{**_kwargs(), "q": np.zeros((3, 5))})


# --------------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------------


def test_case_folder_with_three_runs(tmp_path: Path) -> None:
    runs = [make_bundle(s, n=40, m=60, name=f"run-{s}") for s in (2, 0, 1)]
    case = write_case(runs, tmp_path / "case")
    got = read_case(case)
    assert [b.name for b in got] == ["run-0", "run-1", "run-2"]
    for b in got:
        assert_same(next(r for r in runs if r.name == b.name), b)
    # A single run read as a case is a case of one.
    single = read_case(case / "run-1")
    assert len(single) == 1 and single[0].name == "run-1"
    with pytest.raises(BundleError, match="read_case"):
        read_bundle(case)
    # Errors name the run.
    set_cell(case / "run-2" / "robot.csv", 3, "actual_qd_1", "?", None)
    with pytest.raises(BundleError, match=r"run-2/robot\.csv line 3, column actual_qd_1: '\?'"):
        read_case(case)
    with pytest.raises(ValueError, match="unique"):
        write_case([runs[0], runs[0]], tmp_path / "dup")


def test_zip_case(tmp_path: Path) -> None:
    runs = [make_bundle(s, n=30, m=40, name=f"r{s}", controller=s == 1) for s in range(3)]
    z = write_case(runs, tmp_path / "case.zip")
    got = read_case(z)
    assert [b.name for b in got] == ["r0", "r1", "r2"]
    for a, b in zip(runs, got, strict=True):
        assert_same(a, b)
    z2 = write_case(got, tmp_path / "again.zip")
    assert z.read_bytes() == z2.read_bytes()
    # A zip of a case folder (runs one level down) and a zip with a run at its top level.
    folder = write_case(runs, tmp_path / "mycase")
    zc = shutil.make_archive(str(tmp_path / "folder-case"), "zip", tmp_path, "mycase")
    assert [b.name for b in read_case(zc)] == ["r0", "r1", "r2"]
    zt = shutil.make_archive(str(tmp_path / "flat"), "zip", folder / "r1")
    flat = read_bundle(zt)
    assert flat.name == "flat"
    assert_same(runs[1], flat)
    assert [b.name for b in read_case(zt)] == ["flat"]


def test_sensor_extra_columns_kept(run_dir: Path, tmp_path: Path) -> None:
    lines = (run_dir / "sensor.csv").read_text().rstrip("\n").split("\n")
    out = ["raw,timestamp,temperature_c"]
    for i, ln in enumerate(lines[1:]):
        t, raw = ln.split(",")
        out.append(f"{raw},{t},{20 + i / 8}")
    (run_dir / "sensor.csv").write_text("\n".join(out) + "\n")
    b = read_bundle(run_dir)
    assert list(b.sensor_extra) == ["temperature_c"]
    assert b.sensor_extra["temperature_c"][8] == 21.0
    r = read_bundle(write_bundle(b, tmp_path / "out"))
    assert np.array_equal(r.sensor_extra["temperature_c"], b.sensor_extra["temperature_c"])
    assert np.array_equal(r.sensor_raw, b.sensor_raw)
    header = (tmp_path / "out" / "sensor.csv").read_text().split("\n")[0]
    assert header == "timestamp,raw,temperature_c"


# --------------------------------------------------------------------------------------------
# Hostile archives and run.json: refused before anything is inflated or parsed too deep
# --------------------------------------------------------------------------------------------


def _zip_with(tmp_path: Path, run_dir: Path, extra: dict[str, bytes], *, edit=None) -> Path:
    """The run of ``run_dir`` zipped under ``run/``, with ``extra`` entries (name → bytes)."""
    z = tmp_path / "hostile.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as out:
        for f in sorted(run_dir.iterdir()):
            data = f.read_bytes()
            if edit is not None and f.name == "run.json":
                data = edit(data)
            out.writestr(f"run/{f.name}", data)
        for name, data in extra.items():
            out.writestr(name, data)
    return z


def _symlink_entry(tmp_path: Path, run_dir: Path) -> Path:
    z = _zip_with(tmp_path, run_dir, {})
    with zipfile.ZipFile(z, "a") as out:
        info = zipfile.ZipInfo("run/notes.txt")
        info.external_attr = (0o120777 << 16) | 0
        out.writestr(info, "/etc/passwd")
    return z


BIG = b"1" + b"0" * 400  # 10**400


def _json_edit(old: bytes, new: bytes):
    def edit(data: bytes) -> bytes:
        assert old in data
        return data.replace(old, new, 1)

    return edit


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda t, d: _zip_with(t, d, {"../evil.txt": b"x"}), "points outside the archive"),
        (lambda t, d: _zip_with(t, d, {"run/../../x": b"x"}), "points outside the archive"),
        (lambda t, d: _zip_with(t, d, {"C:/x.txt": b"x"}), "points outside the archive"),
        (_symlink_entry, "is a symbolic link"),
        (lambda t, d: _zip_with(t, d, {"run/pad.bin": bytes(8 << 20)}), "zip bomb"),
        (
            lambda t, d: _zip_with(
                t, d, {}, edit=_json_edit(b'"drift_ma_s": ', b'"drift_ma_s": ' + BIG + b', "x": ')
            ),
            "has 401 digits",
        ),
        (
            lambda t, d: _zip_with(
                t, d, {}, edit=_json_edit(b'"drift_ma_s": ', b'"drift_ma_s": 1e999, "x": ')
            ),
            "out of range",
        ),
        (
            lambda t, d: _zip_with(
                t, d, {}, edit=_json_edit(b"{", b'{"deep": ' + b"[" * 5000 + b"]" * 5000 + b", ")
            ),
            "nesting is deeper",
        ),
        (
            lambda t, d: _zip_with(
                t, d, {}, edit=_json_edit(b"{", b'{"deep": ' + b"[" * 20 + b"]" * 20 + b", ")
            ),
            "nesting is deeper than 16 levels",
        ),
    ],
)  # fmt: skip
def test_hostile_archives_are_refused_naming_the_upload(run_dir, tmp_path, make, says) -> None:
    z = make(tmp_path, run_dir)
    with pytest.raises(BundleError) as info:
        read_case(z, display="upload.zip")
    message = str(info.value)
    assert says in message
    assert str(tmp_path) not in message  # the server's temporary path is not shown


def test_an_archive_inflating_past_the_total_cap_is_refused(run_dir, tmp_path) -> None:
    z = _zip_with(tmp_path, run_dir, {})
    total = sum(i.file_size for i in zipfile.ZipFile(z).infolist())
    assert len(read_case(z, max_total_bytes=total)) == 1
    with pytest.raises(BundleError, match="inflate to more than"):
        read_case(z, max_total_bytes=total - 1)


def test_an_arm_of_other_than_six_joints_round_trips_and_is_checked(tmp_path: Path) -> None:
    """``run.json["n_joints"]`` (#11: a robot is not always a UR): a 7-joint arm's bundle has
    its 22 joint columns, round-trips bit for bit, and is validated against its own count;
    a 6-joint bundle's files do not change (no ``n_joints`` key)."""
    b7 = make_bundle(3, n_joints=7)
    assert b7.meta.n_joints == 7
    assert {"actual_q_6", "actual_qd_6", "actual_current_6"} <= set(b7.robot_columns)
    assert np.array_equal(b7.q_rad(6), b7.robot["actual_q_6"])
    with pytest.raises(IndexError, match=r"joint must be 0\.\.6"):
        b7.current_a(7)
    out = write_bundle(b7, tmp_path / "seven")
    meta = json.loads((out / "run.json").read_text())
    assert meta["n_joints"] == 7 and len(meta["pose_deg"]) == 7
    assert_same(b7, read_bundle(out))
    six = write_bundle(make_bundle(3), tmp_path / "six")
    assert "n_joints" not in json.loads((six / "run.json").read_text())

    # a stated count the columns do not have: the missing column is named
    meta["n_joints"] = 8
    meta["pose_deg"] = [*meta["pose_deg"], 0.0]
    (out / "run.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="actual_q_7"):
        read_bundle(out)
    # pose_deg must have n_joints angles, and the count must be sane
    meta["n_joints"] = 7
    (out / "run.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="pose_deg"):
        read_bundle(out)
    for bad in (0, 17, 6.5, "7"):
        meta["n_joints"] = bad
        (out / "run.json").write_text(json.dumps(meta))
        with pytest.raises(BundleError, match="n_joints"):
            read_bundle(out)
    with pytest.raises(ValueError, match=r"shape \(200, 7\)"):
        bundle_from_arrays(**{**_arrays(b7), "qd": np.zeros((200, 6))})


def _arrays(b: RunBundle) -> dict:
    m = b.meta
    j = m.n_joints
    return {
        "t_s": b.t_s,
        "q": np.column_stack([b.q_rad(i) for i in range(j)]),
        "qd": np.column_stack([b.qd_rad_s(i) for i in range(j)]),
        "current": np.column_stack([b.current_a(i) for i in range(j)]),
        "sensor_t_s": b.sensor_t_s,
        "sensor_raw": b.sensor_raw,
        "speed_deg_s": m.speed_deg_s,
        "drift_ma_s": m.drift_ma_s,
        "compensation": m.compensation,
        "stop_current_a": m.stop_current_a,
        "stop_signal": m.stop_signal,
        "median_window": m.median_window,
        "cycle_s": m.cycle_s,
        "pose_deg": m.pose_deg,
        "rate_hz": m.rate_hz,
        "force_fit": m.force_fit,
        "deformation_fit": m.deformation_fit,
    }
