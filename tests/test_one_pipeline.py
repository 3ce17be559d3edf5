"""One pipeline (#11 item 2): the CLI's campaigns (``run_campaign``) and the job system's
simulated executor turn specs into twin recordings through the same ``simulate_specs``."""

from __future__ import annotations

import numpy as np
import pytest

from app.campaigns import RunSpec, run_campaign, simulate_specs
from app.core.control import PIDGains
from app.core.params import PlantParams, twin_device_calibration
from app.jobs.executors import BatchRequest, SimulatedExecutor
from app.storage.records import Run

SPECS = [
    RunSpec(8.0, 0.0, False, 0),
    RunSpec(8.0, 30.0, False, 0),
    RunSpec(6.0, 60.0, False, 0),
    RunSpec(8.0, 90.0, False, 1, stop_signal="filtered"),
]
SEED, HOLD = 5, 1.0


def _same(a, b) -> None:
    for f in ("t_s", "q_rad", "current_meas_a", "current_filt_a", "v_cmd_rad_s", "sensor_raw"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.stop_time_s == b.stop_time_s or (np.isnan(a.stop_time_s) and np.isnan(b.stop_time_s))


def _stored(i: int, s: RunSpec, **conditions) -> Run:
    return Run(
        id=100 + i,
        campaign_id=1,
        speed_deg_s=s.speed_deg_s,
        drift_ma_s=s.drift_ma_s,
        compensation=s.compensation,
        repetition=s.repetition,
        status="queued",
        index_in_campaign=i,
        stop_time_s=None,
        stop_reason=None,
        error=None,
        log=None,
        metrics=None,
        verdict=None,
        deadline_misses=0,
        queued_at=None,
        started_at=None,
        finished_at=None,
        physical=False,
        device_cell_id=None,
        conditions={
            "seed": SEED,
            "stream_id": i,
            "hold_s": HOLD,
            "stop_signal": s.stop_signal,
            "stop_current_a": s.stop_current_a,
            "median_window": s.median_window,
            **conditions,
        },
    )


def test_the_executor_and_run_campaign_give_the_same_recordings():
    plant = PlantParams()
    campaign = run_campaign(SPECS, plant, seed=SEED, hold_s=HOLD)
    runs = [_stored(i, s) for i, s in enumerate(SPECS)]
    request = BatchRequest(
        runs=runs,
        calibration=twin_device_calibration(plant),
        predictor=None,
        gains=PIDGains(),
        should_stop=lambda _id: False,
    )
    executed = SimulatedExecutor(plant=plant).execute(request)
    assert len(executed) == len(SPECS)
    for a, b in zip(campaign.recordings, executed, strict=True):
        _same(a, b)
    # the filtered-stop spec ran in a batch of its own, and still touched and stopped
    assert np.isfinite(executed[3].stop_time_s)


def test_a_recording_does_not_depend_on_its_batch():
    plant = PlantParams()
    together = simulate_specs(SPECS, plant, seed=SEED, hold_s=HOLD)
    alone = simulate_specs([SPECS[1]], plant, seed=SEED, stream_ids=[1], hold_s=HOLD)
    _same(together[1], alone[0])
    # per-spec seeds and holds split batches but keep each run's own noise stream
    mixed = simulate_specs(SPECS, plant, seed=[SEED, 6, SEED, SEED], hold_s=[HOLD, HOLD, 2.0, HOLD])
    _same(together[0], mixed[0])
    assert not np.array_equal(together[1].current_meas_a, mixed[1].current_meas_a)
    assert mixed[2].t_s[-1] > together[2].t_s[-1]  # the longer hold


def test_bad_stream_ids_are_refused():
    with pytest.raises(ValueError, match="stream_ids has 1 entries for 4 specs"):
        simulate_specs(SPECS, PlantParams(), seed=SEED, stream_ids=[0])


def test_compensated_runs_without_a_model_are_refused_by_the_executor():
    runs = [_stored(0, RunSpec(4.0, 30.0, True, 0))]
    request = BatchRequest(
        runs=runs,
        calibration=twin_device_calibration(PlantParams()),
        predictor=None,
        gains=PIDGains(),
        should_stop=lambda _id: False,
    )
    with pytest.raises(ValueError, match="need a velocity model"):
        SimulatedExecutor().execute(request)


def test_a_run_result_is_the_scoring_with_its_spec_and_recording() -> None:
    """:func:`app.analysis.scoring.judge_run` — what the CLI, the job system and uploads all
    call — carries the spec and the recording beside exactly the scoring's numbers."""
    from app.analysis.scoring import RunResult, judge_run, score_recording
    from app.campaigns import RunSpec, simulate_specs
    from app.core.params import PlantParams

    spec = RunSpec(4.0, 90.0, False, 0)
    rec = simulate_specs([spec], PlantParams(), seed=7)[0]
    kw = {"body_region": "lower_arm_wrist", "drift_a_per_s": 0.09}
    result = judge_run(spec, rec, **kw)
    assert isinstance(result, RunResult) and result.spec is spec and result.recording is rec
    assert result.scored() == score_recording(rec, **kw)
    assert result.label == result.verdict["label"] in ("pass", "fail", "inconclusive", "invalid")
