"""The campaign PDF as a background job: a campaign report (with its comparison and overlay
sections when asked) takes seconds to tens of seconds to gather and draw, so the web page
queues it, shows its progress and links the stored PDF when it is done.

The job's state is the campaign's ``"report"`` row of the analyses table: its parameters
(``compare_with``, ``overlay_runs``, ``overlay_align``), status, error, the result
``{"document_id", "sha256", "size_bytes", "generated_at"}`` and the PDF itself as the row's
artefact. Asking again replaces the stored report. ``GET …/report.pdf`` still renders at once
(the rigs that read it keep working); the job is the path for a person waiting at a page.
"""

from __future__ import annotations

import hashlib
import time
import traceback
from typing import TYPE_CHECKING, Any

from app.storage import analyses
from app.storage import repository as repo

if TYPE_CHECKING:
    from app.jobs.system import JobSystem

KEY = "report"
ACTIVE = ("queued", "running")
#: A report queued or running for longer than this (s) is taken as lost and may be asked again.
STALE_AFTER_S = 900.0


class ReportBusyError(Exception):
    """A report of this campaign is already queued or running (409 on the API)."""


def status(session, campaign_id: int) -> dict[str, Any]:
    """The campaign's report job: ``status`` (``"not computed"`` when never asked), its
    parameters, times, error and result (NotFoundError for an unknown campaign)."""
    repo.get_campaign(session, campaign_id)
    row = analyses.get(session, KEY, "campaign", campaign_id)
    if row is None:
        return {"status": "not computed"}
    return {
        "status": row.status,
        "parameters": row.parameters,
        "queued_at": row.queued_at,
        "started_at": row.started_at,
        "finished_at": row.finished_at,
        "error": row.error,
        "result": row.result,
    }


def stored_pdf(session, campaign_id: int) -> tuple[dict[str, Any], bytes] | None:
    """(result, PDF bytes) of the campaign's last done report, or ``None``."""
    state = status(session, campaign_id)
    if state["status"] != "done":
        return None
    pdf = analyses.artefact(session, KEY, "campaign", campaign_id)
    return None if pdf is None else (state["result"], pdf)


def render(system: JobSystem, campaign_id: int) -> None:
    """Task body: render the queued report and store it (a failure is stored, never raised)."""
    from app.reports import campaign_report_pdf

    with system.session_factory() as s:
        row = analyses.get(s, KEY, "campaign", campaign_id)
        if row is None or row.status not in ACTIVE:
            return  # superseded or already handled
        params = dict(row.parameters)
        analyses.put(s, KEY, "campaign", campaign_id, status="running", started_at=time.time())
    try:
        with system.session_factory() as s:
            data, pdf = campaign_report_pdf(
                s,
                campaign_id,
                compare_with=params.get("compare_with"),
                overlay_runs=params.get("overlay_runs"),
                overlay_align=params.get("overlay_align") or "contact",
            )
    except Exception as exc:  # stored for the person waiting; the task never retries
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        with system.session_factory() as s:
            analyses.put(
                s, KEY, "campaign", campaign_id, status="failed", error=detail,
                finished_at=time.time(),
            )  # fmt: skip
        return
    result = {
        "document_id": data.document_id,
        "sha256": hashlib.sha256(pdf).hexdigest(),
        "size_bytes": len(pdf),
        "generated_at": data.generated_at.isoformat(),
    }
    with system.session_factory() as s:
        analyses.put(
            s,
            KEY,
            "campaign",
            campaign_id,
            status="done",
            result=result,
            artefact=pdf,
            error=None,
            finished_at=time.time(),
        )
