"""Accounts, roles, API tokens, browser sessions and CSRF (issue #12 item 1)."""

from __future__ import annotations

import re
import time

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select
from typer.testing import CliRunner

from app.cli import app as cli_app
from app.services.accounts import (
    AccountError,
    create_token,
    create_user,
    ensure_admin,
    parse_lifetime,
    revoke_token,
    set_disabled,
)
from app.settings import get_settings
from app.storage.db import upgrade_database
from app.storage.models import ApiTokenRow, UserRow
from app.web.app import create_app
from app.web.auth import LoginThrottle, required_role, safe_next
from tests.auth_helpers import TEST_PASSWORD, make_token

SHORT = {"preset": "custom", "speeds_deg_s": [8.0], "hold_s": 1.0, "repetitions": 1}


@pytest.fixture
def client(web_client: TestClient) -> TestClient:
    return web_client


def _sf(client: TestClient):
    return client.app.state.runtime.session_factory


def _bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def _csrf_of(html: str) -> str:
    m = re.search(r'name="csrf_token" value="([^"]+)"', html)
    assert m, "the page has no CSRF field"
    return m.group(1)


def _login(client: TestClient, name: str, password: str, next: str = "/"):
    page = client.get("/login")
    assert page.status_code == 200
    form = {"username": name, "password": password, "next": next}
    return client.post(
        "/login", data={**form, "csrf_token": _csrf_of(page.text)}, follow_redirects=False
    )


def _api_paths(client: TestClient) -> list[tuple[str, str]]:
    """(method, path with ids filled in) of every /api/v1 operation in the OpenAPI."""
    token = make_token(_sf(client), "admin", "openapi-reader")
    doc = client.get("/openapi.json", headers=_bearer(token)).json()
    out = []
    for path, ops in doc["paths"].items():
        for method in ops:
            out.append((method.upper(), re.sub(r"\{[^}]+\}", "1", path)))
    return out


def test_anonymous_requests_get_401_on_the_api_and_the_login_page_on_pages(client):
    ops = _api_paths(client)
    assert len(ops) > 20
    for method, path in ops:
        r = client.request(method, path)
        if path == "/api/v1/health":
            assert r.status_code == 200
            continue
        assert r.status_code == 401, (method, path, r.status_code)
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.headers["www-authenticate"] == "Bearer"
    assert client.get("/openapi.json").status_code == 401
    for page in ("/campaigns", "/docs", "/redoc", "/runs/1", "/devices"):
        r = client.get(page, follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].startswith("/login?next="), page
    # a form POST without a session is refused, not redirected
    assert client.post("/campaigns", data={"name": "x"}).status_code == 401
    # public: the login page, static files, the vendored plotly
    assert client.get("/login").status_code == 200
    assert client.get("/static/css/app.css").status_code == 200


def test_roles_decide_what_a_token_may_do(client):
    sf = _sf(client)
    viewer, engineer, admin = (make_token(sf, r) for r in ("viewer", "engineer", "admin"))
    assert client.get("/api/v1/campaigns", headers=_bearer(viewer)).status_code == 200
    me = client.get("/api/v1/me", headers=_bearer(viewer)).json()
    assert me["name"] == "test-viewer" and me["role"] == "viewer" and me["via"] == "token"
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "v"}, headers=_bearer(viewer))
    assert r.status_code == 403 and "engineer" in r.json()["detail"]
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "e"}, headers=_bearer(engineer))
    assert r.status_code == 201
    device = {"kind": "sensor", "name": "arm", "backend": "sim"}
    r = client.post("/api/v1/devices", json=device, headers=_bearer(engineer))
    assert r.status_code == 403 and "admin" in r.json()["detail"]
    assert client.post("/api/v1/devices", json=device, headers=_bearer(admin)).status_code == 201
    # a token never acts above its user: a viewer cannot hold an engineer token
    with sf() as s:
        with pytest.raises(AccountError, match="role"):
            create_token(s, "test-viewer", "engineer")


def test_every_state_change_needs_at_least_an_engineer():
    assert required_role("GET", "/api/v1/campaigns") == "viewer"
    assert required_role("GET", "/api/v1/health") is None
    assert required_role("POST", "/api/v1/campaigns") == "engineer"
    assert required_role("POST", "/runs/3/cancel") == "engineer"
    assert required_role("POST", "/api/v1/devices") == "admin"
    assert required_role("POST", "/api/v1/devices/2/calibrations") == "engineer"
    assert required_role("DELETE", "/api/v1/tokens/4") == "admin"
    assert required_role("POST", "/logout") == "viewer"
    assert required_role("POST", "/login") is None


