"""The ``analyses`` table: background analyses of stored campaigns and runs (the sim-vs-real
mismatch first), one row per kind and subject.

Each writing function owns its transaction (as in :mod:`app.storage.repository`). The subject
must exist: :func:`put` raises NotFoundError for an unknown campaign or run. The overlay is
kept as zlib-compressed JSON (:func:`pack_overlay`), read back as JSON by :func:`get`.
"""

from __future__ import annotations

import json
import time
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.storage.models import (
    ANALYSIS_STATUSES,
    ANALYSIS_SUBJECTS,
    AnalysisRow,
    CampaignRow,
    RunRow,
)
from app.storage.records import Analysis
from app.storage.repository import _get_row, _write

__all__ = ["artefact", "get", "pack_overlay", "put", "unfinished", "unpack_overlay"]

_UNSET: Any = object()


def pack_overlay(value: Any) -> bytes | None:
    """JSON → zlib-compressed UTF-8 bytes (``None`` stays ``None``)."""
    if value is None:
        return None
    return zlib.compress(json.dumps(value, separators=(",", ":")).encode(), 6)


def unpack_overlay(blob: bytes | None) -> Any:
    """The inverse of :func:`pack_overlay`."""
    return None if blob is None else json.loads(zlib.decompress(blob))


def _record(row: AnalysisRow) -> Analysis:
    return Analysis(
        id=row.id,
        kind=row.kind,
        subject_kind=row.subject_kind,
        subject_id=row.subject_id,
        status=row.status,
        parameters=dict(row.parameters or {}),
        result=None if row.result is None else dict(row.result),
        overlay=unpack_overlay(row.overlay),
        error=row.error,
        queued_at=row.queued_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
    )


def _check(subject_kind: str, status: str | None = None) -> None:
    if subject_kind not in ANALYSIS_SUBJECTS:
        raise ValueError(f"subject_kind must be one of {ANALYSIS_SUBJECTS}, got {subject_kind!r}")
    if status is not None and status not in ANALYSIS_STATUSES:
        raise ValueError(f"status must be one of {ANALYSIS_STATUSES}, got {status!r}")


def _row(session: Session, kind: str, subject_kind: str, subject_id: int) -> AnalysisRow | None:
    return session.scalars(
        select(AnalysisRow).where(
            AnalysisRow.kind == kind,
            AnalysisRow.subject_kind == subject_kind,
            AnalysisRow.subject_id == subject_id,
        )
    ).one_or_none()


def get(session: Session, kind: str, subject_kind: str, subject_id: int) -> Analysis | None:
    """The ``kind`` analysis of campaign/run ``subject_id``, or ``None`` if never asked for."""
    _check(subject_kind)
    row = _row(session, kind, subject_kind, int(subject_id))
    return None if row is None else _record(row)


def put(
    session: Session,
    kind: str,
    subject_kind: str,
    subject_id: int,
    *,
    status: str,
    parameters: Mapping[str, Any] | None = _UNSET,
    result: Mapping[str, Any] | None = _UNSET,
    overlay: Any = _UNSET,
    artefact: bytes | None = _UNSET,
    error: str | None = _UNSET,
    queued_at: float | None = _UNSET,
    started_at: float | None = _UNSET,
    finished_at: float | None = _UNSET,
) -> Analysis:
    """Create or update the ``kind`` analysis of a campaign/run: ``status`` and every field
    given (fields not given keep their value; a new row starts queued now, empty). One
    transaction. NotFoundError for an unknown subject; ValueError for a status or subject
    kind outside the CHECK constraint's list."""
    _check(subject_kind, status)

    def work() -> Analysis:
        model = CampaignRow if subject_kind == "campaign" else RunRow
        _get_row(session, model, int(subject_id), subject_kind)
        row = _row(session, kind, subject_kind, int(subject_id))
        if row is None:
            row = AnalysisRow(
                kind=kind,
                subject_kind=subject_kind,
                subject_id=int(subject_id),
                parameters={},
                queued_at=time.time(),
            )
            session.add(row)
        row.status = status
        if parameters is not _UNSET:
            row.parameters = dict(parameters or {})
        if result is not _UNSET:
            row.result = None if result is None else dict(result)
        if overlay is not _UNSET:
            row.overlay = pack_overlay(overlay)
        if artefact is not _UNSET:
            row.artefact = artefact
        if error is not _UNSET:
            row.error = error
        for name, value in (
            ("queued_at", queued_at),
            ("started_at", started_at),
            ("finished_at", finished_at),
        ):
            if value is not _UNSET:
                setattr(row, name, value)
        session.flush()
        return _record(row)

    return _write(session, work)


def artefact(session: Session, kind: str, subject_kind: str, subject_id: int) -> bytes | None:
    """The stored binary output of the ``kind`` analysis of a campaign/run (``None``: none)."""
    _check(subject_kind)
    row = _row(session, kind, subject_kind, int(subject_id))
    return None if row is None else row.artefact


def unfinished(session: Session, kinds: Sequence[str] | None = None) -> list[Analysis]:
    """Every analysis ``queued`` or ``running`` (of ``kinds``), oldest first."""
    q = select(AnalysisRow).where(AnalysisRow.status.in_(("queued", "running")))
    if kinds is not None:
        q = q.where(AnalysisRow.kind.in_(list(kinds)))
    return [_record(r) for r in session.scalars(q.order_by(AnalysisRow.id))]
