"""Campaigns: create, list, get, queue, cancel, re-queue, progress, verdicts, allowable drift."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from fastapi import Query, Response, status

from app.analysis.iso15066 import LIMIT_TABLE
from app.analysis.validity import verdict_view
from app.jobs import campaigns as cj
from app.jobs.headline import stored as stored_headline
from app.services import analyses as analysis_requests
from app.services import summaries
from app.storage import repository as repo
from app.storage.models import RUN_STATUSES
from app.web.deps import CurrentUser, JobsDep, PageDep, SessionDep
from app.web.problems import ApiProblem
from app.web.routes.runs import PhaseQuery, SeedQuery, StopSignalQuery, runs_page
from app.web.routing import one_hop_router
from app.web.schemas import (
    CampaignIn,
    CampaignOut,
    PageOut,
    ProgressOut,
    RequeueIn,
    RunOut,
)
from app.web.search import MAX_QUERY_CHARS, CampaignSearch, SearchError

#: ``?status=`` filters: one of the known values, else a 422 naming ``query.status``
RunStatusQuery = Annotated[Literal[RUN_STATUSES] | None, Query(alias="status")]  # type: ignore[valid-type]
CampaignStatusQuery = Annotated[
    Literal[cj.CAMPAIGN_STATUSES] | None,  # type: ignore[valid-type]
    Query(alias="status"),
]

router = one_hop_router(prefix="/campaigns", tags=["campaigns"])


def _out(session, campaign) -> CampaignOut:
    """The campaign as JSON with its stored headline D* (the analyses table)."""
    return CampaignOut.of(campaign, stored_headline(session, campaign.id))


@router.post("", response_model=CampaignOut, status_code=status.HTTP_201_CREATED)
def create_campaign(
    body: CampaignIn, session: SessionDep, jobs: JobsDep, user: CurrentUser, response: Response
) -> CampaignOut:
    """Create a campaign with its runs (status ``created``); ``queue: true`` also queues it.
    The ``Location`` header names the new campaign."""
    campaign = cj.create_campaign(session, body.to_request())
    if body.queue:
        campaign = cj.queue_campaign(jobs, campaign.id)
    response.headers["Location"] = f"/api/v1/campaigns/{campaign.id}"
    with jobs.session_factory() as s:  # a fresh read: an immediate queue may have finished it
        return _out(s, campaign)


@router.get("", response_model=PageOut[CampaignOut])
def list_campaigns(
    session: SessionDep,
    page: PageDep,
    user: CurrentUser,
    status_: CampaignStatusQuery = None,
    q: Annotated[
        str | None, Query(max_length=MAX_QUERY_CHARS, description="part of the name")
    ] = None,
    device_id: Annotated[
        int | None, Query(ge=1, description="the campaign's robot or sensor device")
    ] = None,
    created_from: Annotated[
        dt.date | None, Query(description="first day of creation (UTC, included)")
    ] = None,
    created_to: Annotated[
        dt.date | None, Query(description="last day of creation (UTC, included)")
    ] = None,
) -> PageOut[CampaignOut]:
    """Campaigns, newest first; ``q``, ``device_id``, ``created_from`` and ``created_to``
    search them (all given must hold)."""
    try:
        search = CampaignSearch(q, device_id, created_from, created_to)
    except SearchError as exc:
        raise ApiProblem(
            422, "validation-error", "Invalid request", str(exc), field=exc.field
        ) from None
    p = repo.list_campaigns(
        session, status=status_, limit=page.limit, offset=page.offset, **search.repo_kwargs()
    )
    return PageOut(
        items=[_out(session, c) for c in p.items], total=p.total, limit=p.limit, offset=p.offset
    )


@router.get("/{campaign_id}", response_model=CampaignOut)
def get_campaign(campaign_id: int, session: SessionDep, user: CurrentUser) -> CampaignOut:
    return _out(session, repo.get_campaign(session, campaign_id))


@router.get("/{campaign_id}/progress", response_model=ProgressOut)
def campaign_progress(campaign_id: int, session: SessionDep, user: CurrentUser) -> ProgressOut:
    """Counts by status (latest attempts), stage, fraction done."""
    return ProgressOut(**cj.progress(session, campaign_id))


@router.get("/{campaign_id}/runs", response_model=PageOut[RunOut])
def campaign_runs(
    campaign_id: int,
    session: SessionDep,
    page: PageDep,
    user: CurrentUser,
    status_: RunStatusQuery = None,
    phase: PhaseQuery = None,
    stop_signal: StopSignalQuery = None,
    seed: SeedQuery = None,
) -> PageOut[RunOut]:
    """The campaign's runs in order (every attempt)."""
    repo.get_campaign(session, campaign_id)
    return runs_page(session, page, campaign_id, status_, phase, stop_signal, seed)