def test_bad_revoked_expired_and_disabled_tokens_are_refused(client):
    sf = _sf(client)
    good = make_token(sf, "engineer", "rig")
    assert client.get("/api/v1/me", headers=_bearer(good)).status_code == 200
    for bad in ("nonsense", good[:-2] + "xx", "dgt_999_" + "a" * 43, ""):
        r = client.get("/api/v1/campaigns", headers=_bearer(bad))
        assert r.status_code == 401 and "header.authorization" in r.json()["detail"], bad
    with sf() as s:
        _, old = create_token(s, "rig", "engineer", 10.0, now_s=time.time() - 100)
    assert client.get("/api/v1/me", headers=_bearer(old)).status_code == 401  # expired
    with sf() as s:
        tid = int(good.split("_")[1])
        revoke_token(s, tid)
    assert client.get("/api/v1/me", headers=_bearer(good)).status_code == 401
    fresh = make_token(sf, "engineer", "rig")
    assert client.get("/api/v1/me", headers=_bearer(fresh)).status_code == 200
    with sf() as s:
        set_disabled(s, "rig")
    assert client.get("/api/v1/me", headers=_bearer(fresh)).status_code == 401
    # what is stored: the token's hash, an argon2id password hash
    with sf() as s:
        rows = list(s.scalars(select(ApiTokenRow)))
        assert rows and all(fresh.split("_", 2)[2] not in r.secret_sha256 for r in rows)
        assert all(len(r.secret_sha256) == 64 for r in rows)
        users = list(s.scalars(select(UserRow)))
        assert all(u.password_hash.startswith("$argon2id$") for u in users)
        assert all(TEST_PASSWORD not in u.password_hash for u in users)


