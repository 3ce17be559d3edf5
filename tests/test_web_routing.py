"""The request path's cost-cutting keeps behaviour: one thread-pool hop per synchronous
route, dependencies on the event loop, and who-is-asking answered from a cache only while the
database is unchanged (app.web.routing, app.web.deps, app.web.auth.PrincipalCache)."""

from __future__ import annotations

import threading
import time

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import BaseModel
from sqlalchemy import event

from app.services.accounts import create_token, revoke_token, set_disabled
from app.web.auth import AuthMiddleware
from app.web.deps import CurrentUser
from app.web.routing import OneHopRoute, in_one_hop, one_hop_router
from tests.auth_helpers import make_token


class Out(BaseModel):
    n: int
    thread: str


def test_a_sync_endpoint_runs_once_off_the_loop_and_its_response_is_still_validated() -> None:
    calls: list[str] = []
    router = one_hop_router()

    @router.get("/n/{n}", response_model=Out)
    def get_n(n: int, user: CurrentUser) -> Out:
        calls.append(threading.current_thread().name)
        return Out(n=n * 2, thread=threading.current_thread().name)

    @router.get("/bad", response_model=Out)
    def bad() -> dict:
        return {"n": "not a number", "thread": "x"}

    app = FastAPI()
    app.include_router(router)
    assert all(isinstance(r, OneHopRoute) for r in router.routes)
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/n/21")
        assert r.status_code == 200 and r.json()["n"] == 42
        assert len(calls) == 1 and calls[0] != threading.main_thread().name
        assert c.get("/n/x").status_code == 422  # parameters validated as before
        assert c.get("/bad").status_code == 500  # a wrong response is still refused
    # the parameters FastAPI sees are the endpoint's own, annotations resolved
    schema = app.openapi()["paths"]["/n/{n}"]["get"]
    assert [p["name"] for p in schema["parameters"]] == ["n"]
    assert schema["parameters"][0]["schema"]["type"] == "integer"


def test_a_coroutine_endpoint_is_left_as_it_is() -> None:
    async def endpoint() -> int:
        return 1

    assert in_one_hop(endpoint) is endpoint


@pytest.fixture
def client(web_client: TestClient) -> TestClient:
    return web_client


def _count_token_queries(client: TestClient) -> list[str]:
    """SQL that the event loop's own connection runs (the principal look-ups)."""
    seen: list[str] = []
    engine = client.app.state.runtime.loop_session_factory.kw["bind"]
    event.listen(
        engine,
        "before_cursor_execute",
        lambda _c, _cur, stmt, *_a: seen.append(stmt) if "api_tokens" in stmt else None,
    )
    return seen


def test_a_token_is_looked_up_once_while_nothing_changes_and_again_after_any_commit(client):
    sf = client.app.state.runtime.session_factory
    token = make_token(sf, "engineer", "rig")
    auth = {"Authorization": f"Bearer {token}"}
    seen = _count_token_queries(client)
    assert client.get("/api/v1/me", headers=auth).status_code == 200
    assert len(seen) == 1  # and its first use was written ("last used"): a commit
    seen.clear()
    for _ in range(5):
        assert client.get("/api/v1/me", headers=auth).status_code == 200
    assert len(seen) == 1  # looked up again after that write, then cached
    with sf() as s:  # any commit by another connection empties the cache
        create_token(s, "rig", "viewer")
    assert client.get("/api/v1/me", headers=auth).status_code == 200
    assert len(seen) == 2


def test_revoking_or_disabling_acts_on_the_very_next_request_despite_the_cache(client):
    sf = client.app.state.runtime.session_factory
    token = make_token(sf, "engineer", "rig")
    auth = {"Authorization": f"Bearer {token}"}
    for _ in range(3):
        assert client.get("/api/v1/me", headers=auth).status_code == 200
    with sf() as s:
        revoke_token(s, int(token.split("_")[1]))
    assert client.get("/api/v1/me", headers=auth).status_code == 401
    other = make_token(sf, "engineer", "rig")
    auth = {"Authorization": f"Bearer {other}"}
    assert client.get("/api/v1/me", headers=auth).status_code == 200
    with sf() as s:
        set_disabled(s, "rig")
    assert client.get("/api/v1/me", headers=auth).status_code == 401


def test_a_cached_token_still_expires_on_time(client):
    sf = client.app.state.runtime.session_factory
    make_token(sf, "engineer", "rig")
    with sf() as s:
        _, token = create_token(s, "rig", "engineer", 1.5)  # valid 1.5 s
    auth = {"Authorization": f"Bearer {token}"}
    assert client.get("/api/v1/me", headers=auth).status_code == 200
    assert client.get("/api/v1/me", headers=auth).status_code == 200  # from the cache
    time.sleep(1.6)
    assert client.get("/api/v1/me", headers=auth).status_code == 401


def test_a_broken_loop_connection_is_reopened_and_the_request_still_answered(client, monkeypatch):
    """The event loop's own connection fails (a database restart): that request is answered
    through the routes' pool, the loop's connection is dropped and the next read opens a new
    one; the data_version check of the cache fails safe (no cache) the same way."""
    from sqlalchemy.exc import OperationalError

    import app.web.auth as auth_mod

    sf = client.app.state.runtime.session_factory
    token = make_token(sf, "engineer", "rig")
    auth = {"Authorization": f"Bearer {token}"}
    assert client.get("/api/v1/me", headers=auth).status_code == 200
    with sf() as s:  # a commit elsewhere: the next request reads the database again
        create_token(s, "rig", "viewer")
    engine = client.app.state.runtime.loop_session_factory.kw["bind"]
    real, calls = auth_mod.check_token, []

    def flaky(session, *args):
        calls.append(session.get_bind() is engine)
        if len(calls) == 1:
            raise OperationalError("SELECT …", {}, Exception("server closed the connection"))
        return real(session, *args)

    monkeypatch.setattr(auth_mod, "check_token", flaky)
    disposed = []
    monkeypatch.setattr(engine, "dispose", lambda *a, **k: disposed.append(1))
    assert client.get("/api/v1/me", headers=auth).status_code == 200
    assert calls == [True, False] and disposed == [1]  # loop failed → answered via the pool
    monkeypatch.setattr(auth_mod, "check_token", real)

    class Broken:
        def connect(self):
            raise OperationalError("PRAGMA data_version", {}, Exception("gone"))

        def dispose(self):
            disposed.append(2)

    mw = _auth_middleware(client)
    monkeypatch.setattr(mw.cache, "_engine", Broken())
    assert client.get("/api/v1/me", headers=auth).status_code == 200  # looked up, not cached
    assert 2 in disposed and mw.cache._version is None


def _auth_middleware(client):
    """The app's AuthMiddleware instance (built on the first request)."""
    app = client.app.middleware_stack
    while app is not None and not isinstance(app, AuthMiddleware):
        app = getattr(app, "app", None)
    assert app is not None
    return app
