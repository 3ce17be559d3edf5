"""The campaign summary's background PDF (app.jobs.report): a fragment that offers to prepare
the report, polls while it is made, and links the stored PDF when it is done."""

from __future__ import annotations

from fastapi import APIRouter, Request

from app.jobs import report as report_jobs
from app.services import analyses as analysis_requests
from app.storage import repository as repo
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.pages.common import PageRoute, is_htmx, render, see_other

router = APIRouter(route_class=PageRoute)


@router.get("/campaigns/{campaign_id}/report-job")
def report_job(request: Request, campaign_id: int, session: SessionDep, user: CurrentUser):
    """Fragment: the report job's state — a button, a self-refreshing note, or the link."""
    campaign = repo.get_campaign(session, campaign_id)
    state = report_jobs.status(session, campaign_id)
    return render(request, "campaigns/_report_job.html", {"state": state, "campaign": campaign})


@router.post("/campaigns/{campaign_id}/report-job")
def queue_report_job(
    request: Request, campaign_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Queue the campaign's PDF; the fragment (htmx) or back to the summary (303)."""
    repo.get_campaign(session, campaign_id)  # 404 for an unknown campaign
    try:
        analysis_requests.request_campaign_report(jobs, campaign_id)
    except report_jobs.ReportBusyError:
        pass  # the fragment shows the one in progress
    if is_htmx(request):
        session.expire_all()
        return report_job(request, campaign_id, session, user)
    return see_other(f"/campaigns/{campaign_id}/summary")
