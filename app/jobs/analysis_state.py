"""A campaign's background analyses (the headline D* ``"headline"``, the twin breach search
``"breach"``) as rows of the ``analyses`` table (:mod:`app.storage.analyses`), read and written
as the state dicts their jobs and pages use::

    {"status": "queued" | "running" | "done" | "failed", ...their own keys..., "error": ...}

The status is the row's (CHECK-constrained) status, ``error`` its error column, everything else
its result JSON; a campaign with no row reads ``{"status": "not computed"}``. The row's times
are set on each transition (queued, started, finished). Until migration 0004 these states lived
in ``campaign.config[kind]``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from sqlalchemy.orm import Session

from app.storage import analyses

NOT_COMPUTED = {"status": "not computed"}


def load(session: Session, kind: str, campaign_id: int) -> dict[str, Any]:
    """The stored state of ``kind`` for the campaign (``{"status": "not computed"}`` if none)."""
    row = analyses.get(session, kind, "campaign", campaign_id)
    if row is None:
        return dict(NOT_COMPUTED)
    state = {**(row.result or {}), "status": row.status}
    if row.error is not None:
        state["error"] = row.error
    return state


def save(session: Session, kind: str, campaign_id: int, state: Mapping[str, Any]) -> None:
    """Store ``state`` (its ``status`` must be queued, running, done or failed) as the row of
    ``kind`` for the campaign, in one transaction; NotFoundError for an unknown campaign."""
    status = str(state["status"])
    now = time.time()
    times: dict[str, Any] = {}
    if status == "queued":
        times = {"queued_at": now, "started_at": None, "finished_at": None}
    elif status == "running":
        times = {"started_at": now, "finished_at": None}
    else:
        times = {"finished_at": now}
    analyses.put(
        session,
        kind,
        "campaign",
        campaign_id,
        status=status,
        result={k: v for k, v in state.items() if k not in ("status", "error")},
        error=state.get("error"),
        **times,
    )