def test_a_browser_session_signs_in_needs_its_csrf_token_and_signs_out(client):
    with _sf(client)() as s:
        create_user(s, "ana", "engineer", TEST_PASSWORD)
    assert _login(client, "ana", "wrong password here").status_code == 401
    r = _login(client, "ana", TEST_PASSWORD, next="/campaigns")
    assert r.status_code == 303 and r.headers["location"] == "/campaigns"
    cookie = r.headers["set-cookie"].lower()
    assert "driftguard_session=" in cookie and "httponly" in cookie and "samesite=lax" in cookie
    page = client.get("/campaigns/new")
    assert page.status_code == 200 and "ana (engineer)" in page.text
    token = _csrf_of(page.text)
    assert f'"X-CSRF-Token": "{token}"' in page.text  # htmx sends it on every request
    # a write from the session without the token: refused, nothing created
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "no-token"})
    assert r.status_code == 403 and r.json()["type"] == "/problems/csrf"
    r = client.post("/api/v1/campaigns", json={**SHORT, "name": "x"}, headers={"X-CSRF-Token": "x"})
    assert r.status_code == 403
    assert client.get("/api/v1/campaigns").json()["total"] == 0
    r = client.post(
        "/api/v1/campaigns", json={**SHORT, "name": "ok"}, headers={"X-CSRF-Token": token}
    )
    assert r.status_code == 201
    me = client.get("/api/v1/me").json()
    assert me["via"] == "session" and me["name"] == "ana"
    # the form field works too (the campaign form)
    r = client.post("/logout", data={"csrf_token": "wrong"}, follow_redirects=False)
    assert r.status_code == 403
    r = client.post("/logout", data={"csrf_token": token}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/login"
    assert client.get("/api/v1/me").status_code == 401


def test_a_one_time_password_must_be_changed_and_a_change_ends_old_sessions(client):
    with _sf(client)() as s:
        otp = ensure_admin(s)
        assert otp and ensure_admin(s) is None  # only on an empty store
    r = _login(client, "admin", otp)
    assert r.status_code == 303 and r.headers["location"] == "/account/password"
    r = client.get("/campaigns", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/account/password"
    assert client.get("/api/v1/campaigns").status_code == 403
    page = client.get("/account/password")
    token = _csrf_of(page.text)
    old_cookie = client.cookies.get("driftguard_session")
    form = {"current": otp, "new": "short", "repeat": "short", "csrf_token": token}
    assert client.post("/account/password", data=form).status_code == 422
    new = "a much longer passphrase"
    form = {"current": otp, "new": new, "repeat": new, "csrf_token": token}
    r = client.post("/account/password", data=form, follow_redirects=False)
    assert r.status_code == 303
    assert client.get("/api/v1/campaigns").status_code == 200
    # the cookie from before the change no longer signs anyone in
    other = TestClient(client.app)
    other.cookies.set("driftguard_session", old_cookie)
    assert other.get("/api/v1/me").status_code == 401
    assert _login(other, "admin", otp).status_code == 401
    assert _login(other, "admin", new).status_code == 303


def test_repeated_failed_sign_ins_are_throttled(client):
    for _ in range(10):
        assert _login(client, "nobody", "not the password").status_code == 401
    assert _login(client, "nobody", "not the password").status_code == 429
    # the count is the audit log's: another web process of the same store (a second app
    # here) refuses the same address too, and a fresh process start does not reset it
    other = create_app(client.app.state.runtime.settings, immediate_queue=True)
    with TestClient(other) as c2:
        assert _login(c2, "nobody", "not the password").status_code == 429
    t = LoginThrottle(limit=2, window_s=10.0)
    t.failed("a", now=0.0)
    t.failed("a", now=1.0)
    assert t.blocked("a", now=2.0) and not t.blocked("b", now=2.0)
    assert not t.blocked("a", now=20.0)


def test_after_sign_in_only_local_paths_are_followed():
    assert safe_next("/campaigns/3?x=1") == "/campaigns/3?x=1"
    for bad in ("//evil.example/", "https://evil.example/", "\\\\evil", "", None):
        assert safe_next(bad) == "/"
    assert parse_lifetime("30d") == 30 * 86400 and parse_lifetime("12h") == 12 * 3600
    with pytest.raises(AccountError, match="expires"):
        parse_lifetime("forever")


def test_cli_adds_users_and_makes_and_revokes_tokens(tmp_path, monkeypatch):
    data = tmp_path / "data"
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(data))
    monkeypatch.delenv("DRIFTGUARD_DATABASE_URL", raising=False)
    runner = CliRunner()
    r = runner.invoke(cli_app, ["user", "add", "rig", "--role", "engineer"])
    assert r.exit_code == 0, r.output
    assert "one-time password" in r.output
    r = runner.invoke(cli_app, ["user", "add", "rig"])
    assert r.exit_code == 2 and "name" in r.output
    r = runner.invoke(cli_app, ["token", "create", "--role", "admin", "--user", "rig"])
    assert r.exit_code == 2 and "role" in r.output  # above the user's role
    r = runner.invoke(
        cli_app, ["token", "create", "--role", "engineer", "--user", "rig", "--expires", "7d"]
    )
    assert r.exit_code == 0, r.output
    token = r.output.strip().splitlines()[-1].split()[-1]
    assert token.startswith("dgt_")
    settings = get_settings(data_dir=data)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        me = c.get("/api/v1/me", headers=_bearer(token)).json()
        assert me == {"name": "rig", "role": "engineer", "via": "token", "token_id": me["token_id"]}
        r = runner.invoke(cli_app, ["token", "list"])
        assert "rig\tengineer" in r.output and token.split("_", 2)[2] not in r.output
        assert runner.invoke(cli_app, ["token", "revoke", str(me["token_id"])]).exit_code == 0
        assert c.get("/api/v1/me", headers=_bearer(token)).status_code == 401
        r = runner.invoke(cli_app, ["user", "disable", "rig"])
        assert r.exit_code == 0 and "disabled" in runner.invoke(cli_app, ["user", "list"]).output


def test_the_openapi_states_the_bearer_scheme_and_the_401_and_403(client):
    token = make_token(_sf(client), "viewer", "doc-reader")
    doc = client.get("/openapi.json", headers=_bearer(token)).json()
    assert doc["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert doc["security"] == [{"bearer": []}]
    ops = doc["paths"]["/api/v1/campaigns"]
    assert {"401", "403"} <= set(ops["get"]["responses"]) and "401" in ops["post"]["responses"]
    health = doc["paths"]["/api/v1/health"]["get"]
    assert health["security"] == [] and "401" not in health["responses"]


def test_changes_beyond_the_rate_limit_get_429_and_reads_go_on(tmp_path):
    from app.web.auth import TokenBucket

    settings = get_settings(data_dir=tmp_path / "rl", write_rate_per_s=0.5, write_burst=2)
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        token = make_token(_sf(c), "engineer", "flood")
        body = {**SHORT, "name": "x", "queue": False}
        codes = [
            c.post("/api/v1/campaigns", json=body, headers=_bearer(token)).status_code
            for _ in range(4)
        ]
        assert codes[:2] == [201, 201] and codes[2:] == [429, 429]
        r = c.post("/api/v1/campaigns", json=body, headers=_bearer(token))
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert "0.5/s" in r.json()["detail"]
        assert c.get("/api/v1/campaigns", headers=_bearer(token)).status_code == 200
        other = make_token(_sf(c), "engineer", "calm")  # another user has its own bucket
        assert c.post("/api/v1/campaigns", json=body, headers=_bearer(other)).status_code == 201
        assert c.get("/api/v1/campaigns", headers=_bearer(token)).json()["total"] == 3
    b = TokenBucket(rate_per_s=2.0, burst=1.0)
    assert b.take("k", now=0.0) == 0.0 and b.take("k", now=0.1) == pytest.approx(0.4)
    assert b.take("k", now=0.6) == 0.0
