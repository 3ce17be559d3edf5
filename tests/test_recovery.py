"""Runs orphaned by a dead worker: interrupted at the next start, cell locks released."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from huey import MemoryHuey
from huey.exceptions import TaskLockedException

from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignRequest
from app.jobs.recovery import ORPHAN_MESSAGE, recover_orphaned_runs
from app.jobs.system import make_job_system
from app.settings import get_settings
from app.storage import repository as repo
from app.storage.db import make_engine, make_session_factory, upgrade_database
from app.web.app import create_app

REQ = CampaignRequest(
    name="orphans",
    preset="custom",
    speeds_deg_s=(8.0,),
    drifts_ma_s=(0.0, 30.0),
    repetitions=1,
    hold_s=1.0,
)


def _crashed_mid_run(factory, system) -> tuple[int, int]:
    """A campaign whose first run a worker started (holding the cell lock) and then died."""
    with factory() as s:
        robot = repo.create_device(s, kind="robot", name="ur", backend="ur", config={"host": "x"})
        cid = cj.create_campaign(s, REQ).id
        run = repo.list_runs(s, campaign_id=cid).items[0]
        repo.start_run(s, run.id, device_cell_id=f"robot-{robot.id}")
    system.huey.lock_task(f"cell:robot-{robot.id}").acquire()
    return cid, run.id


def test_orphaned_run_is_interrupted_and_its_cell_released(factory) -> None:
    system = make_job_system(MemoryHuey(immediate=True), factory)
    cid, run_id = _crashed_mid_run(factory, system)
    with pytest.raises(TaskLockedException):
        system.huey.lock_task("cell:robot-1").acquire()  # what a new worker would hit
    recovery = recover_orphaned_runs(system)
    assert recovery.interrupted_run_ids == (run_id,)
    assert recovery.released_locks == ("cell:robot-1",)
    with factory() as s:
        run = repo.get_run(s, run_id)
        other = repo.list_runs(s, campaign_id=cid).items[1]
    assert run.status == "interrupted" and run.error == ORPHAN_MESSAGE
    assert ORPHAN_MESSAGE in run.log
    assert other.status == "queued"  # untouched
    lock = system.huey.lock_task("cell:robot-1")
    lock.acquire()  # free again
    lock.release()
    # a second start finds nothing to do
    assert recover_orphaned_runs(system).interrupted_run_ids == ()


def test_recovered_runs_can_be_requeued_and_complete(factory) -> None:
    system = make_job_system(MemoryHuey(immediate=True), factory)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
        first = repo.list_runs(s, campaign_id=cid).items[0]
        repo.start_run(s, first.id)
    recover_orphaned_runs(system)
    cj.queue_campaign(system, cid)  # the other (queued) run
    cj.requeue(system, cid)
    with factory() as s:
        latest = cj.latest_attempts(cj.all_runs(s, cid))
        assert [r.status for r in latest] == ["done", "done"]
        assert repo.get_campaign(s, cid).status == "done"


def test_the_web_app_recovers_at_start_when_asked(tmp_path: Path) -> None:
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
        run = repo.list_runs(s, campaign_id=cid).items[0]
        repo.start_run(s, run.id)
    with TestClient(create_app(settings, immediate_queue=True)) as client:
        assert client.get(f"/api/v1/runs/{run.id}").json()["status"] == "running"
    with TestClient(create_app(settings, immediate_queue=True, recover_orphans=True)) as client:
        body = client.get(f"/api/v1/runs/{run.id}").json()
        assert body["status"] == "interrupted"
        assert "worker executing it stopped" in body["error"]
    engine.dispose()
