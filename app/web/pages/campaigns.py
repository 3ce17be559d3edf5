"""Campaign pages: list, new-campaign form, live progress, summary (Fig. 9/10), allowable drift.

``GET /campaigns/{id}`` is one view with two renders: the full page, or (``HX-Request``) only
the progress fragment, which polls itself every second while the campaign is active and comes
back without its ``hx-trigger`` once the campaign is done, failed or cancelled.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Form, Query, Request
from pydantic import ValidationError

from app.analysis.allowable_drift import prediction_band
from app.analysis.iso15066 import BODY_REGIONS, DEFAULT_REGION
from app.core.control import StopRule
from app.jobs import breach as breach_jobs
from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignStateError, PlanError
from app.jobs.headline import stored as stored_headline
from app.services import analyses as analysis_requests
from app.services import notes as notes_service
from app.services import summaries
from app.storage import repository as repo
from app.storage.errors import IllegalTransitionError
from app.storage.models import RUN_STATUSES
from app.storage.records import Campaign, Run
from app.web import run_table
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.pages.common import (
    PAGE_SIZE,
    PageInputError,
    PageRoute,
    clean,
    is_htmx,
    query_id,
    region,
    render,
    see_other,
)
from app.web.schemas import CampaignIn
from app.web.search import CampaignSearch, SearchError

router = APIRouter(route_class=PageRoute)

#: Most runs listed in a campaign's run table (a note says when more exist).
MAX_RUN_ROWS = 500

PRESET_LABELS = {
    "paper-replication": "Paper replication",
    "custom": "Custom",
    "upload": "Uploaded recordings",
}


# --- helpers ---------------------------------------------------------------------------------


def _float_list(text: str) -> list[float]:
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p.strip()]
    return [float(p) for p in parts]


def _opt_int(text: str) -> int | None:
    text = text.strip()
    return int(text) if text else None


def _form_options(session) -> dict[str, Any]:
    """Choices of the new-campaign form: devices, models, regions."""
    robots = repo.list_devices(session, kind="robot", limit=repo.MAX_PAGE_SIZE).items
    sensors = repo.list_devices(session, kind="sensor", limit=repo.MAX_PAGE_SIZE).items
    models = repo.list_velocity_models(session, limit=repo.MAX_PAGE_SIZE).items
    calibrations = [
        (d, repo.list_calibrations(session, device_id=d.id, limit=repo.MAX_PAGE_SIZE).items)
        for d in sensors
    ]
    return {
        "robots": robots,
        "sensors": sensors,
        "calibrations": [(d, cals) for d, cals in calibrations if cals],
        "models": models,
        "regions": list(BODY_REGIONS.values()),
        "preset_labels": PRESET_LABELS,
    }


DEFAULT_FORM = {
    "name": "Paper replication",
    "preset": "paper-replication",
    "body_region": DEFAULT_REGION,
    "robot_device_id": "",
    "sensor_device_id": "",
    "calibration_id": "",
    "model_id": "",
    "repetitions": "3",
    "seed": "0",
    "hold_s": "7",
    "speeds_deg_s": "4",
    "drifts_ma_s": "0, 30, 60, 90",
    "compensation": ["off"],
    "calibration_speeds_deg_s": "1, 3, 5, 7",
    "evaluation_speed_deg_s": "4",
    "stop_current_a": "1.75",
}


def _campaign_context(session, campaign: Campaign, view: TableView | None = None) -> dict[str, Any]:
    """What the progress fragment shows: progress, runs (latest attempts, filtered and sorted
    as ``view`` says), stages."""
    view = view or TableView()
    prog = cj.progress(session, campaign.id)
    runs = cj.all_runs(session, campaign.id)
    latest = cj.latest_attempts(runs)
    shown = run_table.table(latest, view.filter, view.sort, view.descending)
    stage_names = prog["stages"]
    current = stage_names.index(prog["stage"]) if prog["stage"] in stage_names else None
    steps = []
    for i, name in enumerate(stage_names):
        if campaign.status == "done" or (current is not None and i < current):
            state = "complete"
        elif current == i:
            state = "current"
        else:
            state = "pending"
        steps.append({"name": name, "state": state})
    requeueable = [r for r in latest if r.status in cj.REQUEUEABLE]
    return {
        "campaign": campaign,
        "progress": prog,
        "runs": shown[:MAX_RUN_ROWS],
        "n_runs_filtered": len(latest) - len(shown),
        "view": view,
        "table_choices": run_table.choices(latest),
        "sort_keys": {k: v[0] for k, v in run_table.SORT_KEYS.items()},
        "n_runs_hidden": max(0, len(shown) - MAX_RUN_ROWS),
        "superseded": len(runs) - len(latest),
        "steps": steps,
        "can_cancel": campaign.status not in (*cj.FINAL_CAMPAIGN_STATUSES, "cancelling"),
        "can_requeue": bool(requeueable) and campaign.status not in ("created", "cancelling"),
        "n_requeueable": len(requeueable),
        "polling": bool(prog["active"]),
        "preset_label": PRESET_LABELS.get(campaign.preset or "", campaign.preset or "—"),
        "region": region(campaign.body_region),
    }


@dataclass(frozen=True)
class TableView:
    """How the campaign page's run table is filtered and sorted, and the query that says so
    (kept by the page's live refresh)."""

    filter: run_table.RunFilter = field(default_factory=run_table.RunFilter)
    sort: str = "index"
    descending: bool = False
    query: str = ""


def _number(name: str, text: str | None) -> float | None:
    if text is None or not text.strip():
        return None
    try:
        value = float(text)
    except ValueError:
        raise PageInputError(f"query.{name}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise PageInputError(f"query.{name}: {text!r} is not a finite number")
    return value


def _table_view(
    speed: str | None,
    drift: str | None,
    comp: str | None,
    status: str | None,
    verdict: str | None,
    phase: str | None,
    sort: str | None,
    direction: str | None,
) -> TableView:
    if comp not in (None, "", "on", "off"):
        raise PageInputError(f"query.comp: {comp!r} is not 'on' or 'off'")
    if status and status not in RUN_STATUSES:
        raise PageInputError(f"query.status: {status!r} is not one of {', '.join(RUN_STATUSES)}")
    if verdict and verdict not in run_table.VERDICT_LABELS:
        raise PageInputError(
            f"query.verdict: {verdict!r} is not one of {', '.join(run_table.VERDICT_LABELS)}"
        )
    if sort and sort not in run_table.SORT_KEYS:
        raise PageInputError(f"query.sort: {sort!r} is not one of {', '.join(run_table.SORT_KEYS)}")
    if direction not in (None, "", "asc", "desc"):
        raise PageInputError(f"query.dir: {direction!r} is not 'asc' or 'desc'")
    f = run_table.RunFilter(
        speed_deg_s=_number("speed", speed),
        drift_ma_s=_number("drift", drift),
        compensation=None if not comp else comp == "on",
        status=status or None,
        verdict=verdict or None,
        phase=phase or None,
    )
    params = {
        "speed": speed,
        "drift": drift,
        "comp": comp,
        "status": status,
        "verdict": verdict,
        "phase": phase,
        "sort": sort,
        "dir": direction,
    }
    kept = {k: v for k, v in params.items() if v}
    return TableView(
        filter=f,
        sort=sort or "index",
        descending=direction == "desc",
        query=("?" + urlencode(kept)) if kept else "",
    )


def _progress_response(
    request: Request, session, campaign_id: int, message: str = "", view: TableView | None = None
):
    campaign = repo.get_campaign(session, campaign_id)
    ctx = _campaign_context(session, campaign, view)
    ctx["message"] = message
    ctx["notes"] = notes_service.list_notes(session, "campaign", campaign_id)
    if is_htmx(request):
        return render(request, "campaigns/_progress.html", ctx)
    return render(request, "campaigns/detail.html", ctx)


# --- list and create -------------------------------------------------------------------------


@router.get("/")
def home() -> Any:
    return see_other("/campaigns")


@router.get("/campaigns")
def campaign_list(
    request: Request,
    session: SessionDep,
    user: CurrentUser,
    page: Annotated[int, Query(ge=1, le=10**9)] = 1,
    status: Annotated[str | None, Query()] = None,
    q: Annotated[str | None, Query()] = None,
    device_id: Annotated[str | None, Query()] = None,
    created_from: Annotated[str | None, Query()] = None,
    created_to: Annotated[str | None, Query()] = None,
):
    """Campaigns, newest first, ``PAGE_SIZE`` per page; searched by name, device and creation
    date (the same search as ``GET /api/v1/campaigns``; a value it cannot follow is a 422)."""
    status = status or None
    try:
        search = CampaignSearch(
            q.strip() if q and q.strip() else None,
            query_id("device_id", device_id, "device"),
            _day("created_from", created_from),
            _day("created_to", created_to),
        )
    except (PageInputError, SearchError) as exc:
        return render(request, "error.html", {"detail": str(exc)}, status_code=422)
    p = repo.list_campaigns(
        session,
        status=status,
        limit=PAGE_SIZE,
        offset=(page - 1) * PAGE_SIZE,
        **search.repo_kwargs(),
    )
    rows = [{"campaign": c, "progress": cj.progress(session, c.id)} for c in p.items]
    n_pages = max(1, math.ceil(p.total / PAGE_SIZE))
    keep = "&".join(x for x in (f"status={status}" if status else "", search.query()) if x)
    return render(
        request,
        "campaigns/list.html",
        {
            "rows": rows,
            "total": p.total,
            "page": page,
            "n_pages": n_pages,
            "status": status,
            "search": search,
            "keep": keep,
            "devices": repo.list_devices(session, limit=repo.MAX_PAGE_SIZE).items,
            "preset_labels": PRESET_LABELS,
        },
    )


def _day(name: str, text: str | None) -> dt.date | None:
    if not text:
        return None
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise PageInputError(f"query.{name}: {text!r} is not a date (YYYY-MM-DD)") from None


@router.get("/campaigns/new")
def campaign_new(request: Request, session: SessionDep, user: CurrentUser):
    """The new-campaign form ("Paper replication" preset or custom)."""
    options = _form_options(session)
    form = dict(DEFAULT_FORM)
    sim_robot = next((d for d in options["robots"] if d.backend == "sim"), None)
    sim_sensor = next((d for d in options["sensors"] if d.backend == "sim"), None)
    form["robot_device_id"] = str(sim_robot.id) if sim_robot else ""
    form["sensor_device_id"] = str(sim_sensor.id) if sim_sensor else ""
    return render(request, "campaigns/new.html", {"form": form, "errors": {}, **options})


@router.post("/campaigns")
def campaign_create(
    request: Request,
    session: SessionDep,
    jobs: JobsDep,
    user: CurrentUser,
    name: Annotated[str, Form()] = "",
    preset: Annotated[str, Form()] = "paper-replication",
    body_region: Annotated[str, Form()] = DEFAULT_REGION,
    robot_device_id: Annotated[str, Form()] = "",
    sensor_device_id: Annotated[str, Form()] = "",
    calibration_id: Annotated[str, Form()] = "",
    model_id: Annotated[str, Form()] = "",
    repetitions: Annotated[str, Form()] = "3",
    seed: Annotated[str, Form()] = "0",
    hold_s: Annotated[str, Form()] = "7",
    speeds_deg_s: Annotated[str, Form()] = "4",
    drifts_ma_s: Annotated[str, Form()] = "0, 30, 60, 90",
    compensation: Annotated[list[str] | None, Form()] = None,
    calibration_speeds_deg_s: Annotated[str, Form()] = "1, 3, 5, 7",
    evaluation_speed_deg_s: Annotated[str, Form()] = "4",
    stop_current_a: Annotated[str, Form()] = "1.75",
):
    """Create the campaign from the form and queue it; back to the form with errors if not."""
    form = {
        "name": name,
        "preset": preset,
        "body_region": body_region,
        "robot_device_id": robot_device_id,
        "sensor_device_id": sensor_device_id,
        "calibration_id": calibration_id,
        "model_id": model_id,
        "repetitions": repetitions,
        "seed": seed,
        "hold_s": hold_s,
        "speeds_deg_s": speeds_deg_s,
        "drifts_ma_s": drifts_ma_s,
        "compensation": list(compensation or []),
        "calibration_speeds_deg_s": calibration_speeds_deg_s,
        "evaluation_speed_deg_s": evaluation_speed_deg_s,
        "stop_current_a": stop_current_a,
    }
    errors: dict[str, str] = {}
    body: dict[str, Any] = {"name": name.strip(), "preset": preset, "body_region": body_region}
    parsers = {
        "robot_device_id": _opt_int,
        "sensor_device_id": _opt_int,
        "calibration_id": _opt_int,
        "model_id": _opt_int,
        "repetitions": int,
        "seed": int,
        "hold_s": float,
        "speeds_deg_s": _float_list,
        "drifts_ma_s": _float_list,
        "calibration_speeds_deg_s": _float_list,
        "evaluation_speed_deg_s": float,
        "stop_current_a": float,
    }
    for key, parse in parsers.items():
        try:
            body[key] = parse(str(form[key]))
        except ValueError:
            errors[key] = f"not a number: {form[key]!r}"
    comp = [c == "on" for c in form["compensation"] if c in ("off", "on")]
    body["compensation"] = sorted(set(comp)) or [False]
    if preset == "custom" and not form["compensation"]:
        errors["compensation"] = "tick compensation off, on or both"
    if not errors:
        try:
            campaign_in = CampaignIn(**body)
        except ValidationError as exc:
            for e in exc.errors():
                loc = e.get("loc") or ("form",)
                errors.setdefault(str(loc[0]), e.get("msg", "invalid"))
    if not errors:
        try:
            campaign = cj.create_campaign(session, campaign_in.to_request())
        except PlanError as exc:
            errors[exc.field] = exc.detail
    if errors:
        ctx = {"form": form, "errors": errors, **_form_options(session)}
        return render(request, "campaigns/new.html", ctx, status_code=422)
    cj.queue_campaign(jobs, campaign.id)
    return see_other(f"/campaigns/{campaign.id}")


# --- detail and live progress ----------------------------------------------------------------


@router.get("/campaigns/{campaign_id}")
def campaign_detail(
    request: Request,
    campaign_id: int,
    session: SessionDep,
    user: CurrentUser,
    speed: Annotated[str | None, Query(max_length=32)] = None,
    drift: Annotated[str | None, Query(max_length=32)] = None,
    comp: Annotated[str | None, Query(max_length=8)] = None,
    status: Annotated[str | None, Query(max_length=32)] = None,
    verdict: Annotated[str | None, Query(max_length=32)] = None,
    phase: Annotated[str | None, Query(max_length=64)] = None,
    sort: Annotated[str | None, Query(max_length=32)] = None,
    direction: Annotated[str | None, Query(alias="dir", max_length=8)] = None,
):
    """The campaign page; with ``HX-Request`` only its (self-polling) progress fragment. The
    run table keeps the runs the query's filters name (``speed`` °/s, ``drift`` mA/s, ``comp``
    on/off, ``status``, ``verdict``, ``phase``) in the order of ``sort`` (``dir`` asc/desc)."""
    try:
        view = _table_view(speed, drift, comp, status, verdict, phase, sort, direction)
    except PageInputError as exc:
        return render(request, "error.html", {"detail": str(exc)}, status_code=422)
    return _progress_response(request, session, campaign_id, view=view)


def _action(request: Request, session, campaign_id: int, work) -> Any:
    repo.get_campaign(session, campaign_id)
    try:
        message = work()
    except (CampaignStateError, IllegalTransitionError) as exc:
        message = f"Not possible: {exc}"
    if not is_htmx(request):
        return see_other(f"/campaigns/{campaign_id}")
    return _progress_response(request, session, campaign_id, message)


@router.post("/campaigns/{campaign_id}/cancel")
def campaign_cancel(
    request: Request, campaign_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Cancel the campaign (queued runs cancelled, running ones flagged)."""

    def work() -> str:
        cj.cancel_campaign(jobs, campaign_id)
        return "Cancel requested: queued runs are cancelled, running runs stop."

    return _action(request, session, campaign_id, work)


@router.post("/campaigns/{campaign_id}/requeue")
def campaign_requeue(
    request: Request, campaign_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Re-queue every failed / interrupted / cancelled run (as new runs)."""

    def work() -> str:
        new = cj.requeue(jobs, campaign_id)
        return f"Re-queued {len(new)} run(s)."

    return _action(request, session, campaign_id, work)


# --- summary ---------------------------------------------------------------------------------


def _representatives(rows: list[dict[str, Any]], runs: list[Run]) -> list[dict[str, Any]]:
    """One run per condition (the first repetition) for the Fig. 9-style traces."""
    by_id = {r.id: r for r in runs}
    out = []
    for row in rows:
        if not row["run_ids"]:  # every run of the condition is invalid
            continue
        rid = min(row["run_ids"])
        run = by_id[rid]
        out.append(
            {
                "run_id": rid,
                "drift_ma_s": row["drift_ma_s"],
                "compensation": row["compensation"],
                "speed_deg_s": row["speed_deg_s"],
                "stop_time_s": run.stop_time_s,
            }
        )
    return out


@router.get("/campaigns/{campaign_id}/summary")
def campaign_summary(request: Request, campaign_id: int, session: SessionDep, user: CurrentUser):
    """Fig. 10-style plot, results table with pass/fail and margins, Fig. 9-style traces."""
    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.latest_attempts(cj.all_runs(session, campaign_id))
    rows = summaries.condition_table(runs, campaign.body_region)
    reg = region(campaign.body_region)
    for row in rows:
        qs, tr = row["quasi_static_margin_min_n"], row["transient_margin_min_n"]
        row["quasi_static_margin_pct"] = None if qs is None else qs / reg.force_quasi_static_n * 100
        row["transient_margin_pct"] = (
            None if tr is None or not reg.force_transient_n else tr / reg.force_transient_n * 100
        )
    n_eval = len(summaries.evaluation_runs(runs))
    prog = cj.progress(session, campaign_id)
    return render(
        request,
        "campaigns/summary.html",
        {
            "campaign": campaign,
            "progress": prog,
            "rows": rows,
            "region": reg,
            "n_eval_runs": n_eval,
            "fig10": clean(rows),
            "force_limit": {
                "force_n": reg.force_quasi_static_n,
                "label": f"{reg.name}: quasi-static limit {reg.force_quasi_static_n:.0f} N",
            },
            "representatives": clean(_representatives(rows, runs)),
            "stop_current_a": float(
                campaign.config.get("request", {}).get("stop_current_a", StopRule().threshold_a)
            ),
            "gains": campaign.config.get("gains"),
            "preset_label": PRESET_LABELS.get(campaign.preset or "", campaign.preset or "—"),
        },
    )


# --- allowable drift -------------------------------------------------------------------------


@router.get("/campaigns/{campaign_id}/allowable-drift")
def campaign_allowable_drift(
    request: Request, campaign_id: int, session: SessionDep, user: CurrentUser
):
    """I_ss vs F fit with the limit and the 95 % prediction band; paper-style and conservative
    numbers; the twin breach search loads as a fragment."""
    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.latest_attempts(cj.all_runs(session, campaign_id))
    reg = region(campaign.body_region)
    analysis = None
    band = None
    problem = None
    try:
        analysis = clean(summaries.allowable_drift(runs, campaign.body_region))
        points = analysis["points"]
        band = clean(
            prediction_band(
                [p["force_n"] for p in points],
                [p["current_a"] for p in points],
                reg.force_quasi_static_n,
                analysis["confidence"],
            )
        )
    except (ValueError, ZeroDivisionError) as exc:
        problem = str(exc)
    return render(
        request,
        "campaigns/allowable_drift.html",
        {
            "campaign": campaign,
            "region": reg,
            "analysis": analysis,
            "band": band,
            "problem": problem,
            "headline": stored_headline(session, campaign.id),
        },
    )


@router.post("/campaigns/{campaign_id}/allowable-drift/compute")
def campaign_compute_headline(campaign_id: int, jobs: JobsDep, user: CurrentUser):
    """Queue the headline D* of a done campaign, then back to the page (303)."""
    try:
        analysis_requests.request_headline(jobs, campaign_id, n_runs=jobs.headline_mc_runs or 2000)
    except ValueError:
        pass  # the page says the campaign is not done
    return see_other(f"/campaigns/{campaign_id}/allowable-drift")


@router.get("/campaigns/{campaign_id}/allowable-drift/breach")
def campaign_breach_search(
    request: Request, campaign_id: int, session: SessionDep, user: CurrentUser
):
    """Fragment: the twin's breach search as stored on the campaign (a background job,
    :mod:`app.jobs.breach`): the result, a self-refreshing note while it runs, or a button."""
    campaign = repo.get_campaign(session, campaign_id)
    return render(
        request,
        "campaigns/_breach.html",
        {"state": breach_jobs.stored(session, campaign.id), "campaign": campaign},
    )


@router.post("/campaigns/{campaign_id}/allowable-drift/breach")
def campaign_queue_breach_search(
    request: Request, campaign_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Queue the twin breach search; the fragment (htmx) or back to the page (303)."""
    repo.get_campaign(session, campaign_id)  # 404 for an unknown campaign
    analysis_requests.request_breach_search(jobs, campaign_id)
    if is_htmx(request):
        session.expire_all()
        return campaign_breach_search(request, campaign_id, session, user)
    return see_other(f"/campaigns/{campaign_id}/allowable-drift")
