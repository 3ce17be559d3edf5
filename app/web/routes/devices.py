"""Devices (robots, sensors) and sensor calibrations, incl. a calibration-CSV upload."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated, Literal

from fastapi import File, Form, Query, UploadFile

from app.analysis.calibration_fit import load_calibration_csv
from app.core.calibration import CALIBRATION_PRESETS
from app.devices.stored_config import DeviceConfigError, validate_device
from app.storage import repository as repo
from app.web.deps import CurrentUser, PageDep, SessionDep, SettingsDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.schemas import CalibrationIn, CalibrationOut, DeviceIn, DeviceOut, PageOut

router = one_hop_router(tags=["devices"])

#: Largest calibration CSV accepted (bytes).
MAX_CALIBRATION_CSV_BYTES = 5 * 1024 * 1024


@router.get("/devices", response_model=PageOut[DeviceOut])
def list_devices(
    session: SessionDep,
    page: PageDep,
    user: CurrentUser,
    kind: Annotated[Literal["robot", "sensor"] | None, Query()] = None,
) -> PageOut[DeviceOut]:
    p = repo.list_devices(session, kind=kind, limit=page.limit, offset=page.offset)
    return PageOut(
        items=[DeviceOut.of(d) for d in p.items], total=p.total, limit=p.limit, offset=p.offset
    )


@router.post("/devices", response_model=DeviceOut, status_code=201)
def create_device(
    body: DeviceIn, session: SessionDep, settings: SettingsDep, user: CurrentUser
) -> DeviceOut:
    """Register a robot or sensor. Hardware backends (robots ``ur``, ``fake-ur``; sensors
    ``fdc2214``) must carry a valid driver config; a bad one is refused naming the field. A
    robot's host or a sensor's network port must be on the server's allow-list
    (``DRIFTGUARD_DEVICE_HOSTS``)."""
    try:
        validate_device(
            body.kind, body.backend, body.config, allowed_hosts=settings.device_host_list
        )
    except DeviceConfigError as exc:
        raise ApiProblem(
            422, "validation-error", "Invalid device config", str(exc), field="body.config"
        ) from None
    return DeviceOut.of(repo.create_device(session, **body.model_dump()))


@router.get("/devices/{device_id}", response_model=DeviceOut)
def get_device(device_id: int, session: SessionDep, user: CurrentUser) -> DeviceOut:
    return DeviceOut.of(repo.get_device(session, device_id))


def _sensor(session, device_id: int) -> None:
    if repo.get_device(session, device_id).kind != "sensor":
        raise ApiProblem(
            422,
            "validation-error",
            "Invalid request",
            f"path.device_id: device {device_id} is not a sensor",
            field="path.device_id",
        )


@router.get("/devices/{device_id}/calibrations", response_model=PageOut[CalibrationOut])
def list_calibrations(
    device_id: int, session: SessionDep, page: PageDep, user: CurrentUser
) -> PageOut[CalibrationOut]:
    """A sensor's calibrations, newest first (the newest is used by new campaigns)."""
    repo.get_device(session, device_id)
    p = repo.list_calibrations(session, device_id=device_id, limit=page.limit, offset=page.offset)
    return PageOut(
        items=[CalibrationOut.of(c) for c in p.items],
        total=p.total,
        limit=p.limit,
        offset=p.offset,
    )


@router.post("/devices/{device_id}/calibrations", response_model=CalibrationOut, status_code=201)
def create_calibration(
    device_id: int, body: CalibrationIn, session: SessionDep, user: CurrentUser
) -> CalibrationOut:
    """Attach known coefficients (e.g. a published preset) to a sensor."""
    _sensor(session, device_id)
    return CalibrationOut.of(
        repo.create_calibration(session, device_id=device_id, **body.model_dump())
    )


@router.post(
    "/devices/{device_id}/calibrations/presets/{preset}",
    response_model=CalibrationOut,
    status_code=201,
)
def create_preset_calibration(
    device_id: int,
    preset: Literal[tuple(CALIBRATION_PRESETS)],  # type: ignore[valid-type]
    session: SessionDep,
    user: CurrentUser,
) -> CalibrationOut:
    """Attach a named calibration (``paper-2023-fig7``: the paper's published fits, §3.2; note
    they disagree with its own Fig. 10, see the README) to a sensor; its ``notes`` go into
    ``source``."""
    _sensor(session, device_id)
    cal = CALIBRATION_PRESETS[preset]
    return CalibrationOut.of(
        repo.store_device_calibration(
            session,
            device_id=device_id,
            calibration=cal,
            source=f"preset {cal.name}: {cal.source}; {cal.notes}",
        )
    )


@router.post(
    "/devices/{device_id}/calibrations/upload", response_model=CalibrationOut, status_code=201
)
def upload_calibration(
    device_id: int,
    session: SessionDep,
    user: CurrentUser,
    file: Annotated[UploadFile, File(description="indentation-test CSV")],
    name: Annotated[str | None, Form(max_length=200)] = None,
    date: Annotated[str, Form(max_length=32)] = "",
) -> CalibrationOut:
    """Fit force and deformation vs Δcounts from an indentation-test CSV (columns
    ``delta_counts``, ``force_n``, ``deformation_mm``) and store the fit with its data and R²."""
    _sensor(session, device_id)
    filename = Path(file.filename or "").name
    if filename in ("", ".", ".."):
        filename = "calibration.csv"  # a name that is a path or nothing: the file's content counts
    data = file.file.read(MAX_CALIBRATION_CSV_BYTES + 1)
    if len(data) > MAX_CALIBRATION_CSV_BYTES:
        raise ApiProblem(
            413,
            "too-large",
            "File too large",
            f"file: {filename} exceeds {MAX_CALIBRATION_CSV_BYTES} bytes",
            field="body.file",
        )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / filename
        path.write_bytes(data)
        cal = load_calibration_csv(path, name=name or Path(filename).stem, date=date)
    text = data.decode("utf-8-sig", errors="replace")
    return CalibrationOut.of(
        repo.store_device_calibration(
            session,
            device_id=device_id,
            calibration=cal,
            date=date,
            raw_data={"file": filename, "csv": text},
        )
    )


@router.get("/calibrations/{calibration_id}", response_model=CalibrationOut)
def get_calibration(calibration_id: int, session: SessionDep, user: CurrentUser) -> CalibrationOut:
    return CalibrationOut.of(repo.get_calibration(session, calibration_id))
