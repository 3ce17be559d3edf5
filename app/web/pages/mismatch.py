"""Sim-vs-real mismatch pages of a campaign and of a run (issue 5).

``GET /campaigns/{id}/mismatch`` and ``GET /runs/{id}/mismatch``: one view, two renders — the
full page, or (``HX-Request``) only the status fragment. The fragment polls itself every second
while the analysis is queued or running and comes back without its ``hx-trigger`` once it is
done or failed, then shows the verdict, the effects (parameters with units and uncertainty,
ΔBIC, plausibility, explanation), the channel × phase significance table, the located windows,
RMS before/after against the noise floor, and Plotly overlays and residuals (drawn from the
packed overlays of :mod:`app.jobs.mismatch`). ``POST`` on the same paths queues the analysis
(the fragment with htmx, else a 303 back to the page).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from app.jobs import mismatch as mj
from app.services import analyses as analysis_requests
from app.services import mismatch_view as mview
from app.storage import repository as repo
from app.vocabulary import shown, shown_unit
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.pages.common import PageRoute, clean, is_htmx, render, see_other

router = APIRouter(route_class=PageRoute)

#: Located windows listed on the page (the analysis keeps at most 40).
MAX_WINDOWS = 40

VERDICT_CLASSES = {"none": "ok", "explained": "warn", "unexplained": "bad"}


def _context(session, scope: str, target_id: int, message: str = "") -> dict[str, Any]:
    if scope == "campaign":
        campaign = repo.get_campaign(session, target_id)
        run = None
        n_done = len(mj.campaign_done_runs(session, target_id))
        can_run = n_done > 0
        cannot = "" if can_run else "This campaign has no done run yet: nothing to analyse."
        subject = f"campaign {campaign.id} “{campaign.name}”"
    else:
        run = repo.get_run(session, target_id)
        campaign = repo.get_campaign(session, run.campaign_id)
        n_done = 1 if run.status == "done" else 0
        can_run = run.status == "done"
        cannot = "" if can_run else f"Run {run.id} is {run.status}: only a done run is analysed."
        subject = f"run {run.id} of campaign {campaign.id} “{campaign.name}”"
    entry = mj.analysis_entry(session, scope, target_id)
    status = entry.get("status") if entry else None
    ctx: dict[str, Any] = {
        "scope": scope,
        "target_id": target_id,
        "campaign": campaign,
        "run": run,
        "subject": subject,
        "base_url": f"/{scope}s/{target_id}/mismatch",
        "api_url": f"/api/v1/{scope}s/{target_id}/mismatch",
        "entry": entry,
        "status": status,
        "polling": status in ("queued", "running"),
        "can_run": can_run and status not in ("queued", "running"),
        "cannot": cannot,
        "n_done": n_done,
        "message": message,
        "result": None,
    }
    if entry and status == "done" and entry.get("result"):
        ctx.update(_result_context(entry, ctx["api_url"]))
    return ctx


def _result_context(entry: dict[str, Any], api_url: str) -> dict[str, Any]:
    result = entry["result"]
    by_name = result.get("run_ids_by_name") or {}
    phases, sig_rows = mview.significance_rows(result)
    windows = [
        {**w, "run_id": by_name.get(w.get("run"))}
        for w in (result.get("located") or [])[:MAX_WINDOWS]
    ]
    packed = entry.get("overlays") or []
    default = _default_overlay(packed, result)
    units_si = (result.get("units") or {}).get("channels") or {}
    chart = {
        "overlay": _shown(_rounded(mj.unpack_overlays([default])[0]), units_si)
        if default
        else None,
        "runs": [{"run": o.get("run"), "run_id": o.get("run_id")} for o in packed],
        "default_index": packed.index(default) if default else 0,
        "api_url": api_url,
        "noise_floor": {
            ch: shown(v, units_si.get(ch, ""))[0]
            for ch, v in (result.get("noise_floor") or {}).items()
        },
        "units": {ch: shown_unit(u)[1] for ch, u in units_si.items()},
        "phases": result.get("phases") or {},
        "phase_names": result.get("phase_names") or {},
        "labels": mview.CHANNEL_LABELS,
        "located": windows,
    }
    base = result.get("baseline_parameters") or {}
    base_units = (result.get("units") or {}).get("baseline_parameters") or {}
    base_rows = [
        {
            "name": k,
            "value": shown(v, base_units.get(k, ""))[0],
            "sd": shown((result.get("baseline_uncertainty") or {}).get(k), base_units.get(k, ""))[
                0
            ],
            "final": shown(
                (result.get("final_baseline_parameters") or {}).get(k), base_units.get(k, "")
            )[0],
            "unit": shown_unit(base_units.get(k, ""))[1],
        }
        for k, v in base.items()
    ]
    verdict = result.get("verdict")
    return {
        "result": result,
        "verdict": verdict,
        "verdict_class": VERDICT_CLASSES.get(str(verdict), "muted"),
        "verdict_text": mview.VERDICT_TEXT.get(str(verdict), ""),
        "effects": mview.effect_rows(result),
        "phases": phases,
        "phase_names": result.get("phase_names") or {},
        "sig_rows": sig_rows,
        "cell_threshold": (result.get("thresholds") or {}).get("cell_z"),
        "windows": windows,
        "n_windows": len(result.get("located") or []),
        "rms_rows": mview.rms_rows(result),
        "base_rows": base_rows,
        "unexplained": result.get("unexplained") or [],
        "analysed_runs": list(by_name.items()),
        "chart": clean(chart),
        "fmt": mview.fmt,
    }


def _shown(overlay: dict[str, Any], units_si: dict[str, str]) -> dict[str, Any]:
    """The overlay's angle channels in degrees (every value list but the times)."""
    out = dict(overlay)
    for ch, d in overlay.items():
        if isinstance(d, dict) and shown_unit(units_si.get(ch, ""))[0] != 1.0:
            out[ch] = {k: (v if k == "t_s" else shown(v, units_si[ch])[0]) for k, v in d.items()}
    return out


