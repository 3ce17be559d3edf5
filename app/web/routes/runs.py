"""Runs: list, get, cancel, re-queue, verdict."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Query

from app.analysis.validity import verdict_view
from app.jobs import campaigns as cj
from app.storage import repository as repo
from app.storage.models import RUN_STATUSES
from app.web.deps import CurrentUser, JobsDep, PageDep, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.schemas import PageOut, RunOut

#: ``?status=`` filters: one of the known values, else a 422 naming ``query.status``
RunStatusQuery = Annotated[Literal[RUN_STATUSES] | None, Query(alias="status")]  # type: ignore[valid-type]
#: Filters on the run condition columns (migration 0005).
PhaseQuery = Annotated[
    str | None,
    Query(max_length=32, description="campaign stage: calibration, evaluation or main"),
]
StopSignalQuery = Annotated[
    Literal["measured", "filtered"] | None,
    Query(description="the stop rule's current signal"),
]
SeedQuery = Annotated[
    int | None, Query(ge=-(2**63) + 1, le=2**63 - 1, description="the simulated run's seed")
]

router = one_hop_router(prefix="/runs", tags=["runs"])


@router.get("", response_model=PageOut[RunOut])
def list_runs(
    session: SessionDep,
    page: PageDep,
    user: CurrentUser,
    campaign_id: Annotated[int | None, Query(ge=1, le=2**63 - 1)] = None,
    status_: RunStatusQuery = None,
    phase: PhaseQuery = None,
    stop_signal: StopSignalQuery = None,
    seed: SeedQuery = None,
) -> PageOut[RunOut]:
    """Runs by campaign and index, optionally filtered (an unknown ``status`` is a 422)."""
    return runs_page(session, page, campaign_id, status_, phase, stop_signal, seed)


def runs_page(session, page, campaign_id, status, phase, stop_signal, seed) -> PageOut[RunOut]:
    """One page of runs with the listing's filters (this route's and the campaign's)."""
    p = repo.list_runs(
        session,
        campaign_id=campaign_id,
        status=status,
        phase=phase,
        stop_signal=stop_signal,
        seed=seed,
        limit=page.limit,
        offset=page.offset,
    )
    return PageOut(
        items=[RunOut.of(r) for r in p.items], total=p.total, limit=p.limit, offset=p.offset
    )


@router.get("/{run_id}", response_model=RunOut)
def get_run(run_id: int, session: SessionDep, user: CurrentUser) -> RunOut:
    return RunOut.of(repo.get_run(session, run_id))


@router.post("/{run_id}/cancel", response_model=RunOut, status_code=202)
def cancel_run(run_id: int, jobs: JobsDep, user: CurrentUser) -> RunOut:
    """Cancel a queued run; flag a running one (it stops and ends ``cancelled``)."""
    return RunOut.of(cj.cancel_run(jobs, run_id))


@router.post("/{run_id}/requeue", response_model=RunOut, status_code=202)
def requeue_run(run_id: int, jobs: JobsDep, user: CurrentUser) -> RunOut:
    """Re-queue a failed / interrupted / cancelled run as a new run; returns the new run."""
    return RunOut.of(cj.requeue_run(jobs, run_id))


@router.get("/{run_id}/verdict")
def run_verdict(run_id: int, session: SessionDep, user: CurrentUser) -> dict[str, Any]:
    """The run's verdict against its campaign's body region (409 until the run is done).

    ``label``: ``pass``, ``fail`` or ``invalid``; ``validity``: ``{"valid", "reasons": [{"id",
    "message", "details"}], "flags", "criteria"}`` — an invalid run has no pass or fail, only
    ``invalid`` and why. ``limit_table``: the limit table judged against.
    """
    run = repo.get_run(session, run_id)
    v = verdict_view(run.verdict, run.metrics)
    if v is None:
        raise ApiProblem(409, "no-verdict", "No verdict yet", f"run {run_id} is {run.status!r}")
    return {
        "run_id": run_id,
        "status": run.status,
        "label": v["label"],
        "validity": v["validity"],
        "limit_table": v.get("limit_table"),
        "metrics": run.metrics,
        "verdict": v,
    }
