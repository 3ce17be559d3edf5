"""Signing a test client in: a user of a role with an API token in the app's own store."""

from __future__ import annotations

from pathlib import Path

from app.services.accounts import AccountError, create_token, create_user

#: The password the helpers give the users they make (≥ 12 characters).
TEST_PASSWORD = "correct horse battery staple"


def make_token(session_factory, role: str = "admin", name: str | None = None) -> str:
    """A user ``name`` (default ``test-<role>``) of ``role`` and a fresh token of it."""
    name = name or f"test-{role}"
    with session_factory() as s:
        try:
            create_user(s, name, role, TEST_PASSWORD)
        except AccountError:
            pass  # made by an earlier call
        _, token = create_token(s, name, role)
    return token


def sign_in(client, role: str = "admin", name: str | None = None) -> str:
    """Make ``client`` (a TestClient of :func:`app.web.app.create_app`) send a bearer token of
    ``role``; returns the token."""
    token = make_token(client.app.state.runtime.session_factory, role, name)
    client.headers["Authorization"] = f"Bearer {token}"
    return token


def token_for_store(database_url: str, role: str = "admin", name: str | None = None) -> str:
    """A token in the store at ``database_url`` (migrated first), for a server started apart."""
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    upgrade_database(database_url)
    engine = make_engine(database_url)
    try:
        return make_token(make_session_factory(engine), role, name)
    finally:
        engine.dispose()


def sqlite_url_of(data_dir: Path) -> str:
    from app.settings import get_settings

    return get_settings(data_dir=data_dir).database_url
