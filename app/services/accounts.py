"""Accounts: users, roles, passwords and API tokens (one transaction per use case).

- **Roles** (:data:`ROLES`, least to most privileged): ``viewer`` reads; ``engineer`` also
  queues, cancels and stops runs, uploads bundles and calibrations, trains models and runs
  analyses; ``admin`` also registers devices and manages users and tokens.
- **Passwords** are stored as argon2id hashes (``pwdlib``'s recommended parameters); a
  generated one is *expired*: the sign-in that uses it must set a new one.
- **API tokens** read ``dgt_<id>_<secret>``; only the SHA-256 of the secret is stored (the
  secret has 256 random bits, so a fast hash is enough and lookups stay cheap). Every token
  has a role no higher than its user's, expires, and can be revoked; a disabled user's tokens
  stop working at once.

Each function takes a :class:`~sqlalchemy.orm.Session` and commits its own change; errors are
:class:`AccountError` naming the field that is wrong.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import time
from dataclasses import dataclass

from pwdlib import PasswordHash
from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.storage import audit
from app.storage.models import ROLES, ApiTokenRow, UserRow

#: Token lifetime when none is given, s (90 days); the longest allowed (2 years).
DEFAULT_TOKEN_LIFETIME_S = 90 * 86400.0
MAX_TOKEN_LIFETIME_S = 730 * 86400.0
MIN_PASSWORD_LENGTH = 12
TOKEN_PREFIX = "dgt_"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,63}$")
_TOKEN = re.compile(r"^dgt_([0-9]{1,12})_([A-Za-z0-9_-]{20,100})$")

_hasher: PasswordHash | None = None


def _password_hasher() -> PasswordHash:
    global _hasher
    if _hasher is None:
        _hasher = PasswordHash.recommended()
    return _hasher


class AccountError(ValueError):
    """A refused account operation; ``field`` names what is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


@dataclass(frozen=True)
class Principal:
    """Who is asking, as authenticated: the user, the role acted with and how."""

    user_id: int
    name: str
    role: str
    #: ``"session"`` (browser cookie) or ``"token"`` (bearer API token).
    via: str
    token_id: int | None = None
    password_expired: bool = False
    #: When the credential stops being valid by itself (a token's expiry, Unix s; None: never).
    valid_until_s: float | None = None

    def allows(self, role: str) -> bool:
        """Whether this principal's role reaches ``role``."""
        return role_rank(self.role) >= role_rank(role)


def role_rank(role: str) -> int:
    """0 (viewer) … 2 (admin); AccountError for an unknown role."""
    try:
        return ROLES.index(role)
    except ValueError:
        raise AccountError("role", f"{role!r} is not one of {', '.join(ROLES)}") from None


def hash_password(password: str) -> str:
    return _password_hasher().hash(password)


def generate_password() -> str:
    """A random password (≈ 120 bits) for a new or reset account."""
    return secrets.token_urlsafe(15)


def _check_password(password: str) -> None:
    if len(password) < MIN_PASSWORD_LENGTH:
        raise AccountError("password", f"must be at least {MIN_PASSWORD_LENGTH} characters")
    if len(password) > 1024:
        raise AccountError("password", "must be at most 1024 characters")


def count_users(session: Session) -> int:
    return int(session.scalar(select(func.count()).select_from(UserRow)) or 0)


def get_user(session: Session, name: str) -> UserRow:
    row = session.scalar(select(UserRow).where(UserRow.name == name))
    if row is None:
        raise AccountError("user", f"no user named {name!r}")
    return row


def create_user(
    session: Session, name: str, role: str, password: str | None = None
) -> tuple[UserRow, str | None]:
    """Add a user; without ``password`` a generated, expired one is set and returned (shown
    once). Returns (row, generated password or None)."""
    if not _NAME.match(name):
        raise AccountError(
            "name", "1–64 letters, digits or . _ @ -, starting with a letter or digit"
        )
    role_rank(role)
    generated = None
    if password is None:
        password = generated = generate_password()
    else:
        _check_password(password)
    row = UserRow(
        name=name,
        role=role,
        password_hash=hash_password(password),
        password_expired=generated is not None,
        disabled=False,
        session_version=1,
    )
    session.add(row)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise AccountError("name", f"a user named {name!r} exists") from None
    return row, generated


