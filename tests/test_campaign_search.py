"""Campaign search (#14 item 2): by name, device and creation date, the same on the list page
and ``GET /api/v1/campaigns``; a value the search cannot follow is a 422 naming it."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import update

from app.storage import repository as repo
from app.storage.models import CampaignRow
from app.web.search import CampaignSearch, SearchError
from tests.auth_helpers import sign_in

DAY = 86400.0
#: 2026-12-01 00:00 UTC
T0 = dt.datetime(2026, 12, 1, tzinfo=dt.UTC).timestamp()


@pytest.fixture
def client(web_client):
    sign_in(web_client)
    return web_client


@pytest.fixture
def seeded(client):
    """Four campaigns: names, devices and creation days (UTC) chosen to tell searches apart."""
    factory = client.app.state.runtime.session_factory
    with factory() as s:
        r1 = repo.create_device(s, kind="robot", name="cell A", backend="sim", serial="a")
        r2 = repo.create_device(s, kind="robot", name="cell B", backend="sim", serial="b")
        sensor = repo.create_device(s, kind="sensor", name="arm 2", backend="sim", serial="c")
        made = [
            ("Forearm 50%_run", r1.id, None, T0 + 0.5 * DAY),  # Dec 1
            ("forearm weekly", r2.id, sensor.id, T0 + 1.2 * DAY),  # Dec 2
            ("Hand check", r1.id, sensor.id, T0 + 2.9 * DAY),  # Dec 3, late
            ("hand check 2", None, None, T0 + 10 * DAY),  # Dec 11
        ]
        ids = []
        for name, robot, sens, created in made:
            c = repo.create_campaign(
                s, name=name, config={}, robot_device_id=robot, sensor_device_id=sens
            )
            # a campaign's creation time is set by the store; these were "made" on other days
            s.execute(update(CampaignRow).where(CampaignRow.id == c.id).values(created_at=created))
            s.commit()
            ids.append(c.id)
    return ids, (r1.id, r2.id, sensor.id)


def _api(client, **query) -> list[int]:
    r = client.get("/api/v1/campaigns", params=query)
    assert r.status_code == 200, r.text
    return [c["id"] for c in r.json()["items"]]


def test_search_by_name_device_and_day(client, seeded):
    (a, b, c, d), (r1, r2, sensor) = seeded
    assert _api(client, q="FOREARM") == [b, a]  # case-insensitive, newest first
    assert _api(client, q="50%_") == [a]  # taken literally, not as wildcards
    assert _api(client, q="%") == [a]
    assert _api(client, device_id=r1) == [c, a]
    assert _api(client, device_id=sensor) == [c, b]  # robot or sensor
    assert _api(client, created_from="2026-12-02", created_to="2026-12-03") == [c, b]
    assert _api(client, created_to="2026-12-01") == [a]  # the last day is included
    assert _api(client, q="hand", created_from="2026-12-04") == [d]
    assert _api(client, q="hand", device_id=r2) == []


def test_the_list_page_searches_the_same_and_keeps_the_search_in_its_links(client, seeded):
    (a, b, c, d), (r1, _r2, _s) = seeded
    page = client.get("/campaigns", params={"q": "check", "device_id": str(r1)})
    assert page.status_code == 200
    assert f'href="/campaigns/{c}"' in page.text
    for other in (a, b, d):
        assert f'href="/campaigns/{other}"' not in page.text
    assert 'id="campaign-search"' in page.text and 'value="check"' in page.text
    assert "1 campaign." in page.text


@pytest.mark.parametrize(
    ("query", "field"),
    [
        ({"created_from": "2026-13-01"}, "created_from"),
        ({"created_from": "2026-12-05", "created_to": "2026-12-01"}, "created_to"),
        ({"device_id": "zero"}, "device_id"),
        ({"q": "x" * 201}, "q"),
    ],
)
def test_a_search_that_cannot_be_followed_is_a_422_naming_it(client, seeded, query, field):
    api = client.get("/api/v1/campaigns", params=query)
    assert api.status_code == 422 and field in api.json()["detail"], api.text
    page = client.get("/campaigns", params=query)
    assert page.status_code == 422 and f"query.{field}" in page.text


def test_search_days_are_utc_and_inclusive():
    s = CampaignSearch(created_from=dt.date(2026, 12, 2), created_to=dt.date(2026, 12, 2))
    kw = s.repo_kwargs()
    assert kw["created_from_s"] == T0 + DAY and kw["created_before_s"] == T0 + 2 * DAY
    assert s.query() == "created_from=2026-12-02&created_to=2026-12-02"
    with pytest.raises(SearchError, match=r"query\.created_to"):
        CampaignSearch(created_from=dt.date(2026, 12, 2), created_to=dt.date(2026, 12, 1))
