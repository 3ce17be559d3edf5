"""Device pages: robots and sensors with their configuration; a sensor's calibrations with the
fits, R² and (when uploaded) the indentation-test points; the calibration-CSV upload form."""

from __future__ import annotations

import csv
import io
from typing import Annotated

from fastapi import APIRouter, File, Form, Request, UploadFile

from app.analysis.calibration_fit import CalibrationDataError
from app.core.calibration import ImplausibleCalibrationError
from app.storage import repository as repo
from app.storage.records import Calibration
from app.web.deps import CurrentUser, SessionDep
from app.web.pages.common import PageRoute, clean, render, see_other
from app.web.problems import ApiProblem
from app.web.routes.devices import upload_calibration

router = APIRouter(route_class=PageRoute)


@router.get("/devices")
def device_list(request: Request, session: SessionDep, user: CurrentUser):
    """Robots and sensors."""
    devices = repo.list_devices(session, limit=repo.MAX_PAGE_SIZE).items
    latest = {}
    for d in devices:
        if d.kind == "sensor":
            page = repo.list_calibrations(session, device_id=d.id, limit=1)
            latest[d.id] = page.items[0] if page.items else None
    return render(
        request,
        "devices/list.html",
        {
            "robots": [d for d in devices if d.kind == "robot"],
            "sensors": [d for d in devices if d.kind == "sensor"],
            "latest": latest,
        },
    )


def _points(cal: Calibration) -> dict[str, list[float]] | None:
    """The indentation-test points of an uploaded calibration (None if not kept)."""
    raw = cal.raw_data or {}
    text = raw.get("csv")
    if not text:
        return None
    rows = csv.DictReader(io.StringIO(text.lstrip("\ufeff")))
    out: dict[str, list[float]] = {"counts": [], "force": [], "deformation": []}
    for row in rows:
        r = {(k or "").strip(): (v or "").strip() for k, v in row.items()}
        counts = r.get("delta_counts") or r.get("counts")
        try:
            c, f, d = float(counts or ""), float(r["force_n"]), float(r["deformation_mm"])
        except (KeyError, ValueError):
            continue
        out["counts"].append(c)
        out["force"].append(f)
        out["deformation"].append(d)
    return out if out["counts"] else None


def _detail(request: Request, session, device_id: int, *, errors=None, message="", status=200):
    device = repo.get_device(session, device_id)
    cals = []
    if device.kind == "sensor":
        for c in repo.list_calibrations(session, device_id=device_id, limit=100).items:
            cals.append({"cal": c, "points": clean(_points(c))})
    campaigns = [
        c
        for c in repo.list_campaigns(session, limit=repo.MAX_PAGE_SIZE).items
        if device_id in (c.robot_device_id, c.sensor_device_id)
    ]
    chart = None
    if cals:
        c = cals[0]["cal"]
        chart = clean(
            {
                "points": cals[0]["points"],
                "force_fit": [c.force_slope, c.force_intercept],
                "deformation_fit": [c.deformation_slope, c.deformation_intercept],
                "force_r2": c.force_r2,
                "deformation_r2": c.deformation_r2,
                "name": c.name,
            }
        )
    return render(
        request,
        "devices/detail.html",
        {
            "device": device,
            "calibrations": cals,
            "campaigns": campaigns,
            "chart": chart,
            "errors": errors or {},
            "message": message,
        },
        status_code=status,
    )


@router.get("/devices/{device_id}")
def device_detail(request: Request, device_id: int, session: SessionDep, user: CurrentUser):
    """A device: configuration; for a sensor its calibrations and the upload form."""
    return _detail(request, session, device_id)


@router.post("/devices/{device_id}/calibrations")
def device_upload_calibration(
    request: Request,
    device_id: int,
    session: SessionDep,
    user: CurrentUser,
    file: Annotated[UploadFile | None, File()] = None,
    name: Annotated[str, Form()] = "",
    date: Annotated[str, Form()] = "",
):
    """Fit and store a calibration from an indentation-test CSV (the API's upload logic)."""
    device = repo.get_device(session, device_id)
    errors: dict[str, str] = {}
    if device.kind != "sensor":
        errors["file"] = f"device {device_id} is a {device.kind}, not a sensor"
    elif file is None or not file.filename:
        errors["file"] = "choose a CSV file (columns delta_counts, force_n, deformation_mm)"
    if not errors:
        try:
            upload_calibration(
                device_id, session, user, file=file, name=name.strip() or None, date=date.strip()
            )
        except (CalibrationDataError, ImplausibleCalibrationError) as exc:
            errors["file"] = str(exc)
        except ApiProblem as exc:
            errors["file"] = exc.detail
    if errors:
        return _detail(request, session, device_id, errors=errors, status=422)
    return see_other(f"/devices/{device_id}#calibrations")
