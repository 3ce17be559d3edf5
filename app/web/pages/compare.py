"""The campaign-against-campaign page (app.services.compare), a form to choose the two."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request

from app.services.compare import (
    ALIGNMENTS,
    OverlayError,
    campaign_comparison,
    parse_run_ids,
    run_overlay,
)
from app.storage import repository as repo
from app.web.deps import CurrentUser, SessionDep
from app.web.pages.common import PageInputError, PageRoute, query_id, render

router = APIRouter(route_class=PageRoute)


@router.get("/compare/campaigns")
def compare_campaigns_page(
    request: Request,
    session: SessionDep,
    user: CurrentUser,
    a: Annotated[str | None, Query()] = None,
    b: Annotated[str | None, Query()] = None,
):
    """Choose two campaigns; with both, their per-condition forces side by side."""
    try:
        a_id, b_id = query_id("a", a, "campaign"), query_id("b", b, "campaign")
    except PageInputError as exc:
        return render(request, "error.html", {"detail": str(exc)}, status_code=422)
    comparison = campaign_comparison(session, a_id, b_id) if a_id and b_id else None
    return render(
        request,
        "compare/campaigns.html",
        {
            "a_id": a_id,
            "b_id": b_id,
            "campaigns": repo.list_campaigns(session, limit=repo.MAX_PAGE_SIZE).items,
            "cmp": comparison,
        },
    )


@router.get("/compare/runs")
def overlay_runs_page(
    request: Request,
    session: SessionDep,
    user: CurrentUser,
    ids: Annotated[str | None, Query()] = None,
    align: Annotated[str, Query()] = "start",
):
    """Runs of any campaigns overlaid on linked charts (current, force, position)."""
    overlay = None
    if ids:
        try:
            overlay = run_overlay(session, parse_run_ids(ids), align)
        except OverlayError as exc:
            return render(request, "error.html", {"detail": str(exc)}, status_code=422)
    return render(
        request,
        "compare/runs.html",
        {"ids": ids or "", "align": align, "alignments": ALIGNMENTS, "overlay": overlay},
    )
