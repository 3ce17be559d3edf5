"""Sweep pages: the list with a form to queue one, and a sweep's P(exceed) against drift rate
with its 95 % bands (the same checks as ``POST /api/v1/sweeps``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Form, Request
from fastapi.responses import RedirectResponse
from pydantic import ValidationError

from app.jobs import sweeps as sweep_jobs
from app.storage import sweeps as store
from app.web.deps import CurrentUser, JobsDep, SessionDep
from app.web.pages.common import PageRoute, render
from app.web.problems import ApiProblem
from app.web.routes.sweeps import SweepIn, spec_from_body

router = APIRouter(route_class=PageRoute)


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.replace(";", ",").split(",") if x.strip()]


def _list(request: Request, session, form: dict, errors: dict, status_code: int = 200):
    items, _ = store.list_sweeps(session, limit=100)
    return render(
        request,
        "sweeps/list.html",
        {"sweeps": items, "form": form, "errors": errors},
        status_code=status_code,
    )


@router.get("/sweeps")
def sweep_list(request: Request, session: SessionDep, user: CurrentUser):
    """Sweeps, newest first, with the queue form."""
    return _list(request, session, {}, {})


@router.post("/sweeps")
def sweep_queue(
    request: Request,
    session: SessionDep,
    jobs: JobsDep,
    user: CurrentUser,
    drift_ma_s: Annotated[str, Form()] = "0, 30, 60, 90, 120, 180, 240",
    speeds_deg_s: Annotated[str, Form()] = "2, 4, 6",
    runs_per_point: Annotated[str, Form()] = "1000",
    compensation: Annotated[list[str] | None, Form()] = None,
    seed: Annotated[str, Form()] = "0",
):
    """Queue a sweep from the form; on success go to its page."""
    form: dict[str, Any] = {
        "drift_ma_s": drift_ma_s,
        "speeds_deg_s": speeds_deg_s,
        "runs_per_point": runs_per_point,
        "compensation": compensation or [],
        "seed": seed,
    }
    errors: dict[str, str] = {}
    body = None
    try:
        body = SweepIn(
            drift_ma_s=_floats(drift_ma_s),
            speeds_deg_s=_floats(speeds_deg_s),
            runs_per_point=int(runs_per_point),
            compensation=compensation or [],
            seed=int(seed),
        )
        spec = spec_from_body(body)
    except ValidationError as exc:
        for e in exc.errors():
            errors[str((e.get("loc") or ("form",))[0])] = e.get("msg", "invalid")
    except ApiProblem as exc:
        errors["form"] = exc.detail
    except ValueError as exc:
        errors["form"] = f"numbers only: {exc}"
    if errors or body is None:
        return _list(request, session, form, errors, status_code=422)
    sweep_id = sweep_jobs.submit(jobs, spec, chunk_runs=body.chunk_runs)
    return RedirectResponse(f"/sweeps/{sweep_id}", status_code=303)


@router.get("/sweeps/{sweep_id}")
def sweep_detail(request: Request, sweep_id: int, session: SessionDep, user: CurrentUser):
    """A sweep's state and, once merged, its curve and table."""
    info = store.get_sweep(session, sweep_id)
    return render(request, "sweeps/detail.html", {"sweep": info, "summary": info["summary"]})
