"""The analyses table (#11 item 4): mismatch analyses, the headline D* and the twin breach
search are rows with a status CHECK, not JSON in the analysed record; migration 0004 moves
stored entries in (and the downgrade back out) without losing a field; a worker start queues
again an analysis whose task was lost."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from huey import MemoryHuey
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError

from app.jobs import breach, headline
from app.jobs import campaigns as cj
from app.jobs import mismatch as mj
from app.jobs.campaigns import CampaignRequest
from app.jobs.recovery import recover_orphaned_runs
from app.jobs.system import make_job_system
from app.storage import analyses
from app.storage import repository as repo
from app.storage.db import (
    downgrade_database,
    make_engine,
    make_session_factory,
    upgrade_database,
)
from app.storage.errors import NotFoundError

REQ = CampaignRequest(
    name="analysed",
    preset="custom",
    speeds_deg_s=(8.0,),
    drifts_ma_s=(0.0,),
    repetitions=1,
    hold_s=1.0,
)

OVERLAYS = [{"run_id": 1, "channel": "current", "t_s": "abc", "codec": "f32-zlib-b64"}]
#: the headline D* and the breach search as they were stored in campaign.config before 0004
STATES = {
    "headline": {"status": "done", "modes": {"off": {"d_star_ma_s": 419.0}}},
    "breach": {"status": "failed", "region": "lower_arm_wrist", "seed": 3, "error": "boom"},
}
DONE = {
    "status": "done",
    "scope": "campaign",
    "run_ids": [1],
    "queued_at": 1000.0,
    "started_at": 1001.0,
    "finished_at": 1012.5,
    "error": None,
    "result": {"verdict": "explained", "effects": [{"id": "contact_damping"}]},
    "overlays": OVERLAYS,
}


def test_a_bad_status_is_refused_by_the_database(factory) -> None:
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
        with pytest.raises(ValueError, match="status must be one of"):
            analyses.put(s, "mismatch", "campaign", cid, status="finished")
        with pytest.raises(NotFoundError):
            analyses.put(s, "mismatch", "campaign", 999, status="queued")
        analyses.put(s, "mismatch", "campaign", cid, status="queued")
        with pytest.raises(IntegrityError):  # the CHECK constraint, below the Python check
            s.execute(text("UPDATE analyses SET status = 'finished'"))
            s.commit()
        s.rollback()
        assert analyses.get(s, "mismatch", "campaign", cid).status == "queued"
        # one row per kind and subject: asking again replaces its content
        analyses.put(s, "mismatch", "campaign", cid, status="done", result={"a": 1}, overlay=[1])
        a = analyses.get(s, "mismatch", "campaign", cid)
        assert (a.status, a.result, a.overlay) == ("done", {"a": 1}, [1])
        assert s.execute(text("SELECT count(*) FROM analyses")).scalar() == 1
        # deleting the subject deletes its analyses (no foreign key: an id may be reused)
        rid = repo.list_runs(s, campaign_id=cid).items[0].id
        analyses.put(s, "mismatch", "run", rid, status="queued")
        repo.delete_campaign(s, cid)
        assert s.execute(text("SELECT count(*) FROM analyses")).scalar() == 0


def test_the_migration_moves_stored_entries_in_and_back_out(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'store.db'}"
    upgrade_database(url, "0003")
    engine = make_engine(url)
    with engine.begin() as c:
        c.execute(
            text(
                "INSERT INTO campaigns (id, name, status, config, created_at, updated_at) "
                "VALUES (1, 'c', 'done', :cfg, 0, 0)"
            ),
            {"cfg": json.dumps({"request": {"seed": 3}, "mismatch": DONE, **STATES})},
        )
        cond = {"seed": 3, "mismatch": {**DONE, "scope": "run", "status": "queued"}}
        c.execute(
            text(
                "INSERT INTO runs (id, campaign_id, index_in_campaign, status, speed_deg_s, "
                "drift_ma_s, compensation, repetition, conditions, log, deadline_misses, "
                "queued_at, physical) VALUES (1, 1, 0, 'done', 8, 0, 0, 0, :cond, '', 0, 0, 0)"
            ),
            {"cond": json.dumps(cond)},
        )
    engine.dispose()
    upgrade_database(url)
    engine = make_engine(url)
    with make_session_factory(engine)() as s:
        assert "mismatch" not in repo.get_campaign(s, 1).config
        assert repo.get_campaign(s, 1).config["request"] == {"seed": 3}
        assert "mismatch" not in repo.get_run(s, 1).conditions
        assert not set(STATES) & set(repo.get_campaign(s, 1).config)
        assert headline.stored(s, 1) == STATES["headline"]
        assert breach.stored(s, 1) == STATES["breach"]
        moved = mj.analysis_entry(s, "campaign", 1)
        assert moved == DONE
        assert mj.analysis_entry(s, "run", 1)["status"] == "queued"
    engine.dispose()
    downgrade_database(url, "0003")
    engine = make_engine(url)
    with engine.connect() as c:
        cfg = c.execute(text("SELECT config FROM campaigns")).scalar()
        cond = c.execute(text("SELECT conditions FROM runs")).scalar()
    engine.dispose()
    assert json.loads(cfg)["mismatch"] == DONE
    assert {k: json.loads(cfg)[k] for k in STATES} == STATES
    assert json.loads(cond)["mismatch"]["status"] == "queued"


def test_a_mismatch_analysis_whose_task_was_lost_is_queued_again(factory) -> None:
    """A worker died mid-analysis (row ``running``, no task): the next start sets it back to
    queued with the same runs and queues its task; a carried one is left alone; run, it
    finishes."""
    huey = MemoryHuey(immediate=False)
    system = make_job_system(huey, factory)
    with factory() as s:
        cid = cj.create_campaign(s, REQ).id
    cj.queue_campaign(system, cid)
    while huey.pending_count():
        huey.execute(huey.dequeue())
    with factory() as s:
        rid = repo.list_runs(s, campaign_id=cid).items[0].id
        assert repo.get_run(s, rid).status == "done"
        analyses.put(
            s,
            mj.MISMATCH_KEY,
            "run",
            rid,
            status="running",
            parameters={"run_ids": [rid]},
            queued_at=time.time() - 3600.0,
            started_at=time.time() - 3600.0,
        )
    before = time.time()
    recovery = recover_orphaned_runs(system)
    assert recovery.requeued_mismatch == (("run", rid),)
    with factory() as s:
        entry = mj.run_analysis(s, rid)
    assert entry["status"] == "queued" and entry["started_at"] is None
    assert entry["queued_at"] >= before  # queued again now, not an hour ago
    assert entry["run_ids"] == [rid]
    assert [t.name for t in huey.pending()] == ["driftguard.mismatch_run"]
    assert recover_orphaned_runs(system).requeued_mismatch == ()  # carried now
    huey.execute(huey.dequeue())
    with factory() as s:
        done = mj.run_analysis(s, rid)
    assert done["status"] == "done", done["error"]
    assert done["result"]["verdict"] in ("none", "explained", "unexplained")
    assert done["overlays"]
