"""The audit log (admins only): newest first, as JSON pages or as CSV."""

from __future__ import annotations

import csv
import io
import json
from typing import Annotated, Any

from fastapi import Query
from fastapi.responses import Response
from sqlalchemy import func, select

from app.storage.models import AuditRow
from app.web.deps import PageDep, SessionDep
from app.web.routing import one_hop_router
from app.web.schemas import PageOut
from app.web.timestamps import AtUtc

router = one_hop_router(tags=["audit"])

ActionQuery = Annotated[
    str | None,
    Query(alias="action", max_length=100, description="only entries whose action starts with this"),
]


class AuditEntryOut(AtUtc):
    """One audit entry; ``sha256`` chains it to ``prev_sha256`` (app.storage.audit)."""

    id: int
    #: Unix seconds
    at: float
    actor: str
    action: str
    subject: str
    source: str
    detail: dict[str, Any]
    prev_sha256: str
    sha256: str


def _query(action: str | None):
    q = select(AuditRow)
    if action:
        q = q.where(AuditRow.action.startswith(action, autoescape=True))
    return q


def _out(r: AuditRow) -> AuditEntryOut:
    return AuditEntryOut(
        id=r.id,
        at=r.at,
        actor=r.actor,
        action=r.action,
        subject=r.subject,
        source=r.source,
        detail=r.detail or {},
        prev_sha256=r.prev_sha256,
        sha256=r.sha256,
    )


@router.get("/audit", response_model=PageOut[AuditEntryOut])
def list_audit(session: SessionDep, page: PageDep, action: ActionQuery = None):
    """Audit entries, newest first (admin)."""
    q = _query(action)
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = session.scalars(
        q.order_by(AuditRow.id.desc()).limit(page.limit).offset(page.offset)
    ).all()
    return PageOut(items=[_out(r) for r in rows], total=total, limit=page.limit, offset=page.offset)


@router.get("/audit.csv", response_class=Response)
def export_audit(session: SessionDep, action: ActionQuery = None) -> Response:
    """The whole audit log (or the entries of one action prefix) as CSV, oldest first."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        [
            "id",
            "at_unix_s",
            "actor",
            "action",
            "subject",
            "source",
            "detail",
            "prev_sha256",
            "sha256",
        ]
    )
    for r in session.scalars(_query(action).order_by(AuditRow.id)).yield_per(1000):
        detail = json.dumps(r.detail or {}, sort_keys=True)
        w.writerow(
            [
                r.id,
                repr(r.at),
                r.actor,
                r.action,
                r.subject,
                r.source,
                detail,
                r.prev_sha256,
                r.sha256,
            ]
        )
    return Response(
        buf.getvalue(),
        media_type="text/csv",
        headers={"Content-Disposition": 'attachment; filename="driftguard-audit.csv"'},
    )
