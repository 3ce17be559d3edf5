"""PDF compliance reports of a campaign and of a single run (:mod:`app.reports`).

The data come from the store (campaign, runs with metrics/verdicts, series SHA-256s, the
velocity model and its artefact, the calibration in ``run.conditions["calibration"]``, the tables
of :mod:`app.services.summaries`); the renderer is pure. An unknown id answers 404 problem+json.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Query
from fastapi.responses import Response

from app.reports import campaign_report_pdf, run_report_pdf
from app.services.compare import (
    ALIGNMENTS,
    MAX_OVERLAY_RUNS,
    OverlayError,
    check_alignment,
    parse_run_ids,
)
from app.web.deps import CurrentUser, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router

router = one_hop_router(tags=["reports"])

_PDF = {200: {"content": {"application/pdf": {}}, "description": "the report as PDF"}}


def _pdf_response(document_id: str, pdf: bytes) -> Response:
    return Response(
        pdf,
        media_type="application/pdf",
        headers={
            "Content-Disposition": f'inline; filename="{document_id}.pdf"',
            "X-Document-Id": document_id,
            "Cache-Control": "no-store",
        },
    )


@router.get("/campaigns/{campaign_id}/report.pdf", response_class=Response, responses=_PDF)
def campaign_report(
    campaign_id: int,
    session: SessionDep,
    user: CurrentUser,
    compare_with: Annotated[
        int | None,
        Query(ge=1, description="also compare this campaign against that one (a section)"),
    ] = None,
    overlay_runs: Annotated[
        str | None,
        Query(
            max_length=200,
            description=f"also overlay these runs (comma-separated ids, 1–{MAX_OVERLAY_RUNS}, "
            "of any campaigns; a section)",
        ),
    ] = None,
    overlay_align: Annotated[
        str, Query(description=f"time zero of overlaid runs: one of {', '.join(ALIGNMENTS)}")
    ] = "contact",
) -> Response:
    """ISO/TS 15066 compliance report of a campaign (PDF): system under test, device and
    calibration, limits, protocol, results with verdicts and margins, Fig. 9/10-style vector
    plots, allowable drift, velocity-net model card, SHA-256 of every series, sign-off; with
    ``compare_with`` also this campaign against that one, condition by condition; with
    ``overlay_runs`` those runs overlaid on one figure (as ``/compare/runs``)."""
    try:
        ids = None if overlay_runs is None else parse_run_ids(overlay_runs, "query.overlay_runs")
        check_alignment(overlay_align, "query.overlay_align")
    except OverlayError as exc:
        raise ApiProblem(
            422, "validation-error", "Invalid request", str(exc), field=exc.field
        ) from None
    data, pdf = campaign_report_pdf(
        session,
        campaign_id,
        compare_with=compare_with,
        overlay_runs=ids,
        overlay_align=overlay_align,
    )
    return _pdf_response(data.document_id, pdf)


@router.get("/runs/{run_id}/report.pdf", response_class=Response, responses=_PDF)
def run_report(run_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """ISO/TS 15066 compliance report of one run (PDF)."""
    data, pdf = run_report_pdf(session, run_id)
    return _pdf_response(data.document_id, pdf)