#: The verdict's force columns (N), as the verdict stores them.
_FORCE_COLUMNS = (
    "quasi_static_force_n",
    "quasi_static_limit_n",
    "quasi_static_margin_n",
    "peak_transient_force_n",
    "transient_limit_n",
    "transient_margin_n",
)
#: The columns of a campaign's verdict table (CSV), forces in N, speeds °/s, drifts mA/s.
#: Columns of ``conditions.csv``: the keys of a condition-table row, in this order.
CONDITION_COLUMNS = (
    "speed_deg_s",
    "drift_ma_s",
    "compensation",
    "n_runs",
    "run_ids",
    "n_invalid_excluded",
    "invalid_run_ids",
    "force_mean_n",
    "force_sd_n",
    "deformation_mean_mm",
    "deformation_sd_mm",
    "current_ss_mean_a",
    "peak_force_max_n",
    "quasi_static_limit_n",
    "transient_limit_n",
    "quasi_static_margin_min_n",
    "transient_margin_min_n",
    "verdict",
    "body_region",
    "limit_table",
)
VERDICT_COLUMNS = (
    "run_id",
    "index_in_campaign",
    "latest_attempt",
    "phase",
    "speed_deg_s",
    "drift_ma_s",
    "compensation",
    "repetition",
    "status",
    "verdict",
    *_FORCE_COLUMNS,
    "stop_time_s",
    "stop_reason",
    "reasons",
    "seal_sha256",
)


