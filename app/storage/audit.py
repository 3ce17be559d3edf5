"""The append-only audit log: who did what, when and from where, as a SHA-256 hash chain.

Each entry's ``sha256`` = SHA-256(``prev_sha256`` ‖ canonical JSON of its id, time, actor,
action, subject, source and detail); the first entry's ``prev_sha256`` is :data:`GENESIS`.
Changing, inserting or deleting an entry breaks the chain from there on
(:func:`verify_chain`). The database refuses UPDATE and DELETE on the table (triggers of
migration 0003). A chain can still be *rewritten whole* by someone who can write the database
file: the chain head (:func:`head`) printed in a PDF or kept elsewhere is the anchor that
catches that.

:func:`append` adds an entry inside the caller's transaction (a run's seal and its entry
commit together); :func:`record` is one entry in its own transaction, retried when a
concurrent writer took the same place in the chain.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy import func, select, text
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.orm import Session

from app.storage.models import AuditRow

GENESIS = "0" * 64
#: PostgreSQL advisory lock key that serialises appends (SQLite serialises writers itself).
_PG_LOCK = 15066_2025


def cli_actor() -> str:
    """The actor of a command run on this machine: ``cli:<login name>``."""
    import getpass

    try:
        return f"cli:{getpass.getuser()}"
    except (KeyError, OSError):
        return "cli:?"


def canonical_json(obj: Any) -> bytes:
    """The bytes a hash is taken over: sorted keys, no spaces, UTF-8 (floats as Python's repr,
    non-JSON values as their string)."""
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=str
    ).encode()


def entry_sha256(prev_sha256: str, payload: Mapping[str, Any]) -> str:
    return hashlib.sha256(prev_sha256.encode() + canonical_json(dict(payload))).hexdigest()


def _payload(row: AuditRow) -> dict[str, Any]:
    return {
        "id": row.id,
        "at": row.at,
        "actor": row.actor,
        "action": row.action,
        "subject": row.subject,
        "source": row.source,
        "detail": row.detail or {},
    }


def head(session: Session) -> AuditRow | None:
    """The newest entry (the chain head), or None."""
    return session.scalar(select(AuditRow).order_by(AuditRow.id.desc()).limit(1))


def append(
    session: Session,
    actor: str,
    action: str,
    subject: str = "",
    source: str = "",
    detail: Mapping[str, Any] | None = None,
    now_s: float | None = None,
) -> AuditRow:
    """Add an entry in the caller's transaction (flushed, not committed)."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _PG_LOCK})
    last = head(session)
    row = AuditRow(
        id=(last.id + 1) if last else 1,
        at=time.time() if now_s is None else float(now_s),
        actor=actor[:200],
        action=action[:100],
        subject=subject[:500],
        source=source[:200],
        detail=dict(detail or {}),
        prev_sha256=last.sha256 if last else GENESIS,
    )
    row.sha256 = entry_sha256(row.prev_sha256, _payload(row))
    session.add(row)
    session.flush()
    return row


def record(session_factory, *args: Any, attempts: int = 5, **kw: Any) -> AuditRow | None:
    """:func:`append` in its own transaction, committed; retried when another writer appended
    first. None when every attempt lost (the caller logs it)."""
    for _ in range(attempts):
        with session_factory() as s:
            try:
                row = append(s, *args, **kw)
                s.commit()
                return row
            except (IntegrityError, OperationalError):
                s.rollback()
                time.sleep(0.01)
    return None


def verify_chain(session: Session) -> tuple[int, list[str]]:
    """(entries checked, problems): every entry's hash and its link to the one before."""
    problems: list[str] = []
    prev = GENESIS
    expected_id = 1
    n = 0
    for row in session.scalars(select(AuditRow).order_by(AuditRow.id)).yield_per(1000):
        n += 1
        if row.id != expected_id:
            problems.append(f"audit entry {row.id}: entries {expected_id}–{row.id - 1} are missing")
        if row.prev_sha256 != prev:
            problems.append(f"audit entry {row.id}: does not follow the entry before it")
        if entry_sha256(row.prev_sha256, _payload(row)) != row.sha256:
            problems.append(f"audit entry {row.id} ({row.action} {row.subject}): altered")
        prev, expected_id = row.sha256, row.id + 1
    return n, problems


def entries_for(session: Session, subjects: Sequence[str], limit: int = 60) -> list[AuditRow]:
    """The newest ``limit`` entries about ``subjects`` (e.g. ``campaign:3``, ``run:12``, or a
    request path), newest first."""
    if not subjects:
        return []
    q = select(AuditRow).where(AuditRow.subject.in_(list(subjects)))
    return list(session.scalars(q.order_by(AuditRow.id.desc()).limit(limit)))


def entries_with_action(
    session: Session, action: str, subjects: Sequence[str], limit: int = 200
) -> list[AuditRow]:
    """The oldest ``limit`` entries of ``action`` about ``subjects`` (e.g. the notes on a
    campaign and its runs), oldest first."""
    if not subjects:
        return []
    q = select(AuditRow).where(AuditRow.action == action, AuditRow.subject.in_(list(subjects)))
    return list(session.scalars(q.order_by(AuditRow.id).limit(limit)))


def failed_sign_ins(session: Session, source: str, since_s: float) -> int:
    """Failed sign-ins (``login.failed``) from ``source`` after ``since_s`` (Unix s) and after
    that source's last successful one: what the sign-in throttle counts, the same for every
    web process of the store."""
    last_ok = session.scalar(
        select(func.max(AuditRow.at)).where(
            AuditRow.action == "login", AuditRow.source == source, AuditRow.at >= since_s
        )
    )
    start = since_s if last_ok is None else max(since_s, float(last_ok))
    n = session.scalar(
        select(func.count())
        .select_from(AuditRow)
        .where(AuditRow.action == "login.failed", AuditRow.source == source, AuditRow.at > start)
    )
    return int(n or 0)