def _default_overlay(packed: list[dict[str, Any]], result: dict[str, Any]):
    """The run shown first: the one with the strongest located window."""
    if not packed:
        return None
    located = result.get("located") or []
    name = located[0].get("run") if located else None
    return next((o for o in packed if o.get("run") == name), packed[0])


def _rounded(overlay: dict[str, Any], sig: int = 7) -> dict[str, Any]:
    """Overlay lists rounded to ``sig`` significant digits (the page's JSON stays small; the
    residuals are separate lists, so they keep their own precision)."""
    out: dict[str, Any] = {}
    for k, v in overlay.items():
        if isinstance(v, dict):
            out[k] = {
                name: [None if x is None else float(f"{x:.{sig}g}") for x in values]
                for name, values in v.items()
            }
        else:
            out[k] = v
    return out


def _respond(request: Request, session, scope: str, target_id: int, message: str = ""):
    ctx = _context(session, scope, target_id, message)
    if is_htmx(request):
        return render(request, "mismatch/_status.html", ctx)
    return render(request, "mismatch/page.html", ctx)


def _queue(request: Request, session, scope: str, target_id: int, work):
    # existence first: an unknown id answers the HTML 404 page
    if scope == "campaign":
        repo.get_campaign(session, target_id)
    else:
        repo.get_run(session, target_id)
    message = ""
    try:
        work()
    except mj.MismatchRequestError as exc:
        message = f"Not possible: {exc.detail}"
    if not is_htmx(request):
        return see_other(f"/{scope}s/{target_id}/mismatch")
    session.expire_all()  # the task wrote with its own session
    return _respond(request, session, scope, target_id, message)


@router.get("/campaigns/{campaign_id}/mismatch")
def campaign_mismatch(request: Request, campaign_id: int, session: SessionDep, user: CurrentUser):
    """The campaign's mismatch analysis (its done runs as one case)."""
    return _respond(request, session, "campaign", campaign_id)


@router.post("/campaigns/{campaign_id}/mismatch")
def campaign_mismatch_queue(
    request: Request, campaign_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Queue the campaign's mismatch analysis."""
    return _queue(
        request,
        session,
        "campaign",
        campaign_id,
        lambda: analysis_requests.request_campaign_mismatch(jobs, campaign_id),
    )


@router.get("/runs/{run_id}/mismatch")
def run_mismatch(request: Request, run_id: int, session: SessionDep, user: CurrentUser):
    """One run's mismatch analysis."""
    return _respond(request, session, "run", run_id)


@router.post("/runs/{run_id}/mismatch")
def run_mismatch_queue(
    request: Request, run_id: int, session: SessionDep, jobs: JobsDep, user: CurrentUser
):
    """Queue one run's mismatch analysis."""
    return _queue(
        request,
        session,
        "run",
        run_id,
        lambda: analysis_requests.request_run_mismatch(jobs, run_id),
    )