@router.get("/{campaign_id}/verdicts.csv", response_class=Response)
def campaign_verdicts_csv(campaign_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """Every run of the campaign with its verdict, one row each, as CSV (UTF-8, comma
    separated; forces N, speeds °/s, drifts mA/s; ``latest_attempt`` false for a run that a
    re-queued copy superseded; ``seal_sha256`` the run's evidence seal)."""
    import csv
    import io

    from app.storage.evidence import run_seals

    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.all_runs(session, campaign_id)
    latest = {r.id for r in cj.latest_attempts(runs)}
    seals = run_seals(session, [r.id for r in runs])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(VERDICT_COLUMNS)
    for r in runs:
        v = verdict_view(r.verdict, r.metrics) or {}
        w.writerow(
            [
                r.id,
                r.index_in_campaign,
                str(r.id in latest).lower(),
                r.conditions.get("phase", ""),
                r.speed_deg_s,
                r.drift_ma_s,
                str(bool(r.compensation)).lower(),
                r.repetition,
                r.status,
                v.get("label", ""),
                *("" if v.get(k) is None else repr(float(v[k])) for k in _FORCE_COLUMNS),
                "" if r.stop_time_s is None else repr(float(r.stop_time_s)),
                r.stop_reason or "",
                "; ".join(str(x) for x in v.get("reasons", [])),
                seals.get(r.id) or "",
            ]
        )
    return _csv_response(buf.getvalue(), f"driftguard-campaign-{campaign.id}-verdicts.csv")


def _csv_response(text: str, filename: str) -> Response:
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


def _csv_cell(value: Any) -> str:
    """A condition-table value as CSV text: floats exactly (repr), lists space-separated,
    booleans lowercase, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return " ".join(_csv_cell(v) for v in value)
    return str(value)


@router.get("/{campaign_id}/conditions.csv", response_class=Response)
def campaign_conditions_csv(campaign_id: int, session: SessionDep, user: CurrentUser) -> Response:
    """The per-condition table (Fig. 10: one row per speed × drift × compensation, as
    ``GET .../verdicts``' ``conditions``) as CSV (UTF-8, comma separated; forces N,
    deformations mm, currents A, speeds °/s, drifts mA/s; run ids space-separated)."""
    import csv
    import io

    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.latest_attempts(cj.all_runs(session, campaign_id))
    rows = summaries.condition_table(runs, campaign.body_region)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CONDITION_COLUMNS)
    for row in rows:
        w.writerow([_csv_cell(row.get(k)) for k in CONDITION_COLUMNS])
    return _csv_response(buf.getvalue(), f"driftguard-campaign-{campaign.id}-conditions.csv")


@router.post("/{campaign_id}/queue", response_model=CampaignOut, status_code=202)
def queue_campaign(campaign_id: int, jobs: JobsDep, user: CurrentUser) -> CampaignOut:
    """Queue a ``created`` campaign as a unit (409 otherwise)."""
    campaign = cj.queue_campaign(jobs, campaign_id)
    with jobs.session_factory() as s:
        return _out(s, campaign)


@router.post("/{campaign_id}/cancel", response_model=CampaignOut, status_code=202)
def cancel_campaign(campaign_id: int, jobs: JobsDep, user: CurrentUser) -> CampaignOut:
    """Cancel queued runs and flag running ones; the campaign ends ``cancelled``."""
    campaign = cj.cancel_campaign(jobs, campaign_id)
    with jobs.session_factory() as s:
        return _out(s, campaign)


@router.post("/{campaign_id}/requeue", response_model=list[RunOut], status_code=202)
def requeue_campaign(
    campaign_id: int, jobs: JobsDep, user: CurrentUser, body: RequeueIn | None = None
) -> list[RunOut]:
    """Re-queue failed / interrupted / cancelled runs (as new runs) and resume the campaign."""
    runs = cj.requeue(jobs, campaign_id, None if body is None else body.run_ids)
    return [RunOut.of(r) for r in runs]


@router.get("/{campaign_id}/verdicts")
def campaign_verdicts(campaign_id: int, session: SessionDep, user: CurrentUser) -> dict[str, Any]:
    """Per-run verdicts and the per-condition table (Fig. 10) with pass/fail and margins."""
    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.latest_attempts(cj.all_runs(session, campaign_id))
    _, invalid = summaries.split_invalid(summaries.evaluation_runs(runs))
    return {
        "campaign_id": campaign_id,
        "body_region": campaign.body_region,
        "limit_table": dict(LIMIT_TABLE),
        "campaign_verdict": summaries.campaign_verdict(campaign, runs),
        "n_invalid_excluded": len(invalid),
        "conditions": summaries.condition_table(runs, campaign.body_region),
        "runs": [
            {
                "run_id": r.id,
                "phase": r.conditions.get("phase"),
                "status": r.status,
                "speed_deg_s": r.speed_deg_s,
                "drift_ma_s": r.drift_ma_s,
                "compensation": r.compensation,
                "verdict": verdict_view(r.verdict, r.metrics),
            }
            for r in runs
        ],
    }


@router.get("/{campaign_id}/allowable-drift")
def campaign_allowable_drift(
    campaign_id: int, session: SessionDep, user: CurrentUser
) -> dict[str, Any]:
    """The headline allowable drift D* per compensation mode (``headline``: computed in the
    background when the campaign is done; its ``status`` says where it is), then the paper's
    linear method from the no-compensation runs (I_ss vs F fit, conservative 95 % prediction
    bound) as secondary results; 409 while the campaign lacks the points for either."""
    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.latest_attempts(cj.all_runs(session, campaign_id))
    headline = stored_headline(session, campaign.id)
    try:
        paper = summaries.allowable_drift(runs, campaign.body_region)
    except ValueError as exc:
        if headline.get("status") == "done" and headline.get("modes"):
            return {"headline": headline, "paper_method": None, "paper_method_note": str(exc)}
        raise ApiProblem(
            409, "not-enough-data", "Not enough results", f"allowable drift: {exc}"
        ) from exc
    return {"headline": headline, **paper}


@router.post("/{campaign_id}/allowable-drift", status_code=202)
def queue_allowable_drift(
    campaign_id: int,
    jobs: JobsDep,
    user: CurrentUser,
    n_runs: Annotated[int | None, Query(ge=300, le=100_000)] = None,
) -> dict[str, Any]:
    """Queue (again) the headline D* of a done campaign (``n_runs`` Monte-Carlo runs per drift
    rate; default the service's ``DRIFTGUARD_HEADLINE_MC_RUNS``, 2000 if that is 0)."""
    n = n_runs or jobs.headline_mc_runs or 2000
    try:
        analysis_requests.request_headline(jobs, campaign_id, n_runs=n)
    except ValueError as exc:
        raise ApiProblem(409, "campaign-not-done", "Campaign not done", str(exc)) from exc
    with jobs.session_factory() as s:
        return {
            "campaign_id": campaign_id,
            "headline": stored_headline(s, repo.get_campaign(s, campaign_id).id),
        }
