"""The run lifecycle (NetBox ``JobRunner.handle`` style): the runs table is the truth.

For a batch of run ids of one campaign: pick the executor of the campaign's robot backend, mark
each run ``running`` (compare-and-set: a run already taken, or cancelled, is skipped), execute,
store series + metrics + verdict and mark ``done``. Exceptions map to ``failed`` with the error
text in the row; :class:`RunInterrupted`, ``KeyboardInterrupt`` and ``SystemExit`` to
``interrupted``. No automatic retries. Physical runs run one at a time per robot cell under a
huey lock; a run whose cell is busy stays ``queued`` and is tried again after a short delay.
Afterwards the campaign is advanced (:func:`app.jobs.campaigns.advance_campaign`).

A physical run comes back as an :class:`~app.jobs.executors.ExecutedRun`. Ended by the
controller's current threshold (or not stopped) it is scored like a simulated run; ended by a
fail-safe it is stored with all its series, metrics, stop time and reason and the verdict
``invalid`` (validity reason ``stopped_otherwise``), as ``interrupted`` (an operator STOP:
``cancelled``, data kept). Its deadline misses go to the row
and the executor's timing figures to ``conditions["executor"]``.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Sequence
from typing import TYPE_CHECKING

from huey.exceptions import TaskLockedException

from app.analysis.scoring import RunResult, judge_run
from app.core.control import PIDGains
from app.jobs import campaigns as campaign_jobs
from app.jobs.executors import BatchRequest, ExecutedRun, Executor, RunInterrupted
from app.jobs.recordings import recording_channels, run_calibration
from app.jobs.training import load_predictor
from app.storage import repository as repo
from app.storage.errors import IllegalTransitionError, NotFoundError
from app.storage.records import Campaign, Run

if TYPE_CHECKING:
    from app.jobs.system import JobSystem

log = logging.getLogger(__name__)


def _error_text(exc: BaseException) -> str:
    return "".join(traceback.format_exception(exc)).strip()[-8000:]


def _backend(system: JobSystem, campaign: Campaign) -> str:
    if campaign.robot_device_id is None:
        return "sim"
    with system.session_factory() as s:
        return repo.get_device(s, campaign.robot_device_id).backend


def _fail_queued(system: JobSystem, runs: Sequence[Run], error: str) -> None:
    with system.session_factory() as s:
        for run in runs:
            try:
                repo.fail_run(s, run.id, error)
            except IllegalTransitionError:
                pass


def execute_runs(system: JobSystem, run_ids: Sequence[int]) -> None:
    """Execute a batch of runs (one campaign); see the module docstring."""
    with system.session_factory() as s:
        runs = []
        for rid in run_ids:
            try:
                runs.append(repo.get_run(s, int(rid)))
            except NotFoundError:
                log.warning("run %s vanished before it was executed", rid)
    runs = [r for r in runs if r.status == "queued"]
    if not runs:
        return
    campaign_ids = {r.campaign_id for r in runs}
    if len(campaign_ids) != 1:
        raise ValueError(f"a batch must hold runs of one campaign, got {sorted(campaign_ids)}")
    campaign_id = runs[0].campaign_id
    try:
        _execute(system, runs)
    finally:
        campaign_jobs.advance_campaign(system, campaign_id)


def _execute(system: JobSystem, runs: list[Run]) -> None:
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, runs[0].campaign_id)
    backend = _backend(system, campaign)
    executor = system.executors.get(backend)
    if executor is None:
        _fail_queued(system, runs, f"no executor registered for device backend {backend!r}")
        return
    if not executor.physical:
        _start_and_run(system, executor, campaign, runs)
        return
    for run in runs:  # physical: one run at a time, under the cell's lock
        cell = run.device_cell_id or f"robot-{campaign.robot_device_id}"
        lock = system.huey.lock_task(f"cell:{cell}")
        try:
            lock.acquire()
        except TaskLockedException:
            system.schedule_runs([run.id], system.cell_busy_delay_s)
            continue
        try:
            _start_and_run(system, executor, campaign, [run], device_cell_id=cell)
        finally:
            lock.release()


def _start_and_run(
    system: JobSystem,
    executor: Executor,
    campaign: Campaign,
    runs: list[Run],
    *,
    device_cell_id: str | None = None,
) -> None:
    started: list[Run] = []
    with system.session_factory() as s:
        for run in runs:
            try:
                started.append(repo.start_run(s, run.id, device_cell_id=device_cell_id))
            except IllegalTransitionError:
                continue  # cancelled meanwhile, or another worker took it
    if not started:
        return

    def should_stop(run_id: int) -> bool:
        with system.session_factory() as s:
            return campaign_jobs.cancel_requested(s, run_id)

    try:
        gains, predictor = _controller(system, campaign, started)
        robot_dev = sensor_dev = None
        if executor.physical:
            with system.session_factory() as s:
                if campaign.robot_device_id is not None:
                    robot_dev = repo.get_device(s, campaign.robot_device_id)
                if campaign.sensor_device_id is not None:
                    sensor_dev = repo.get_device(s, campaign.sensor_device_id)
        request = BatchRequest(
            runs=started,
            calibration=run_calibration(started[0]),
            predictor=predictor,
            gains=gains,
            should_stop=should_stop,
            robot_device=robot_dev,
            sensor_device=sensor_dev,
        )
        recordings = executor.execute(request)
        if len(recordings) != len(started):
            raise RuntimeError(f"executor returned {len(recordings)} of {len(started)} runs")
    except (RunInterrupted, KeyboardInterrupt, SystemExit) as exc:
        _mark(system, started, "interrupted", _error_text(exc))
        if not isinstance(exc, RunInterrupted):
            raise
        return
    except Exception as exc:
        _mark(system, started, "failed", _error_text(exc))
        return
    for run, rec in zip(started, recordings, strict=True):
        _store_result(system, campaign, run, rec, should_stop)


def _controller(system: JobSystem, campaign: Campaign, runs: list[Run]):
    gains_cfg = campaign.config.get("gains") or {}
    gains = PIDGains(**{k: float(v) for k, v in gains_cfg.items() if k in ("kp", "ki", "kd")})
    predictor = None
    if any(r.compensation for r in runs):
        if campaign.model_id is None:
            raise ValueError(f"campaign {campaign.id} has compensated runs but no velocity model")
        with system.session_factory() as s:
            predictor = load_predictor(s, campaign.model_id)
    return gains, predictor


def _mark(system: JobSystem, runs: Sequence[Run], status: str, error: str) -> None:
    with system.session_factory() as s:
        for run in runs:
            try:
                if status == "interrupted":
                    repo.interrupt_run(s, run.id, error)
                else:
                    repo.fail_run(s, run.id, error)
            except IllegalTransitionError:
                pass


def _store_executed(s, campaign: Campaign, run: Run, done: ExecutedRun, stop_requested: bool):
    """Store a physical run (see the module docstring)."""
    rec = done.recording
    result = judge_run(
        run,
        rec,
        body_region=campaign.body_region,
        stop_reason=done.stop_reason,
        drift_a_per_s=run.drift_ma_s * 1e-3,
    )
    repo.save_series(s, run.id, recording_channels(rec), replace=True)
    executed = {
        "executor": {"stop_reason": done.stop_reason, "message": done.message, **done.timing}
    }
    if "cycle_ms" in done.timing:  # the robot's cycle, not the plan's
        executed["cycle_s"] = float(done.timing["cycle_ms"]) / 1e3
    repo.update_run_conditions(s, run.id, executed)
    if done.safety_stop or stop_requested:
        reason = done.stop_reason or "operator_stop"
        if done.safety_stop:
            what = f"fail-safe stop: {reason}" + (f" ({done.message})" if done.message else "")
        else:
            what = f"cancelled on request after the run ended ({reason})"
        status = "cancelled" if reason == "operator_stop" or stop_requested else "interrupted"
        repo.transition_run(
            s,
            run.id,
            status,
            stop_time_s=done.stop_time_s,
            stop_reason=reason,
            metrics=result.metrics,
            verdict=result.verdict,
            deadline_misses=done.deadline_misses,
            **({"error": what} if status == "interrupted" else {}),
        )
        repo.append_run_log(s, run.id, f"{what}; all data kept, verdict {result.label}")
        return
    _finish_judged(s, run.id, result, deadline_misses=done.deadline_misses)


def _finish_judged(s, run_id: int, result: RunResult, *, deadline_misses: int = 0) -> None:
    repo.finish_run(
        s,
        run_id,
        stop_time_s=result.stop_time_s,
        stop_reason=result.stop_reason,
        metrics=result.metrics,
        verdict=result.verdict,
        deadline_misses=deadline_misses,
    )


def _store_result(system: JobSystem, campaign: Campaign, run: Run, rec, should_stop) -> None:
    with system.session_factory() as s:
        try:
            if isinstance(rec, ExecutedRun):
                _store_executed(s, campaign, run, rec, should_stop(run.id))
                return
            if should_stop(run.id):
                repo.cancel_run(s, run.id)
                repo.append_run_log(s, run.id, "cancelled on request; results discarded")
                return
            result = judge_run(
                run, rec, body_region=campaign.body_region, drift_a_per_s=run.drift_ma_s * 1e-3
            )
            repo.save_series(s, run.id, recording_channels(rec), replace=True)
            _finish_judged(s, run.id, result)
        except Exception as exc:
            try:
                repo.fail_run(s, run.id, _error_text(exc))
            except IllegalTransitionError:
                pass
