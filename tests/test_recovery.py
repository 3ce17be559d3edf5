"""Runs orphaned by a dead worker: interrupted at the next start, cell locks released."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from huey import MemoryHuey
from huey.exceptions import TaskLockedException
from sqlalchemy import text

from app.jobs import analysis_state
from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignRequest
from app.jobs.recovery import LOST_TASK_MESSAGE, ORPHAN_MESSAGE, pending_work, recover_orphaned_runs
from app.jobs.system import make_job_system
from app.settings import get_settings
from app.storage import repository as repo
from app.storage.db import make_engine, make_session_factory, upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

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


def _drain(huey) -> None:
    """Execute queued tasks as a worker would, until none is left."""
    while (task := huey.dequeue()) is not None:
        huey.execute(task)


def test_an_interrupted_simulated_run_is_run_again_once_by_itself(factory) -> None:
    """A worker died mid-run of a queued campaign: the simulated run is interrupted and a copy
    re-queued at the next start (marked so), the campaign finishes ``done``; a copy
    interrupted in turn is not re-queued again."""
    system = make_job_system(MemoryHuey(immediate=False), factory)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    system.huey.flush()  # the worker took the task …
    with factory() as s:
        first = repo.list_runs(s, campaign_id=cid).items[0]
        repo.start_run(s, first.id)  # … started the first run and died
    recovery = recover_orphaned_runs(system)
    assert recovery.interrupted_run_ids == (first.id,)
    [(old, new)] = recovery.retried_runs
    assert old == first.id
    with factory() as s:
        copy = repo.get_run(s, new)
        assert copy.conditions["requeue_of"] == first.id
        assert copy.conditions["requeued_by"] == "recovery"
        assert f"the copy is run {new}" in repo.get_run(s, first.id).log
        repo.start_run(s, new)  # and the worker died again, in the copy
    again = recover_orphaned_runs(system)
    assert again.interrupted_run_ids == (new,) and again.retried_runs == ()
    cj.requeue(system, cid, [new])  # a person may re-queue it
    _drain(system.huey)
    with factory() as s:
        latest = cj.latest_attempts(cj.all_runs(s, cid))
        assert [r.status for r in latest] == ["done", "done"]
        assert repo.get_campaign(s, cid).status == "done"


def test_an_interrupted_physical_run_is_never_run_again_by_itself(factory) -> None:
    system = make_job_system(MemoryHuey(immediate=False), factory)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    system.huey.flush()
    with factory() as s:
        first = repo.list_runs(s, campaign_id=cid).items[0]
        repo.start_run(s, first.id)
        s.execute(text("UPDATE runs SET physical = 1 WHERE id = :i"), {"i": first.id})
        s.commit()
    recovery = recover_orphaned_runs(system)
    assert recovery.interrupted_run_ids == (first.id,) and recovery.retried_runs == ()


def test_queued_runs_whose_task_was_lost_are_queued_again_and_complete(factory) -> None:
    system = make_job_system(MemoryHuey(immediate=False), factory)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    with factory() as s:
        ids = {r.id for r in repo.list_runs(s, campaign_id=cid).items}
    assert pending_work(system)[0] == ids
    # nothing lost: nothing queued twice
    assert recover_orphaned_runs(system).requeued_run_ids == ()
    assert len(system.huey.pending()) == 1
    system.huey.flush()  # a worker took the task and died before it started the runs
    assert pending_work(system)[0] == set()
    recovery = recover_orphaned_runs(system)
    assert set(recovery.requeued_run_ids) == ids
    assert pending_work(system)[0] == ids
    with factory() as s:
        assert all(LOST_TASK_MESSAGE in repo.get_run(s, i).log for i in ids)
    _drain(system.huey)
    with factory() as s:
        assert {r.status for r in repo.list_runs(s, campaign_id=cid).items} == {"done"}
        assert repo.get_campaign(s, cid).status == "done"


def test_a_training_stage_whose_task_was_lost_is_queued_again(factory) -> None:
    system = make_job_system(MemoryHuey(immediate=False), factory)
    req = CampaignRequest(name="paper", preset=cj.PRESET_PAPER, repetitions=1, hold_s=1.0)
    with factory() as s:
        cid = cj.create_campaign(s, req).id
        assert repo.set_campaign_status_if(s, cid, ["created"], "training") is not None
    recovery = recover_orphaned_runs(system)
    assert recovery.retrained_campaign_ids == (cid,)
    assert pending_work(system)[1] == {cid}
    # its task is queued now: a second start queues nothing more
    assert recover_orphaned_runs(system).retrained_campaign_ids == ()
    assert len(system.huey.pending()) == 1


def test_campaign_analyses_left_running_by_a_dead_worker_are_queued_again(factory) -> None:
    """The headline D* and the breach search store their status as analyses rows: one left
    ``running`` (its worker died) or ``queued`` (its task lost) is queued again, once; a done
    one is left alone. Run again, they finish."""
    huey = MemoryHuey(immediate=False)
    system = make_job_system(huey, factory, headline_mc_runs=50)
    with factory() as s:
        a = cj.create_campaign(s, REQ).id
        b = cj.create_campaign(s, REQ).id
        analysis_state.save(s, "headline", a, {"status": "running"})
        analysis_state.save(s, "breach", a, {"status": "queued"})
        analysis_state.save(s, "breach", b, {"status": "done", "result": {}})
    recovery = recover_orphaned_runs(system)
    assert sorted(recovery.requeued_analyses) == [(a, "breach"), (a, "headline")]
    names = sorted(t.name for t in huey.pending() if "execute_runs" not in t.name)
    assert names == ["driftguard.allowable_drift", "driftguard.breach_search"]
    assert recover_orphaned_runs(system).requeued_analyses == ()  # carried now
    from app.jobs import breach

    breach.compute_and_store(system, a)
    with factory() as s:
        state = breach.stored(s, a)
    assert state["status"] == "done" and state["result"]["limit_n"] == pytest.approx(160.0)
    assert state["result"]["breach_drift_ma_s"] > 0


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
        sign_in(client)
        assert client.get(f"/api/v1/runs/{run.id}").json()["status"] == "running"
    with TestClient(create_app(settings, immediate_queue=True, recover_orphans=True)) as client:
        sign_in(client)
        body = client.get(f"/api/v1/runs/{run.id}").json()
        assert body["status"] == "interrupted"
        assert "worker executing it stopped" in body["error"]
    engine.dispose()
