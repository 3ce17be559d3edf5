"""The campaign page's run table filters and sorts (app.web.run_table, the page's query)."""

from __future__ import annotations

import re
from pathlib import Path

from fastapi.testclient import TestClient

from app.settings import get_settings
from app.storage.db import upgrade_database
from app.storage.records import Run
from app.web import run_table
from app.web.app import create_app
from tests.auth_helpers import sign_in


def _run(i, speed, drift, comp, status="done", force=None, label=None, margin=None) -> Run:
    verdict = None if label is None else {"label": label, "quasi_static_margin_n": margin}
    metrics = {} if force is None else {"steady_state_force_n": force}
    return Run(
        id=i,
        campaign_id=1,
        index_in_campaign=i,
        speed_deg_s=speed,
        drift_ma_s=drift,
        compensation=comp,
        repetition=0,
        status=status,
        metrics=metrics,
        verdict=verdict,
        conditions={"phase": "evaluation"},
        stop_time_s=None,
        stop_reason=None,
        error=None,
        log="",
        deadline_misses=0,
        queued_at=0.0,
        started_at=None,
        finished_at=None,
        physical=False,
        device_cell_id=None,
    )


def test_filters_keep_what_they_name_and_sorting_puts_runs_without_a_value_last() -> None:
    runs = [
        _run(1, 4.0, 0.0, False, force=40.0, label="pass", margin=120.0),
        _run(2, 7.0, 90.0, True, force=170.0, label="fail", margin=-10.0),
        _run(3, 7.0, 0.0, False, force=60.0, label="pass", margin=100.0),
        _run(4, 7.0, 90.0, False, status="queued"),
    ]
    f = run_table.RunFilter(speed_deg_s=7.0)
    assert [r.id for r in run_table.table(runs, f)] == [2, 3, 4]
    f = run_table.RunFilter(speed_deg_s=7.0, compensation=False)
    assert [r.id for r in run_table.table(runs, f)] == [3, 4]
    f = run_table.RunFilter(verdict="pass", drift_ma_s=0.0)
    assert [r.id for r in run_table.table(runs, f)] == [1, 3]
    every = run_table.RunFilter()
    assert [r.id for r in run_table.table(runs, every, "force")] == [1, 3, 2, 4]
    assert [r.id for r in run_table.table(runs, every, "force", True)] == [2, 3, 1, 4]
    assert [r.id for r in run_table.table(runs, every, "margin")] == [2, 3, 1, 4]
    ch = run_table.choices(runs)
    assert ch["speed"] == [4.0, 7.0] and ch["verdict"] == ["fail", "pass"]
    assert not every.active and f.active


def _rows(html: str) -> list[int]:
    body = html.split('<table class="data runs">', 1)[1].split("</table>", 1)[0]
    return [int(x) for x in re.findall(r'<td class="num"><a href="/runs/(\d+)">', body)]


def test_the_campaign_page_filters_and_sorts_its_runs_and_refuses_a_bad_query(tmp_path: Path):
    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        sign_in(c, "engineer")
        body = {
            "name": "table",
            "preset": "custom",
            "speeds_deg_s": [4.0, 8.0],
            "drifts_ma_s": [0.0],
            "repetitions": 1,
            "hold_s": 1.0,
        }
        cid = c.post("/api/v1/campaigns", json=body).json()["id"]
        runs = c.get(f"/api/v1/campaigns/{cid}/runs").json()["items"]
        by_speed = {r["speed_deg_s"]: r["id"] for r in runs}
        page = c.get(f"/campaigns/{cid}")
        assert sorted(_rows(page.text)) == sorted(by_speed.values())
        page = c.get(f"/campaigns/{cid}?speed=8.0")
        assert _rows(page.text) == [by_speed[8.0]] and "1 of 2 runs match" in page.text
        page = c.get(f"/campaigns/{cid}?sort=speed&dir=desc")
        assert _rows(page.text) == [by_speed[8.0], by_speed[4.0]]
        # the live refresh keeps the query
        frag = c.get(f"/campaigns/{cid}?speed=4.0", headers={"HX-Request": "true"})
        assert _rows(frag.text) == [by_speed[4.0]]
        for bad, named in (("speed=fast", "query.speed"), ("sort=colour", "query.sort")):
            r = c.get(f"/campaigns/{cid}?{bad}")
            assert r.status_code == 422 and named in r.text
