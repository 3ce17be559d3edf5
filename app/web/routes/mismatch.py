"""Sim-vs-real mismatch analysis of a campaign or a run (issue 5): queue it, poll its status.

``POST …/mismatch`` queues the analysis (202 with the status URL in ``status_url`` and
``Location``); ``GET …/mismatch`` answers ``{status, result, error, …}`` where ``result`` is the
JSON of ``driftguard mismatch --json`` (non-finite numbers as ``null``) once ``status`` is
``done``; ``?overlays=true`` adds the recording/twin overlays (``?overlay_run=ID``: one
run's). Unknown ids answer 404, a run that is not done (or a campaign without a done run, or
an analysis already queued) 409, problem+json. Simulated runs and uploaded bundles are
analysed alike.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Query, Response
from pydantic import BaseModel, ConfigDict, Field

from app.jobs import mismatch as mj
from app.services import analyses as analysis_requests
from app.storage import repository as repo
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.timestamps import LifecycleUtc

router = one_hop_router(tags=["mismatch"])


class MismatchIn(BaseModel):
    """Optional body of a campaign analysis: which done runs (default: all done runs)."""

    model_config = ConfigDict(extra="forbid")

    run_ids: list[int] | None = Field(
        default=None, min_length=1, max_length=mj.MAX_RUNS, description="done runs to analyse"
    )


class MismatchOut(LifecycleUtc):
    """State of an analysis; ``result`` is the ``driftguard mismatch --json`` document."""

    scope: str = Field(description="campaign or run")
    id: int
    status: str = Field(description="queued | running | done | failed")
    status_url: str
    run_ids: list[int]
    queued_at: float | None = None
    started_at: float | None = None
    finished_at: float | None = None
    error: str | None = None
    result: dict[str, Any] | None = None
    overlays: list[dict[str, Any]] | None = None


def _status_url(scope: str, target_id: int) -> str:
    return f"/api/v1/{scope}s/{target_id}/mismatch"


def _out(
    scope: str,
    target_id: int,
    entry: dict[str, Any],
    overlays: bool,
    overlay_run: int | None = None,
) -> MismatchOut:
    packed = entry.get("overlays") or []
    if overlay_run is not None:
        packed = [o for o in packed if o.get("run_id") == overlay_run]
    return MismatchOut(
        scope=scope,
        id=target_id,
        status=str(entry.get("status", "queued")),
        status_url=_status_url(scope, target_id),
        run_ids=list(entry.get("run_ids") or []),
        queued_at=entry.get("queued_at"),
        started_at=entry.get("started_at"),
        finished_at=entry.get("finished_at"),
        error=entry.get("error"),
        result=entry.get("result"),
        overlays=mj.unpack_overlays(packed) if overlays or overlay_run is not None else None,
    )


def _queued(response: Response, scope: str, target_id: int, work) -> MismatchOut:
    try:
        entry = work()
    except mj.MismatchRequestError as exc:
        raise ApiProblem(409, exc.slug, exc.title, exc.detail) from exc
    response.headers["Location"] = _status_url(scope, target_id)
    return _out(scope, target_id, entry, overlays=False)


def _get(
    session, scope: str, target_id: int, overlays: bool, overlay_run: int | None
) -> MismatchOut:
    entry = mj.analysis_entry(session, scope, target_id)
    if entry is None:
        raise ApiProblem(
            404,
            "no-analysis",
            "No mismatch analysis",
            f"{scope} {target_id}: no mismatch analysis was requested; POST "
            f"{_status_url(scope, target_id)} to queue one",
        )
    return _out(scope, target_id, entry, overlays, overlay_run)


Overlays = Annotated[bool, Query(description="include the recording/twin overlays")]
OverlayRun = Annotated[
    int | None,
    Query(ge=1, le=2**63 - 1, description="only this run's overlays (implies overlays)"),
]


@router.post("/campaigns/{campaign_id}/mismatch", response_model=MismatchOut, status_code=202)
def queue_campaign_mismatch(
    campaign_id: int,
    response: Response,
    jobs: JobsDep,
    user: CurrentUser,
    body: MismatchIn | None = None,
) -> MismatchOut:
    """Queue the mismatch analysis of the campaign's done runs (latest attempts) as one case."""
    run_ids = None if body is None else body.run_ids
    return _queued(
        response,
        "campaign",
        campaign_id,
        lambda: analysis_requests.request_campaign_mismatch(jobs, campaign_id, run_ids),
    )


@router.get("/campaigns/{campaign_id}/mismatch", response_model=MismatchOut)
def get_campaign_mismatch(
    campaign_id: int,
    session: SessionDep,
    user: CurrentUser,
    overlays: Overlays = False,
    overlay_run: OverlayRun = None,
) -> MismatchOut:
    """Status and result of the campaign's mismatch analysis (404 if none was requested)."""
    repo.get_campaign(session, campaign_id)
    return _get(session, "campaign", campaign_id, overlays, overlay_run)


@router.post("/runs/{run_id}/mismatch", response_model=MismatchOut, status_code=202)
def queue_run_mismatch(
    run_id: int, response: Response, jobs: JobsDep, user: CurrentUser
) -> MismatchOut:
    """Queue the mismatch analysis of one done run."""
    return _queued(
        response, "run", run_id, lambda: analysis_requests.request_run_mismatch(jobs, run_id)
    )


@router.get("/runs/{run_id}/mismatch", response_model=MismatchOut)
def get_run_mismatch(
    run_id: int,
    session: SessionDep,
    user: CurrentUser,
    overlays: Overlays = False,
    overlay_run: OverlayRun = None,
) -> MismatchOut:
    """Status and result of the run's mismatch analysis (404 if none was requested)."""
    return _get(session, "run", run_id, overlays, overlay_run)
