"""Sweeps (app/analysis/sweep.py, `driftguard sweep`): a sweep split into chunks, in any order
and over worker processes, is the whole sweep bit for bit; the bands are Wilson intervals; drift
raises the breach probability and the observer takes it back down."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest
from typer.testing import CliRunner

from app.analysis.sweep import (
    SweepSpec,
    merge,
    observer_for,
    run_chunk,
    run_sweep,
    summarise,
    wilson_interval,
)
from app.cli import app as cli_app
from app.core.twin_pool import TwinPool

SMALL = SweepSpec(drift_ma_s=(0.0, 120.0, 240.0), runs_per_point=60, seed=11)


@pytest.fixture(scope="module")
def whole():
    return run_sweep(SMALL, chunk_runs=10_000)


def test_chunks_in_any_order_and_size_are_the_whole_sweep_bit_for_bit(whole) -> None:
    summary, runs = whole
    obs = observer_for(SMALL)
    edges = [0, 7, 100, 101, 250, SMALL.n_runs]
    chunks = [(a, run_chunk(SMALL, a, b, observer=obs)) for a, b in itertools.pairwise(edges)]
    joined = merge(list(reversed(chunks)), SMALL.n_runs)
    for key in ("peak_force_n", "stop_time_s"):
        assert np.array_equal(joined[key], runs[key], equal_nan=True), key
    assert summarise(SMALL, joined) == summary


def test_worker_processes_give_the_same_sweep(whole) -> None:
    with TwinPool(2, min_runs_per_worker=16) as pool:
        summary, runs = run_sweep(SMALL, chunk_runs=150, pool=pool)
    assert np.array_equal(runs["peak_force_n"], whole[1]["peak_force_n"])
    assert summary == whole[0]


def test_drift_raises_the_breach_probability_and_the_observer_lowers_it(whole) -> None:
    summary, _ = whole
    pts = {(p["compensation"], p["drift_ma_s"]): p for p in summary["points"]}
    none = [pts[("none", d)]["peak_force_n_median"] for d in SMALL.drift_ma_s]
    assert none[0] < none[1] < none[2]  # common random numbers: drift alone moves the curve
    assert pts[("none", 240.0)]["exceedances"] > pts[("none", 0.0)]["exceedances"]
    assert (
        pts[("drift-observer", 240.0)]["peak_force_n_median"]
        < pts[("none", 240.0)]["peak_force_n_median"]
    )
    assert summary["limit_n"] == 160.0 and summary["n_runs"] == 360
    for p in summary["points"]:
        assert p["ci95_low"] <= p["p_exceed"] <= p["ci95_high"]


@pytest.mark.parametrize("k,n", [(0, 500), (8, 500), (22, 500), (500, 500), (3, 7)])
def test_the_band_is_the_wilson_score_interval(k, n) -> None:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_allowable_drift_is_the_rate_below_the_first_failing_point() -> None:
    spec = SweepSpec(drift_ma_s=(0.0, 30.0, 60.0), compensation=("none",), runs_per_point=400)
    # per-run arrays: point 0 clean, point 1 one breach, point 2 clean again
    peak = np.full(spec.n_runs, 50.0)
    peak[400 + 3] = 200.0
    for k in range(6):
        peak[400 + 10 + k] = 200.0
    runs = {"peak_force_n": peak, "stop_time_s": np.full(spec.n_runs, 3.0)}
    s = summarise(spec, runs)
    assert s["allowable_drift_ma_s_at_1pct"] == {"none": 0.0}
    assert s["allowable_is_lower_bound"] == {"none": False}
    runs["stop_time_s"][5] = np.nan  # a run that never stops exceeds
    s = summarise(spec, runs)
    assert s["points"][0]["no_stop"] == 1 and s["points"][0]["exceedances"] == 1


def test_bad_specs_and_chunks_are_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="compensation"):
        SweepSpec(compensation=("nn",))
    with pytest.raises(ValueError, match="drift_ma_s"):
        SweepSpec(drift_ma_s=(-1.0,))
    with pytest.raises(ValueError, match="region"):
        SweepSpec(region="elbow")
    with pytest.raises(ValueError, match="stiffness_a_n"):
        SweepSpec(stiffness_a_n=(5.0, 2.0))
    with pytest.raises(ValueError, match="unknown field"):
        SweepSpec.from_dict({"runs": 3})
    with pytest.raises(ValueError, match="outside"):
        run_chunk(SMALL, 0, SMALL.n_runs + 1)
    half = run_chunk(SMALL, 0, 10, observer=observer_for(SMALL))
    with pytest.raises(ValueError, match="350 runs missing"):
        merge([(0, half)], SMALL.n_runs)


def test_the_command_writes_json_and_csv_and_refuses_bad_input(tmp_path: Path) -> None:
    r = CliRunner().invoke(
        cli_app,
        ["sweep", "--out", str(tmp_path), "--runs-per-point", "20", "--drift", "0,200",
         "--compensation", "none", "--seed", "3"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert doc["format"] == "driftguard-sweep/1" and len(doc["points"]) == 2
    assert doc["spec"]["seed"] == 3
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("compensation,drift_ma_s") and len(rows) == 3
    bad = CliRunner().invoke(cli_app, ["sweep", "--out", str(tmp_path), "--speeds", "4,50"])
    assert bad.exit_code == 2 and "speeds_deg_s" in bad.output


def test_a_run_too_short_to_reach_the_surrogate_is_refused_and_types_are_checked() -> None:
    with pytest.raises(ValueError, match=r"duration_s: 4 s is too short — at 2 °/s"):
        SweepSpec(duration_s=4.0)
    SweepSpec(speeds_deg_s=(4.0, 6.0), duration_s=4.0)  # 2.5 s to contact + 1 s: enough
    for field, value in (("runs_per_point", 10.5), ("runs_per_point", "10"), ("seed", -1),
                         ("drift_ma_s", 5), ("stiffness_a_n", (1.0, 2.0, 3.0)),
                         ("stop_threshold_a", float("nan")), ("duration_s", float("inf")),
                         ("preset", "ur5")):  # fmt: skip
        with pytest.raises(ValueError, match=field):
            SweepSpec(**{field: value})
    half = run_chunk(SMALL, 0, 10, observer=observer_for(SMALL))
    with pytest.raises(ValueError, match="outside the sweep"):
        merge([(SMALL.n_runs - 5, half)], SMALL.n_runs)
