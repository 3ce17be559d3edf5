"""``driftguard user …`` and ``driftguard token …``: accounts and API tokens on the configured
store (:mod:`app.services.accounts`). Errors exit 2 naming the field.

``token create`` prints the token as the last word of its last line (shown once; only its
hash is stored), so a rig can take it with ``| tail -1 | awk '{print $NF}'``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import typer

user_cli = typer.Typer(help="User accounts (roles: viewer, engineer, admin).", no_args_is_help=True)
token_cli = typer.Typer(help="Bearer API tokens for rigs and scripts.", no_args_is_help=True)


@contextmanager
def _accounts() -> Iterator[object]:
    from app.services.accounts import AccountError
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    settings = get_settings()
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session:
            yield session
    except AccountError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    finally:
        engine.dispose()


def _audit(session, action: str, subject: str, detail: dict | None = None) -> None:
    from app.storage import audit

    audit.append(session, audit.cli_actor(), action, subject, "cli", detail or {})
    session.commit()


def _read_password(from_stdin: bool) -> str | None:
    if not from_stdin:
        return None
    line = sys.stdin.readline()
    return line.rstrip("\r\n")


@user_cli.command("add")
def user_add(
    name: Annotated[str, typer.Argument(help="User name.")],
    role: Annotated[str, typer.Option("--role", help="viewer, engineer or admin.")] = "viewer",
    password_stdin: Annotated[
        bool,
        typer.Option("--password-stdin", help="Read the password from the first stdin line."),
    ] = False,
) -> None:
    """Add a user; without --password-stdin a one-time password is printed (changed at the
    first sign-in)."""
    from app.services.accounts import create_user

    with _accounts() as s:
        row, generated = create_user(s, name, role, _read_password(password_stdin))
        _audit(s, "user.added", f"user:{name}", {"role": role})
        typer.echo(f"user {row.id} {row.name}: role {row.role}")
        if generated:
            typer.echo(f"one-time password (shown once, change at first sign-in): {generated}")


@user_cli.command("list")
def user_list() -> None:
    """Every user with role and state."""
    from app.services.accounts import list_users

    with _accounts() as s:
        for u in list_users(s):
            state = "disabled" if u.disabled else "active"
            if u.password_expired and not u.disabled:
                state = "password expired"
            typer.echo(f"{u.id}\t{u.name}\t{u.role}\t{state}")


@user_cli.command("disable")
def user_disable(name: Annotated[str, typer.Argument(help="User name.")]) -> None:
    """Disable a user: its sessions and tokens stop working at once."""
    from app.services.accounts import set_disabled

    with _accounts() as s:
        set_disabled(s, name, True)
        _audit(s, "user.disabled", f"user:{name}")
        typer.echo(f"user {name}: disabled")


@user_cli.command("enable")
def user_enable(name: Annotated[str, typer.Argument(help="User name.")]) -> None:
    """Enable a disabled user again."""
    from app.services.accounts import set_disabled

    with _accounts() as s:
        set_disabled(s, name, False)
        _audit(s, "user.enabled", f"user:{name}")
        typer.echo(f"user {name}: enabled")


@user_cli.command("reset-password")
def user_reset_password(name: Annotated[str, typer.Argument(help="User name.")]) -> None:
    """Set a new one-time password (printed once) and end the user's browser sessions."""
    from app.services.accounts import reset_password

    with _accounts() as s:
        pw = reset_password(s, name)
        _audit(s, "user.password_reset", f"user:{name}")
        typer.echo(f"one-time password for {name} (shown once): {pw}")


@token_cli.command("create")
def token_create(
    role: Annotated[str, typer.Option("--role", help="viewer, engineer or admin.")],
    user: Annotated[str, typer.Option("--user", help="The token's user.")] = "admin",
    expires: Annotated[
        str, typer.Option("--expires", help="Lifetime: 30d, 12h, 2w … (at most 730d).")
    ] = "90d",
    name: Annotated[str, typer.Option("--name", help="What the token is for.")] = "",
) -> None:
    """Create an API token; the token is the last word of the last line (shown once)."""
    from app.services.accounts import create_token, parse_lifetime

    with _accounts() as s:
        row, token = create_token(s, user, role, parse_lifetime(expires), name=name)
        _audit(s, "token.created", f"token:{row.id}", {"user": user, "role": role})
        until = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(row.expires_at))
        typer.echo(f"token {row.id} for {user}: role {row.role}, expires {until}")
        typer.echo(f"token: {token}")


@token_cli.command("revoke")
def token_revoke(token_id: Annotated[int, typer.Argument(help="Token id.", min=1)]) -> None:
    """Revoke a token (it stops working at once)."""
    from app.services.accounts import revoke_token

    with _accounts() as s:
        revoke_token(s, token_id)
        _audit(s, "token.revoked", f"token:{token_id}")
        typer.echo(f"token {token_id}: revoked")


@token_cli.command("list")
def token_list() -> None:
    """Every token (never its secret): id, user, role, expiry, state."""
    from app.services.accounts import list_tokens

    now = time.time()
    with _accounts() as s:
        for t, user in list_tokens(s):
            state = "revoked" if t.revoked_at else ("expired" if t.expires_at <= now else "active")
            until = time.strftime("%Y-%m-%d", time.gmtime(t.expires_at))
            typer.echo(f"{t.id}\t{user}\t{t.role}\t{until}\t{state}\t{t.name}")


def register(app: typer.Typer) -> None:
    app.add_typer(user_cli, name="user")
    app.add_typer(token_cli, name="token")
