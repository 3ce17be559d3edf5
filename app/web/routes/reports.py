"""PDF compliance reports of a campaign and of a single run (:mod:`app.reports`).

The data come from the store (campaign, runs with metrics/verdicts, series SHA-256s, the
velocity model and its artefact, the calibration in ``run.conditions["calibration"]``, the tables
of :mod:`app.services.summaries`); the renderer is pure. An unknown id answers 404 problem+json.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Query
from fastapi.responses import Response
from pydantic import Field

from app.jobs import report as report_jobs
from app.reports import campaign_report_pdf, run_report_pdf
from app.reports import formats as figures
from app.services import analyses as analysis_requests
from app.services import figures as figure_service
from app.services.compare import (
    ALIGNMENTS,
    MAX_OVERLAY_RUNS,
    OverlayError,
    check_alignment,
    parse_run_ids,
)
from app.services.figures import CAMPAIGN_FIGURES
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.openapi_problems import NAMES_RECORDS
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.timestamps import LifecycleUtc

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


CompareWith = Annotated[
    int | None,
    Query(ge=1, description="also compare this campaign against that one (a section)"),
]
OverlayRuns = Annotated[
    str | None,
    Query(
        max_length=200,
        description=f"also overlay these runs (comma-separated ids, 1–{MAX_OVERLAY_RUNS}, "
        "of any campaigns; a section)",
    ),
]
OverlayAlign = Annotated[
    str, Query(description=f"time zero of overlaid runs: one of {', '.join(ALIGNMENTS)}")
]


def _invalid(exc: OverlayError) -> ApiProblem:
    """The 422 of a report parameter that cannot be followed, naming it."""
    return ApiProblem(422, "validation-error", "Invalid request", str(exc), field=exc.field)


def _overlay_ids(overlay_runs: str | None, overlay_align: str) -> list[int] | None:
    """The overlay run ids (or None), 422 naming the parameter that cannot be followed."""
    try:
        ids = None if overlay_runs is None else parse_run_ids(overlay_runs, "query.overlay_runs")
        check_alignment(overlay_align, "query.overlay_align")
    except OverlayError as exc:
        raise _invalid(exc) from None
    return ids


@router.get("/campaigns/{campaign_id}/report.pdf", response_class=Response, responses=_PDF)
def campaign_report(
    campaign_id: int,
    session: SessionDep,
    user: CurrentUser,
    compare_with: CompareWith = None,
    overlay_runs: OverlayRuns = None,
    overlay_align: OverlayAlign = "contact",
) -> Response:
    """ISO/TS 15066 compliance report of a campaign (PDF): system under test, device and
    calibration, limits, protocol, results with verdicts and margins, Fig. 9/10-style vector
    plots, allowable drift, velocity-net model card, SHA-256 of every series, sign-off; with
    ``compare_with`` also this campaign against that one, condition by condition; with
    ``overlay_runs`` those runs overlaid on one figure (as ``/compare/runs``). Rendered at
    once; ``POST …/report`` makes the same report as a background job."""
    ids = _overlay_ids(overlay_runs, overlay_align)
    try:
        data, pdf = campaign_report_pdf(
            session,
            campaign_id,
            compare_with=compare_with,
            overlay_runs=ids,
            overlay_align=overlay_align,
        )
    except OverlayError as exc:  # e.g. an overlay run that does not exist
        raise _invalid(exc) from None
    return _pdf_response(data.document_id, pdf)


FigureFormat = Annotated[
    Literal[figures.FORMATS],  # type: ignore[valid-type]
    Query(
        alias="format",
        description="svg, png or pdf (as the PDF report draws it) or plotly (Plotly figure "
        "JSON of the same drawing: Plotly.newPlot(el, fig.data, fig.layout))",
    ),
]
_FIGURE = {
    200: {
        "content": {t: {} for t in dict.fromkeys(figures.MEDIA_TYPES.values())},
        "description": "the figure in the asked format",
    }
}


@router.get(
    "/campaigns/{campaign_id}/figures/{figure}",
    response_class=Response,
    responses=_FIGURE,
)
def campaign_figure(
    campaign_id: int,
    figure: Literal[CAMPAIGN_FIGURES],  # type: ignore[valid-type]
    session: SessionDep,
    user: CurrentUser,
    fmt: FigureFormat = "svg",
) -> Response:
    """One of the campaign report's figures — ``fig10`` (steady-state force and deformation vs
    drift rate), ``allowable-drift`` (current vs force, the fit to the limit), ``fig9``
    (representative traces) — drawn by the report's figure module from the stored results,
    as SVG, PNG, PDF or Plotly JSON. 409 ``no-figure-data`` while the campaign has nothing to
    draw."""
    try:
        body = figure_service.campaign_figure(session, campaign_id, figure, fmt)
    except figure_service.FigureUnavailable as exc:
        raise ApiProblem(
            409, "no-figure-data", "Nothing to draw yet", f"campaign {campaign_id}: {exc}"
        ) from None
    name = f"campaign-{campaign_id}-{figure}.{figures.EXTENSIONS[fmt]}"
    return Response(
        body,
        media_type=figures.MEDIA_TYPES[fmt],
        headers={"Content-Disposition": f'inline; filename="{name}"', "Cache-Control": "no-store"},
    )


class ReportJobOut(LifecycleUtc):
    """The campaign report job: ``status`` (``not computed`` | queued | running | done |
    failed), what it was asked with, times (Unix s, ``*_utc`` ISO 8601), ``error``,
    ``result`` (``document_id``, ``sha256``, ``size_bytes``, ``generated_at``) and, once done,
    ``download_url`` of the stored PDF."""

    campaign_id: int
    status: str
    status_url: str
    download_url: str | None = None
    parameters: dict[str, Any] = Field(default_factory=dict)
    queued_at: float | None = None
    started_at: float | None = None
    finished_at: float | None = None
    error: str | None = None
    result: dict[str, Any] | None = None


def _job_out(campaign_id: int, state: dict[str, Any]) -> ReportJobOut:
    base = f"/api/v1/campaigns/{campaign_id}/report"
    return ReportJobOut(
        campaign_id=campaign_id,
        status_url=base,
        download_url=f"{base}/latest.pdf" if state["status"] == "done" else None,
        **{k: v for k, v in state.items() if k in ReportJobOut.model_fields},
    )


@router.post(
    "/campaigns/{campaign_id}/report",
    status_code=202,
    response_model=ReportJobOut,
    openapi_extra={NAMES_RECORDS: True},
)
def queue_campaign_report(
    campaign_id: int,
    response: Response,
    jobs: JobsDep,
    user: CurrentUser,
    compare_with: CompareWith = None,
    overlay_runs: OverlayRuns = None,
    overlay_align: OverlayAlign = "contact",
) -> ReportJobOut:
    """Queue the campaign's PDF report (the same as ``GET …/report.pdf`` with the same
    parameters) as a background job; poll ``status_url``, then fetch ``download_url``. 409
    while one is queued or running."""
    ids = _overlay_ids(overlay_runs, overlay_align)
    try:
        state = analysis_requests.request_campaign_report(
            jobs,
            campaign_id,
            compare_with=compare_with,
            overlay_runs=ids,
            overlay_align=overlay_align,
        )
    except report_jobs.ReportBusyError as exc:
        raise ApiProblem(409, "report-in-progress", "Report already queued", str(exc)) from None
    except OverlayError as exc:
        raise _invalid(exc) from None
    response.headers["Location"] = f"/api/v1/campaigns/{campaign_id}/report"
    return _job_out(campaign_id, state)


@router.get(
    "/campaigns/{campaign_id}/report",
    response_model=ReportJobOut,
    openapi_extra={NAMES_RECORDS: True},
)
def campaign_report_job(campaign_id: int, session: SessionDep, user: CurrentUser) -> ReportJobOut:
    """The campaign's report job (``status`` ``not computed`` when none was asked for)."""
    return _job_out(campaign_id, report_jobs.status(session, campaign_id))


@router.get(
    "/campaigns/{campaign_id}/report/latest.pdf",
    response_class=Response,
    responses=_PDF,
    openapi_extra={NAMES_RECORDS: True},
)
def campaign_report_latest(campaign_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """The PDF the campaign's last report job stored (404 while none is done)."""
    stored = report_jobs.stored_pdf(session, campaign_id)
    if stored is None:
        raise ApiProblem(
            404,
            "no-report",
            "No stored report",
            f"campaign {campaign_id}: no report job is done; POST "
            f"/api/v1/campaigns/{campaign_id}/report to make one",
        )
    result, pdf = stored
    return _pdf_response(str(result["document_id"]), pdf)


@router.get("/runs/{run_id}/report.pdf", response_class=Response, responses=_PDF)
def run_report(run_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """ISO/TS 15066 compliance report of one run (PDF)."""
    data, pdf = run_report_pdf(session, run_id)
    return _pdf_response(data.document_id, pdf)