def ensure_admin(session: Session, password: str | None = None) -> str | None:
    """On a store without users, create ``admin`` (with ``password``, or a generated one-time
    password that is returned to be printed once). None when users exist."""
    if count_users(session) > 0:
        return None
    _, generated = create_user(session, "admin", "admin", password)
    detail = {"role": "admin", "first_start": True, "one_time_password": generated is not None}
    audit.append(session, "system", "user.added", "user:admin", "serve", detail)
    session.commit()
    return generated


def authenticate(session: Session, name: str, password: str) -> UserRow | None:
    """The active user whose name and password match, else None (same cost either way)."""
    row = session.scalar(select(UserRow).where(UserRow.name == name))
    hasher = _password_hasher()
    if row is None:
        hasher.verify(password, _dummy_hash())  # no timing oracle on user names
        return None
    ok, new_hash = hasher.verify_and_update(password, row.password_hash)
    if not ok or row.disabled:
        return None
    if new_hash is not None:
        row.password_hash = new_hash
        session.commit()
    return row


_DUMMY: str | None = None


def _dummy_hash() -> str:
    global _DUMMY
    if _DUMMY is None:
        _DUMMY = hash_password(secrets.token_urlsafe(16))
    return _DUMMY


def set_password(session: Session, name: str, password: str) -> UserRow:
    """A new password (not expired); older browser sessions of the user end."""
    _check_password(password)
    row = get_user(session, name)
    row.password_hash = hash_password(password)
    row.password_expired = False
    row.session_version += 1
    session.commit()
    return row


def reset_password(session: Session, name: str) -> str:
    """A generated, expired password (returned, shown once); sessions of the user end."""
    row = get_user(session, name)
    password = generate_password()
    row.password_hash = hash_password(password)
    row.password_expired = True
    row.session_version += 1
    session.commit()
    return password


def set_disabled(session: Session, name: str, disabled: bool = True) -> UserRow:
    """Disable (or enable) a user: sessions and tokens stop working at once. The last active
    admin cannot be disabled."""
    row = get_user(session, name)
    if disabled and row.role == "admin" and not row.disabled:
        admins = session.scalar(
            select(func.count())
            .select_from(UserRow)
            .where(UserRow.role == "admin", UserRow.disabled.is_(False))
        )
        if (admins or 0) <= 1:
            raise AccountError("user", f"{name!r} is the last active admin")
    row.disabled = disabled
    row.session_version += 1
    session.commit()
    return row


def list_users(session: Session) -> list[UserRow]:
    return list(session.scalars(select(UserRow).order_by(UserRow.id)))


# --------------------------------------------------------------------------------------------
def create_token(
    session: Session,
    user: str,
    role: str,
    lifetime_s: float = DEFAULT_TOKEN_LIFETIME_S,
    name: str = "",
    now_s: float | None = None,
) -> tuple[ApiTokenRow, str]:
    """A new API token for ``user`` acting as ``role`` (≤ the user's); returns (row, token).
    The token is not stored: show it once."""
    row_user = get_user(session, user)
    if row_user.disabled:
        raise AccountError("user", f"{user!r} is disabled")
    if role_rank(role) > role_rank(row_user.role):
        raise AccountError("role", f"{role!r} is above {user!r}'s role {row_user.role!r}")
    if not 0 < lifetime_s <= MAX_TOKEN_LIFETIME_S:
        raise AccountError(
            "expires", f"the lifetime must be above 0 and at most {MAX_TOKEN_LIFETIME_S:.0f} s"
        )
    now = time.time() if now_s is None else now_s
    secret = secrets.token_urlsafe(32)
    row = ApiTokenRow(
        user_id=row_user.id,
        name=name[:200],
        role=role,
        secret_sha256=_sha256(secret),
        created_at=now,
        expires_at=now + lifetime_s,
    )
    session.add(row)
    session.commit()
    return row, f"{TOKEN_PREFIX}{row.id}_{secret}"


