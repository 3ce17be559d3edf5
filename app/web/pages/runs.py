"""Run page: Plotly traces (fetched from the series API, downsampled per visible x-range),
metrics, verdict with margins, downloads (CSV per channel, recording bundle, PDF)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from app.analysis.validity import verdict_view
from app.core.conditions import RunConditions
from app.jobs import campaigns as cj
from app.jobs import recordings
from app.jobs.campaigns import CampaignStateError
from app.services import notes as notes_service
from app.storage import repository as repo
from app.storage.errors import IllegalTransitionError
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.pages.common import (
    CHANNEL_LABELS,
    PageRoute,
    clean,
    is_htmx,
    region,
    render,
    see_other,
)

router = APIRouter(route_class=PageRoute)

#: Metrics table rows: (key, label, unit, decimals).
METRIC_ROWS: tuple[tuple[str, str, str, int], ...] = (
    ("contact_time_s", "First contact (force > 2 N)", "s", 3),
    ("stop_time_s", "Stop command", "s", 3),
    ("force_at_stop_n", "Force at the stop command", "N", 2),
    ("force_overshoot_n", "Force overshoot after the stop", "N", 2),
    ("peak_force_n", "Peak force", "N", 2),
    ("steady_state_force_n", "Steady-state force F_ss", "N", 2),
    ("steady_state_deformation_mm", "Steady-state deformation", "mm", 2),
    ("steady_state_current_a", "Steady-state current I_ss (measured, drift injected)", "A", 3),
    ("steady_state_current_filtered_a", "Steady-state current I_ss (filtered)", "A", 3),
    ("travel_after_stop_mm", "Travel after the stop (arc at the lever arm)", "mm", 2),
    ("travel_after_stop_rad", "Travel after the stop (joint 1)", "rad", 4),
    ("run_duration_s", "Run duration", "s", 2),
)


@router.get("/runs/{run_id}")
def run_detail(request: Request, run_id: int, session: SessionDep, user: CurrentUser):
    """One run: traces, metrics, verdict, downloads."""
    run = repo.get_run(session, run_id)
    campaign = repo.get_campaign(session, run.campaign_id)
    series = repo.list_series(session, run_id)
    names = {s.channel for s in series}
    has_cal = bool(run.conditions.get("calibration"))
    derived = (
        [{"channel": c, "units": u} for c, u in recordings.DERIVED_CHANNELS.items()]
        if recordings.SENSOR_RAW in names and has_cal
        else []
    )
    q = next((s for s in series if s.channel == recordings.ROBOT_Q), None)
    t_origin = float(q.t0_s) if q is not None and q.t0_s is not None else 0.0
    siblings = [r.id for r in cj.latest_attempts(cj.all_runs(session, run.campaign_id))]
    pos = siblings.index(run_id) if run_id in siblings else None
    reg = region(campaign.body_region)
    conds = RunConditions.from_json(run.conditions)
    chart = {
        "run_id": run_id,
        "t_origin_s": t_origin,
        "stop_time_s": run.stop_time_s,
        "stop_current_a": conds.stop_current_a,
        "stop_signal": conds.stop_signal,
        "force_limit_n": reg.force_quasi_static_n,
        "force_limit_label": f"quasi-static limit {reg.force_quasi_static_n:.0f} N",
        "contact_time_s": (run.metrics or {}).get("contact_time_s"),
        "channels": sorted(names | {d["channel"] for d in derived}),
        # the legends' words, the same as the PDF's (app/vocabulary.py)
        "labels": CHANNEL_LABELS,
    }
    return render(
        request,
        "runs/detail.html",
        {
            "run": run,
            "campaign": campaign,
            "series": series,
            "derived": derived,
            "metric_rows": METRIC_ROWS,
            "metrics": run.metrics or {},
            "verdict": verdict_view(run.verdict, run.metrics),
            "region": reg,
            "chart": clean(chart),
            "calibration": run.conditions.get("calibration"),
            "prev_id": siblings[pos - 1] if pos else None,
            "next_id": siblings[pos + 1] if pos is not None and pos + 1 < len(siblings) else None,
            "has_data": run.status == "done" and bool(series),
            "superseded_by": _superseded_by(session, run),
            "notes": notes_service.list_notes(session, "run", run_id),
        },
    )


def _superseded_by(session, run) -> int | None:
    for r in cj.all_runs(session, run.campaign_id):
        if r.conditions.get("requeue_of") == run.id:
            return r.id
    return None


def _run_action(request: Request, session, run_id: int, work) -> Any:
    run = repo.get_run(session, run_id)
    target = run_id
    try:
        target = work() or run_id
    except (CampaignStateError, IllegalTransitionError):
        pass
    if is_htmx(request):
        from app.web.pages.campaigns import _progress_response

        return _progress_response(request, session, run.campaign_id)
    return see_other(f"/runs/{target}")


@router.post("/runs/{run_id}/cancel")
def run_cancel(
    request: Request, run_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Cancel a queued run or flag a running one."""

    def work() -> None:
        cj.cancel_run(jobs, run_id)

    return _run_action(request, session, run_id, work)


@router.post("/runs/{run_id}/requeue")
def run_requeue(
    request: Request, run_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Re-queue a failed / interrupted / cancelled run as a new run."""

    def work() -> int:
        return cj.requeue_run(jobs, run_id).id

    return _run_action(request, session, run_id, work)
