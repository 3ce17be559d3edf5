"""The ``sweeps`` and ``sweep_chunks`` tables: a sweep split into chunk tasks and merged in the
store. Each writing function owns its transaction (:func:`app.storage.repository.transaction`).
Per-run arrays are kept as little-endian float64 bytes, so a merged sweep is the computed one
bit for bit.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from app.storage.errors import NotFoundError
from app.storage.models import SweepChunkRow, SweepRow
from app.storage.repository import _get_row, transaction

__all__ = [
    "claim_merge",
    "create_sweep",
    "fail_sweep",
    "finish_sweep",
    "get_sweep",
    "list_sweeps",
    "load_chunks",
    "put_chunk",
]

_F64 = np.dtype("<f8")


def _pack(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=_F64).tobytes()


def _unpack(b: bytes) -> np.ndarray:
    return np.frombuffer(b, dtype=_F64).copy()


def create_sweep(
    session: Session, spec: dict[str, Any], n_runs: int, chunk_runs: int
) -> tuple[int, list[int]]:
    """A queued sweep and one queued chunk row per ``chunk_runs`` runs: (id, chunk starts)."""
    starts = list(range(0, int(n_runs), int(chunk_runs)))

    def work() -> int:
        row = SweepRow(spec=dict(spec), n_runs=int(n_runs), chunk_runs=int(chunk_runs))
        session.add(row)
        session.flush()
        for a in starts:
            b = min(a + int(chunk_runs), int(n_runs))
            session.add(SweepChunkRow(sweep_id=row.id, start=a, stop=b))
        return row.id

    return transaction(session, work), starts


def get_sweep(session: Session, sweep_id: int) -> dict[str, Any]:
    """The sweep's state: spec, status, chunk counts, summary (None until merged), error."""
    row = _get_row(session, SweepRow, int(sweep_id), "sweep")
    counts = {"queued": 0, "done": 0, "failed": 0}
    for (status,) in session.execute(
        select(SweepChunkRow.status).where(SweepChunkRow.sweep_id == row.id)
    ):
        counts[status] += 1
    return {
        "id": row.id,
        "spec": dict(row.spec),
        "status": row.status,
        "n_runs": row.n_runs,
        "chunk_runs": row.chunk_runs,
        "chunks": counts,
        "workers": sorted(
            {
                w
                for (w,) in session.execute(
                    select(SweepChunkRow.worker).where(SweepChunkRow.sweep_id == row.id)
                )
                if w
            }
        ),
        "summary": None if row.summary is None else dict(row.summary),
        "error": row.error,
        "queued_at": row.queued_at,
        "finished_at": row.finished_at,
    }


def list_sweeps(
    session: Session, *, limit: int = 50, offset: int = 0
) -> tuple[list[dict[str, Any]], int]:
    """Sweeps newest first (as :func:`get_sweep`), and how many there are."""
    total = session.execute(select(func.count()).select_from(SweepRow)).scalar_one()
    ids = session.execute(
        select(SweepRow.id).order_by(SweepRow.id.desc()).limit(limit).offset(offset)
    ).scalars()
    return [get_sweep(session, i) for i in ids.all()], int(total)


def put_chunk(
    session: Session, sweep_id: int, start: int, peak_force_n: np.ndarray, stop_time_s: np.ndarray
) -> bool:
    """Store a computed chunk; True when every chunk of the sweep is now done."""

    def work() -> bool:
        chunk = session.execute(
            select(SweepChunkRow).where(
                SweepChunkRow.sweep_id == int(sweep_id), SweepChunkRow.start == int(start)
            )
        ).scalar_one_or_none()
        if chunk is None:
            raise NotFoundError(f"sweep {sweep_id} has no chunk starting at run {start}")
        if len(peak_force_n) != chunk.stop - chunk.start:
            raise ValueError(
                f"chunk {start} of sweep {sweep_id} has {len(peak_force_n)} runs, "
                f"expected {chunk.stop - chunk.start}"
            )
        chunk.peak_force_n = _pack(peak_force_n)
        chunk.stop_time_s = _pack(stop_time_s)
        chunk.status = "done"
        chunk.worker = f"{socket.gethostname()}:{os.getpid()}"
        chunk.finished_at = time.time()
        session.execute(
            update(SweepRow)
            .where(SweepRow.id == int(sweep_id), SweepRow.status == "queued")
            .values(status="running")
        )
        session.flush()
        left = session.execute(
            select(SweepChunkRow.id).where(
                SweepChunkRow.sweep_id == int(sweep_id), SweepChunkRow.status != "done"
            )
        ).first()
        return left is None

    return transaction(session, work)


def claim_merge(session: Session, sweep_id: int) -> bool:
    """Move the sweep to ``merging`` unless another worker already did: True for the one
    worker that then merges (a conditional update, safe with many workers)."""

    def work() -> bool:
        res = session.execute(
            update(SweepRow)
            .where(SweepRow.id == int(sweep_id), SweepRow.status.in_(("queued", "running")))
            .values(status="merging")
        )
        return res.rowcount == 1

    return transaction(session, work)


def load_chunks(session: Session, sweep_id: int) -> list[tuple[int, dict[str, np.ndarray]]]:
    """Every done chunk as ``(start, {"peak_force_n", "stop_time_s"})``."""
    rows: Sequence[SweepChunkRow] = (
        session.execute(
            select(SweepChunkRow)
            .where(SweepChunkRow.sweep_id == int(sweep_id), SweepChunkRow.status == "done")
            .order_by(SweepChunkRow.start)
        )
        .scalars()
        .all()
    )
    return [
        (r.start, {"peak_force_n": _unpack(r.peak_force_n), "stop_time_s": _unpack(r.stop_time_s)})
        for r in rows
    ]


def finish_sweep(session: Session, sweep_id: int, summary: dict[str, Any]) -> None:
    def work() -> None:
        row = _get_row(session, SweepRow, int(sweep_id), "sweep")
        row.summary = summary
        row.status = "done"
        row.finished_at = time.time()

    transaction(session, work)


def fail_sweep(session: Session, sweep_id: int, error: str, start: int | None = None) -> None:
    """Mark the sweep (and the chunk ``start``, if given) failed with ``error``."""

    def work() -> None:
        row = _get_row(session, SweepRow, int(sweep_id), "sweep")
        row.status = "failed"
        row.error = error
        row.finished_at = time.time()
        if start is not None:
            session.execute(
                update(SweepChunkRow)
                .where(SweepChunkRow.sweep_id == row.id, SweepChunkRow.start == int(start))
                .values(status="failed", error=error, finished_at=time.time())
            )

    transaction(session, work)