def _sha256(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


#: A token's ``last_used_at`` is written at most this often (s).
TOUCH_EVERY_S = 60.0


def verify_token(session: Session, token: str, now_s: float | None = None) -> Principal | None:
    """The principal a bearer token stands for, or None (malformed, unknown, wrong secret,
    revoked, expired, or its user disabled); notes the token's use (at most one write a
    minute per token)."""
    now = time.time() if now_s is None else now_s
    principal, stale = check_token(session, token, now)
    if principal is not None and stale:
        touch_token(session, principal.token_id, now)
    return principal


def check_token(session: Session, token: str, now_s: float) -> tuple[Principal | None, bool]:
    """:func:`verify_token` without the write: the principal (or None) and whether the
    token's ``last_used_at`` is more than a minute old (then :func:`touch_token`).

    Checked against the database on every request (a revocation or a disable acts on the very
    next request, from any process), in one Core query over the token and its user (the ORM's
    two loads cost more than most routes' own work under load); a read only, so the web layer
    may run it on the event loop (SQLite in WAL mode: a reader never waits on a writer)."""
    m = _TOKEN.match(token)
    if m is None:
        return None, False
    t, u = ApiTokenRow.__table__.c, UserRow.__table__.c
    row = session.execute(
        select(
            t.id,
            t.secret_sha256,
            t.role,
            t.expires_at,
            t.revoked_at,
            t.last_used_at,
            u.id.label("user_id"),
            u.name,
            u.role.label("user_role"),
            u.disabled,
        )
        .join_from(ApiTokenRow.__table__, UserRow.__table__, t.user_id == u.id)
        .where(t.id == int(m.group(1)))
    ).first()
    if row is None or not hmac.compare_digest(row.secret_sha256, _sha256(m.group(2))):
        return None, False
    if row.revoked_at is not None or row.expires_at <= now_s or row.disabled:
        return None, False
    # a token never acts above its user's present role
    role = ROLES[min(role_rank(row.role), role_rank(row.user_role))]
    stale = row.last_used_at is None or now_s - row.last_used_at > TOUCH_EVERY_S
    p = Principal(
        user_id=row.user_id,
        name=row.name,
        role=role,
        via="token",
        token_id=row.id,
        valid_until_s=row.expires_at,
    )
    return p, stale


def touch_token(session: Session, token_id: int | None, now_s: float) -> None:
    """Set a token's ``last_used_at`` (a write: the web layer runs it off the event loop)."""
    t = ApiTokenRow.__table__.c
    session.execute(
        update(ApiTokenRow.__table__).where(t.id == token_id).values(last_used_at=now_s)
    )
    session.commit()


def session_principal(session: Session, user_id: int, version: int) -> Principal | None:
    """The principal of a browser session cookie (user id + session version), or None."""
    user = session.get(UserRow, user_id)
    if user is None or user.disabled or user.session_version != version:
        return None
    return Principal(
        user_id=user.id,
        name=user.name,
        role=user.role,
        via="session",
        password_expired=user.password_expired,
    )


def revoke_token(session: Session, token_id: int) -> ApiTokenRow:
    row = session.get(ApiTokenRow, token_id)
    if row is None:
        raise AccountError("token", f"no token {token_id}")
    if row.revoked_at is None:
        row.revoked_at = time.time()
        session.commit()
    return row


def list_tokens(session: Session) -> list[tuple[ApiTokenRow, str]]:
    """Every token with its user's name (newest first)."""
    rows = session.execute(
        select(ApiTokenRow, UserRow.name)
        .join(UserRow, UserRow.id == ApiTokenRow.user_id)
        .order_by(ApiTokenRow.id.desc())
    )
    return [(t, n) for t, n in rows]


_LIFETIME = re.compile(r"^\s*([0-9]+(?:\.[0-9]+)?)\s*([smhdw]?)\s*$")
_UNIT_S = {"": 86400.0, "s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0, "w": 7 * 86400.0}


def parse_lifetime(text: str) -> float:
    """``"30d"``, ``"12h"``, ``"2w"``, ``"90"`` (days) → seconds; AccountError otherwise."""
    m = _LIFETIME.match(text)
    if m is None:
        raise AccountError("expires", f"{text!r}: write a number with s, m, h, d or w, e.g. 30d")
    return float(m.group(1)) * _UNIT_S[m.group(2)]
