"""Typed run conditions as columns (#11 item 4): the stop rule, hold, seed and phase of every run
are columns written from :class:`~app.core.conditions.RunConditions` with its JSON, filled by
migration 0005 for stored runs, and queryable over REST."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import select, text

from app.core.conditions import ConditionsError, RunConditions
from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignRequest
from app.storage import repository as repo
from app.storage.db import downgrade_database, make_engine, upgrade_database
from app.storage.models import RunRow
from app.storage.records import RunSpec
from tests.auth_helpers import sign_in

COLUMNS = ("stop_current_a", "stop_signal", "median_window", "hold_s", "seed", "phase")


def _columns(row: RunRow) -> dict:
    return {c: getattr(row, c) for c in COLUMNS}


def _typed(conditions: dict) -> dict:
    c = RunConditions.from_json(conditions)
    return {
        "stop_current_a": c.stop_current_a,
        "stop_signal": c.stop_signal,
        "median_window": c.median_window,
        "hold_s": c.hold_s,
        "seed": c.seed,
        "phase": c.phase,
    }


def test_every_written_run_has_columns_equal_to_its_typed_conditions(factory) -> None:
    req = CampaignRequest(name="c", preset="paper-replication", seed=11)
    with factory() as s:
        cid = cj.create_campaign(s, req).id
        rows = s.scalars(select(RunRow).where(RunRow.campaign_id == cid)).all()
        assert len(rows) > 10
        for row in rows:
            assert _columns(row) == _typed(row.conditions), row.id
        assert {r.phase for r in rows} == {"calibration", "evaluation"}
        # after-the-fact updates keep them in step
        rid = rows[0].id
        repo.update_run_conditions(s, rid, {"stop_current_a": 2.0, "phase": "main"})
        row = s.get(RunRow, rid)
        s.refresh(row)
        assert (row.stop_current_a, row.phase) == (2.0, "main")
        # a column never refuses a write: an unusable value is NULL there, kept in the JSON
        # (RunConditions.from_json is where it is named), the others still derived
        repo.update_run_conditions(s, rid, {"hold_s": "long", "cycle_s": -1.0, "seed": 2**60 + 1})
        s.refresh(row)
        assert (row.hold_s, row.seed, row.stop_current_a) == (None, 2**60 + 1, 2.0)
        assert row.conditions["hold_s"] == "long"
        with pytest.raises(ConditionsError, match=r"conditions\.hold_s"):
            RunConditions.from_json(row.conditions)
        spec = RunSpec(
            speed_deg_s=8, drift_ma_s=0, compensation=False, conditions={"median_window": 2.5}
        )
        (made,) = repo.create_runs(s, cid, [spec])
        assert s.get(RunRow, made.id).median_window is None


def test_the_migration_fills_the_columns_from_the_json(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'store.db'}"
    upgrade_database(url, "0004")
    stored = [
        {"seed": 7, "phase": "evaluation", "stop_current_a": 1.6, "hold_s": 2.0},
        {},  # a recorded run that states nothing: the paper's rule
        {"stop_signal": "filtered", "median_window": 25, "seed": 2**60 + 1},  # exact
        {"stop_current_a": "high", "median_window": 2.5, "phase": ["x"]},  # bad: left NULL
    ]
    engine = make_engine(url)
    with engine.begin() as c:
        c.execute(
            text(
                "INSERT INTO campaigns (id, name, status, config, created_at, updated_at) "
                "VALUES (1, 'c', 'done', '{}', 0, 0)"
            )
        )
        for i, cond in enumerate(stored, start=1):
            c.execute(
                text(
                    "INSERT INTO runs (id, campaign_id, index_in_campaign, status, speed_deg_s,"
                    " drift_ma_s, compensation, repetition, conditions, log, deadline_misses,"
                    " queued_at, physical) VALUES (:id, 1, :id, 'done', 8, 0, 0, 0, :cond, '',"
                    " 0, 0, 0)"
                ),
                {"id": i, "cond": json.dumps(cond)},
            )
    engine.dispose()
    upgrade_database(url)
    engine = make_engine(url)
    with engine.connect() as c:
        got = c.execute(text(f"SELECT {', '.join(COLUMNS)} FROM runs ORDER BY id")).all()
    engine.dispose()
    for cond, row in zip(stored[:3], got[:3], strict=True):
        assert dict(zip(COLUMNS, row, strict=True)) == _typed(cond)
    assert tuple(got[3]) == (None, "measured", None, 7.0, None, None)
    downgrade_database(url, "0004")
    engine = make_engine(url)
    with engine.connect() as c:
        names = {r[1] for r in c.execute(text("PRAGMA table_info(runs)")).all()}
        assert json.loads(c.execute(text("SELECT conditions FROM runs WHERE id = 1")).scalar())
    engine.dispose()
    assert not set(COLUMNS) & names


def test_runs_are_listed_by_their_condition_columns_over_rest(web_client) -> None:
    client = web_client
    sign_in(client)
    body = {"name": "p", "preset": "paper-replication", "seed": 5, "queue": False}
    cid = client.post("/api/v1/campaigns", json=body).json()["id"]
    every = client.get(f"/api/v1/campaigns/{cid}/runs", params={"limit": 500}).json()
    cal = client.get(
        f"/api/v1/campaigns/{cid}/runs", params={"phase": "calibration", "limit": 500}
    ).json()
    ev = client.get("/api/v1/runs", params={"campaign_id": cid, "phase": "evaluation"}).json()
    assert 0 < cal["total"] < every["total"] and cal["total"] + ev["total"] == every["total"]
    assert {r["conditions"]["phase"] for r in cal["items"]} == {"calibration"}
    seeds = {r["conditions"]["seed"] for r in every["items"]}
    one = sorted(seeds)[0]
    by_seed = client.get(f"/api/v1/campaigns/{cid}/runs", params={"seed": one}).json()
    assert by_seed["total"] >= 1
    assert all(r["conditions"]["seed"] == one for r in by_seed["items"])
    none = client.get(f"/api/v1/campaigns/{cid}/runs", params={"stop_signal": "filtered"})
    assert none.json()["total"] == 0
    bad = client.get(f"/api/v1/campaigns/{cid}/runs", params={"stop_signal": "voltage"})
    assert bad.status_code == 422 and "stop_signal" in bad.text
