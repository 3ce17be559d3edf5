"""Job queue: run lifecycle (fail, interrupt, flag-cancel), re-queue, cell lock, queue factory."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
from huey import MemoryHuey, SqliteHuey

from app.core.recording import RunRecording
from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignRequest
from app.jobs.executors import BatchRequest, RunInterrupted, SimulatedExecutor
from app.jobs.queue import make_huey
from app.jobs.runner import execute_runs
from app.jobs.system import JobSystem, make_job_system
from app.settings import get_settings
from app.storage import repository as repo

REQ = CampaignRequest(
    name="q",
    preset="custom",
    speeds_deg_s=(8.0,),
    drifts_ma_s=(0.0, 30.0),
    repetitions=1,
    hold_s=1.0,
)


@dataclass
class ScriptedExecutor:
    """Fails, interrupts or cancels according to ``mode``; otherwise the twin."""

    mode: str
    physical: bool = False
    system: JobSystem | None = None
    calls: list[int] = field(default_factory=list)

    def execute(self, request: BatchRequest) -> list[RunRecording]:
        self.calls.append(len(request.runs))
        if self.mode == "fail":
            raise RuntimeError("sensor unplugged")
        if self.mode == "interrupt":
            raise RunInterrupted("e-stop pressed")
        if self.mode == "cancel":
            assert self.system is not None
            cj.cancel_campaign(self.system, request.runs[0].campaign_id)
            assert request.should_stop(request.runs[0].id)
        return SimulatedExecutor().execute(request)


def _system(factory, executor) -> JobSystem:
    system = make_job_system(MemoryHuey(immediate=True), factory, executors={"sim": executor})
    executor.system = system
    return system


def _statuses(factory, cid: int) -> list[str]:
    with factory() as s:
        return [r.status for r in cj.latest_attempts(cj.all_runs(s, cid))]


def test_failure_is_recorded_and_requeue_completes(factory) -> None:
    ex = ScriptedExecutor("fail")
    system = _system(factory, ex)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    assert _statuses(factory, cid) == ["failed", "failed"]
    with factory() as s:
        assert repo.get_campaign(s, cid).status == "failed"
        assert "sensor unplugged" in repo.list_runs(s, campaign_id=cid).items[0].error
    assert len(ex.calls) == 1  # no automatic retry
    ex.mode = "ok"
    new = cj.requeue(system, cid)
    assert len(new) == 2 and all(r.conditions["requeue_of"] for r in new)
    assert _statuses(factory, cid) == ["done", "done"]
    with factory() as s:
        prog = cj.progress(s, cid)
        assert prog["status"] == "done" and prog["superseded_runs"] == 2


def test_interruption_maps_to_interrupted(factory) -> None:
    system = _system(factory, ScriptedExecutor("interrupt"))
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    assert _statuses(factory, cid) == ["interrupted", "interrupted"]


def test_cancel_flags_running_runs_and_cancels_queued(factory) -> None:
    system = _system(factory, ScriptedExecutor("cancel"))
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    assert _statuses(factory, cid) == ["cancelled", "cancelled"]
    with factory() as s:
        assert repo.get_campaign(s, cid).status == "cancelled"
        assert repo.list_series(s, repo.list_runs(s, campaign_id=cid).items[0].id) == []


def test_cancel_before_queue_then_requeue(factory) -> None:
    system = _system(factory, ScriptedExecutor("ok"))
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    assert cj.cancel_campaign(system, cid).status == "cancelled"
    assert _statuses(factory, cid) == ["cancelled", "cancelled"]
    with pytest.raises(cj.CampaignStateError):
        cj.cancel_campaign(system, cid)
    cj.requeue(system, cid)
    assert _statuses(factory, cid) == ["done", "done"]


def test_requeued_simulated_run_reproduces(factory) -> None:
    system = _system(factory, ScriptedExecutor("ok"))
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    with factory() as s:
        first = repo.list_runs(s, campaign_id=cid).items[0]
        # re-run a copy of a done run by hand: the same noise stream gives the same result
        copy = repo.create_run(s, cid, cj._copy_spec(first))
    execute_runs(system, [copy.id])
    with factory() as s:
        again = repo.get_run(s, copy.id)
    assert again.metrics == first.metrics


def test_physical_run_waits_for_its_cell_lock(factory) -> None:
    ex = ScriptedExecutor("ok", physical=True)
    huey = MemoryHuey(immediate=False)
    system = make_job_system(huey, factory, executors={"sim": ex})
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
        run = repo.list_runs(s, campaign_id=cid).items[0]
    lock = huey.lock_task("cell:robot-None")
    lock.acquire()
    try:
        execute_runs(system, [run.id])
    finally:
        lock.release()
    with factory() as s:
        assert repo.get_run(s, run.id).status == "queued"  # rescheduled, not failed
    assert ex.calls == [] and huey.pending_count() + huey.scheduled_count() == 1
    execute_runs(system, [run.id])
    with factory() as s:
        assert repo.get_run(s, run.id).status == "done"


def test_queue_factory_backends(tmp_path: Path) -> None:
    settings = get_settings(data_dir=tmp_path)
    huey = make_huey(settings)
    assert isinstance(huey, SqliteHuey)
    assert Path(huey.storage.filename) == tmp_path / "queue.sqlite3"
    assert Path(huey.storage.filename) != Path(settings.database_url.removeprefix("sqlite:///"))
    assert isinstance(make_huey(get_settings(data_dir=tmp_path, queue_url="memory://")), MemoryHuey)
    assert make_huey(settings, immediate=True).immediate
    with pytest.raises(ValueError, match="QUEUE_URL"):
        make_huey(get_settings(data_dir=tmp_path, queue_url="amqp://x"))
