"""Compare: one campaign against another (app.services.compare)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Query

from app.services.compare import (
    ALIGNMENTS,
    MAX_OVERLAY_RUNS,
    OverlayError,
    campaign_comparison,
    parse_run_ids,
    run_overlay,
)
from app.web.deps import CurrentUser, SessionDep
from app.web.openapi_problems import NAMES_RECORDS
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router

router = one_hop_router(prefix="/compare", tags=["compare"])


@router.get("/campaigns", openapi_extra={NAMES_RECORDS: True})
def compare_campaigns(
    session: SessionDep,
    user: CurrentUser,
    a: Annotated[int, Query(ge=1, description="the reference campaign")],
    b: Annotated[int, Query(ge=1, description="the campaign compared with it")],
) -> dict[str, Any]:
    """Campaign ``b`` against ``a``: per condition (speed, drift, compensation) the runs, mean
    and SD of the steady-state force (N), verdict and worst margin of each, the difference
    B − A (N) and Welch's two-sided test of it (``p_value``, ``significant`` at ``alpha``;
    ``test`` says why a condition is not testable); both campaign verdicts and stored D*."""
    return campaign_comparison(session, a, b)


@router.get("/runs", openapi_extra={NAMES_RECORDS: True})
def overlay_runs(
    session: SessionDep,
    user: CurrentUser,
    ids: Annotated[
        str,
        Query(
            max_length=200,
            description=f"comma-separated run ids (1–{MAX_OVERLAY_RUNS}), of any campaigns",
        ),
    ],
    align: Annotated[
        str, Query(description=f"time zero of each run: one of {', '.join(ALIGNMENTS)}")
    ] = "start",
) -> dict[str, Any]:
    """Runs overlaid: each run's measured current (A), contact force (N) and joint-1 position
    (°) against time (s) from its start, first contact or stop command (``align``),
    downsampled for display; runs that cannot be aligned are listed in ``unaligned``."""
    try:
        return run_overlay(session, parse_run_ids(ids), align)
    except OverlayError as exc:
        raise ApiProblem(
            422, "validation-error", "Invalid request", str(exc), field=exc.field
        ) from None
