"""The typed view of a run's ``conditions`` JSON: defaults stated once, bad values named,
nothing lost in a round trip, and every stored reader going through it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from app.core.conditions import HOLD_S, ConditionsError, RunConditions
from app.core.control import StopRule
from app.jobs.campaigns import CampaignRequest, plan_runs

APP = Path(__file__).resolve().parents[1] / "app"


def test_missing_keys_take_the_papers_rule():
    c = RunConditions.from_json({})
    assert (c.stop_current_a, c.stop_signal, c.median_window) == (1.75, "measured", 40)
    assert c.hold_s == HOLD_S == 7.0
    assert c.seed is None and c.calibration is None
    assert RunConditions.from_json(None) == c
    # numpy scalars (a recording's conditions) are numbers too
    import numpy as np

    c = RunConditions.from_json({"median_window": np.int64(30), "hold_s": np.float32(2.0)})
    assert c.median_window == 30 and c.hold_s == 2.0


def test_a_round_trip_keeps_every_key():
    stored = {
        "stop_current_a": 2.1,
        "stop_signal": "filtered",
        "median_window": 25,
        "hold_s": 4.0,
        "seed": 7,
        "stream_id": 3,
        "phase": "evaluation",
        "cycle_s": 0.008,
        "sensor_rate_hz": 250.0,
        "backend": "physical",
        "calibration": {"force_slope": 0.0123},
        "requeue_of": 12,
        "bundle": {"name": "run-00012"},
    }
    c = RunConditions.from_json(stored)
    assert c.stop == StopRule(2.1, "filtered", 25)
    assert c.extra == {"requeue_of": 12, "bundle": {"name": "run-00012"}}
    assert c.to_json() == stored
    assert RunConditions.from_json(c.to_json()) == c


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("stop_current_a", "high"),
        ("stop_current_a", -1.0),
        ("stop_current_a", float("nan")),
        ("stop_signal", "raw"),
        ("median_window", 0),
        ("median_window", 2.5),
        ("hold_s", -1.0),
        ("seed", True),
        ("cycle_s", 0),
        ("calibration", [1, 2]),
        ("phase", 3),
    ],
)
def test_a_bad_value_is_refused_naming_its_key(key, value):
    with pytest.raises(ConditionsError, match=rf"^conditions\.{key}: ") as info:
        RunConditions.from_json({key: value})
    assert info.value.key == key


def test_planned_runs_are_written_through_the_record():
    req = CampaignRequest(name="t", preset="custom", stop_current_a=1.9, median_window=30)
    specs = plan_runs(req, calibration={"force_slope": 0.01}, physical=False)
    for spec in specs:
        c = RunConditions.from_json(spec.conditions)
        assert (c.stop_current_a, c.median_window, c.backend) == (1.9, 30, "sim")
        assert c.seed == 0 and c.phase == "main" and c.stream_id is not None
        assert c.calibration == {"force_slope": 0.01}


def test_no_reader_restates_a_default():
    """``c.get("stop_current_a", 1.75)`` and the like: the defaults live in one place."""
    pattern = re.compile(
        r"""\.get\(\s*["'](stop_current_a|stop_signal|median_window|hold_s|cycle_s|"""
        r"""sensor_rate_hz)["']\s*,"""
    )
    hits = [
        f"{p.relative_to(APP.parent)}:{i}"
        for p in APP.rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line) and "request" not in line
    ]
    assert not hits, "literal defaults of run conditions: " + ", ".join(hits)
