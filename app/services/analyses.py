"""The "analyse this" use cases: a person or a rig asks for a mismatch analysis, a twin breach
search or a campaign PDF, and gets a queued job.

Each one validates the request, writes the queued ``analyses`` row in ONE transaction
(:func:`app.storage.repository.transaction`) and only then hands the id to the
:class:`~app.services.enqueuer.Enqueuer`; it returns the state as stored after queueing (with
an immediate queue: already done or failed). The tasks' work is in :mod:`app.jobs` (``mismatch``,
``breach``, ``report``); the states' readers are there too.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from app.jobs import breach as breach_jobs
from app.jobs import headline as headline_jobs
from app.jobs import mismatch as mj
from app.jobs import report as report_jobs
from app.jobs.analysis_state import save as save_state
from app.services.compare import OverlayError
from app.services.enqueuer import Enqueuer
from app.storage import analyses
from app.storage import repository as repo
from app.storage.errors import NotFoundError

MismatchRequestError = mj.MismatchRequestError
ReportBusyError = report_jobs.ReportBusyError


def _busy(scope: str, target_id: int) -> mj.MismatchRequestError:
    return mj.MismatchRequestError(
        "analysis-in-progress",
        "Analysis already queued",
        f"{scope} {target_id}: a mismatch analysis is already queued or running",
    )


def request_campaign_mismatch(
    enqueuer: Enqueuer, campaign_id: int, run_ids: Sequence[int] | None = None
) -> dict[str, Any]:
    """Queue the mismatch analysis of a campaign's done runs (latest attempts, or ``run_ids``).

    NotFoundError for an unknown campaign; :class:`MismatchRequestError` when it has no done
    run, a chosen run is not its own or not done, or an analysis is already queued or
    running."""
    with enqueuer.session_factory() as session:

        def work() -> None:
            if mj.in_progress(mj.analysis_entry(session, "campaign", campaign_id)):
                raise _busy("campaign", campaign_id)
            chosen = mj.choose_runs(session, campaign_id, run_ids)
            mj.store_entry(session, "campaign", campaign_id, mj.queued_entry("campaign", chosen))

        repo.transaction(session, work)
    enqueuer.enqueue_mismatch_campaign(campaign_id)
    with enqueuer.session_factory() as session:
        return mj.analysis_entry(session, "campaign", campaign_id) or {}


def request_run_mismatch(enqueuer: Enqueuer, run_id: int) -> dict[str, Any]:
    """Queue the mismatch analysis of one done run (see :func:`request_campaign_mismatch`)."""
    with enqueuer.session_factory() as session:

        def work() -> None:
            run = repo.get_run(session, run_id)
            if run.status != "done":
                raise mj.MismatchRequestError(
                    "not-analysable",
                    "Run not done",
                    f"run {run_id} is {run.status!r}; only a done run has a recording",
                )
            mj.check_modelled([run])
            if mj.in_progress(mj.run_analysis(session, run_id)):
                raise _busy("run", run_id)
            mj.store_entry(session, "run", run_id, mj.queued_entry("run", [run_id]))

        repo.transaction(session, work)
    enqueuer.enqueue_mismatch_run(run_id)
    with enqueuer.session_factory() as session:
        return mj.analysis_entry(session, "run", run_id) or {}


def request_headline(enqueuer: Enqueuer, campaign_id: int, *, n_runs: int | None = None) -> None:
    """Mark a done campaign's headline allowable drift D* queued and queue it (``n_runs``
    Monte-Carlo runs per drift rate). NotFoundError for an unknown campaign; ValueError naming
    its status when it is not done."""
    with enqueuer.session_factory() as session:

        def work() -> None:
            campaign = repo.get_campaign(session, campaign_id)
            if campaign.status != "done":
                raise ValueError(
                    f"campaign {campaign_id} is {campaign.status!r}; D* needs a done campaign"
                )
            headline_jobs.mark_queued(session, campaign_id)

        repo.transaction(session, work)
    enqueuer.enqueue_allowable_drift(campaign_id, n_runs=n_runs)


def request_breach_search(enqueuer: Enqueuer, campaign_id: int) -> bool:
    """Mark the campaign's twin breach search queued and queue it; False (nothing queued) when
    one is already queued or running. NotFoundError for an unknown campaign."""
    with enqueuer.session_factory() as session:

        def work() -> bool:
            repo.get_campaign(session, campaign_id)
            if breach_jobs.stored(session, campaign_id)["status"] in breach_jobs.ACTIVE:
                return False
            save_state(session, breach_jobs.KEY, campaign_id, {"status": "queued"})
            return True

        queued = repo.transaction(session, work)
    if queued:
        enqueuer.enqueue_breach_search(campaign_id)
    return queued


def request_campaign_report(
    enqueuer: Enqueuer,
    campaign_id: int,
    *,
    compare_with: int | None = None,
    overlay_runs: list[int] | None = None,
    overlay_align: str = "contact",
) -> dict[str, Any]:
    """Queue the campaign's PDF report; its state after queueing.

    NotFoundError for an unknown campaign or ``compare_with``; OverlayError naming
    ``query.overlay_runs`` for an unknown overlay run; :class:`ReportBusyError` when one is
    already queued or running (and not stale)."""
    with enqueuer.session_factory() as session:

        def work() -> None:
            state = report_jobs.status(session, campaign_id)
            if compare_with is not None:
                repo.get_campaign(session, compare_with)
            for run_id in overlay_runs or ():
                try:
                    repo.get_run(session, run_id)
                except NotFoundError as exc:
                    raise OverlayError("query.overlay_runs", str(exc)) from None
            since = state.get("started_at") or state.get("queued_at") or 0.0
            if (
                state["status"] in report_jobs.ACTIVE
                and time.time() - float(since) < report_jobs.STALE_AFTER_S
            ):
                raise ReportBusyError(
                    f"campaign {campaign_id}: a report is already {state['status']}"
                )
            analyses.put(
                session,
                report_jobs.KEY,
                "campaign",
                campaign_id,
                status="queued",
                parameters={
                    "compare_with": compare_with,
                    "overlay_runs": overlay_runs,
                    "overlay_align": overlay_align,
                },
                result=None,
                artefact=None,
                error=None,
                queued_at=time.time(),
                started_at=None,
                finished_at=None,
            )

        repo.transaction(session, work)
    enqueuer.enqueue_campaign_report(campaign_id)
    with enqueuer.session_factory() as session:
        return report_jobs.status(session, campaign_id)


__all__ = [
    "MismatchRequestError",
    "ReportBusyError",
    "request_breach_search",
    "request_campaign_mismatch",
    "request_campaign_report",
    "request_headline",
    "request_run_mismatch",
]
