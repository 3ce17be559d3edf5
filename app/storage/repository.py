"""Explicit storage functions: every query the app needs lives here, not in web handlers.

Transactions: each function that writes is one transaction (:func:`transaction`). Called on
its own it commits on success and rolls back on any error, so nothing is half-written (e.g.
:func:`save_series` stores all channels or none); called inside a use case's
:func:`transaction` (:mod:`app.services`) it joins that one, which commits once at its end.
Pass a session with no pending changes of your own. Reads never commit.

Records returned are frozen dataclasses (:mod:`app.storage.records`), not ORM rows; the
converters ``*_record`` below are the only place rows and records meet. Timestamps are float
seconds since the Unix epoch.
"""

from __future__ import annotations

import hashlib
import math
import re
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np
from sqlalchemy import Select, delete, func, select, update
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.orm import Session

from app.core.calibration import DeviceCalibration, check_plausible_slopes
from app.core.conditions import HOLD_S
from app.core.control import StopRule
from app.storage import audit, series_codec
from app.storage.errors import (
    IllegalTransitionError,
    NotFoundError,
    SeriesIntegrityError,
    StorageError,
)
from app.storage.evidence import calibration_sha256, seal_campaign, seal_run
from app.storage.models import (
    DEVICE_KINDS,
    RUN_STATUSES,
    AnalysisRow,
    CalibrationRow,
    CampaignRow,
    DeviceRow,
    RunRow,
    SeriesRow,
    VelocityModelRow,
)
from app.storage.records import (
    Calibration,
    Campaign,
    Device,
    LoadedSeries,
    Page,
    Run,
    RunSpec,
    SeriesInfo,
    VelocityModel,
)

T = TypeVar("T")

#: Largest page a list function returns.
MAX_PAGE_SIZE = 1000

#: Run status state machine: status → statuses it may move to. Terminal statuses map to ∅.
#: ``queued → failed`` covers a run the runner rejects before starting it (e.g. device missing).
ALLOWED_TRANSITIONS: Mapping[str, frozenset[str]] = MappingProxyType(
    {
        "queued": frozenset({"running", "cancelled", "failed"}),
        "running": frozenset({"done", "failed", "cancelled", "interrupted"}),
        "done": frozenset(),
        "failed": frozenset(),
        "cancelled": frozenset(),
        "interrupted": frozenset(),
    }
)
TERMINAL_STATUSES: frozenset[str] = frozenset(
    s for s, nxt in ALLOWED_TRANSITIONS.items() if not nxt
)

#: One channel for :func:`save_series`: (time axis in s or None, values, units).
ChannelData = tuple[np.ndarray | None, np.ndarray, str]


# --- helpers ---------------------------------------------------------------------------------


#: Attempts of a write transaction that SQLite refused as busy (locked by another writer past
#: the busy timeout, or a read snapshot gone stale in WAL mode); waits double from the first.
BUSY_ATTEMPTS = 6
BUSY_FIRST_WAIT_S = 0.025


def _is_busy(exc: BaseException) -> bool:
    """Whether ``exc`` is SQLite's "database is locked" / "busy" (safe to run again)."""
    if not isinstance(exc, OperationalError):
        return False
    text = str(getattr(exc, "orig", exc)).lower()
    return "database is locked" in text or "database is busy" in text


#: ``session.info`` key counting the :func:`transaction` calls open on a session.
_OPEN_TRANSACTIONS = "driftguard.open_transactions"


def in_transaction(session: Session) -> bool:
    """Whether a :func:`transaction` is open on ``session`` (its writes commit at its end)."""
    return bool(session.info.get(_OPEN_TRANSACTIONS))


def transaction(session: Session, work: Callable[[], T]) -> T:
    """Run ``work`` then commit, as ONE transaction; roll back and re-raise on any error.

    The unit of work of a use case (:mod:`app.services`): every repository write inside
    ``work`` joins this transaction — it flushes (so later reads in ``work`` see it) but commits
    only when the outermost ``transaction`` returns, so a failure half-way leaves nothing
    stored and needs no compensating delete. Called inside another ``transaction`` it just runs
    ``work`` (the outer one commits or rolls back). A transaction SQLite refuses as busy is
    rolled back and ``work`` runs again from the start (up to :data:`BUSY_ATTEMPTS` times,
    waits doubling from :data:`BUSY_FIRST_WAIT_S`) — so ``work`` must only touch the store.
    """
    depth = int(session.info.get(_OPEN_TRANSACTIONS, 0))
    if depth:
        session.info[_OPEN_TRANSACTIONS] = depth + 1
        try:
            result = work()
            session.flush()
            return result
        finally:
            session.info[_OPEN_TRANSACTIONS] = depth
    wait_s = BUSY_FIRST_WAIT_S
    for attempt in range(BUSY_ATTEMPTS):
        session.info[_OPEN_TRANSACTIONS] = 1
        try:
            result = work()
            session.flush()
            session.commit()
            return result
        except BaseException as exc:
            session.rollback()
            if not _is_busy(exc) or attempt == BUSY_ATTEMPTS - 1:
                raise
            time.sleep(wait_s)
            wait_s *= 2
        finally:
            session.info.pop(_OPEN_TRANSACTIONS, None)
    raise AssertionError("unreachable")  # pragma: no cover


#: Every repository write is one :func:`transaction` (joining the caller's when one is open).
_write = transaction


#: Row ids and offsets are 64-bit signed integers in SQLite and PostgreSQL; a larger one cannot
#: name a row (and would overflow the driver).
MAX_ROW_ID = 2**63 - 1


def _get_row(session: Session, model: type[T], row_id: int, what: str) -> T:
    if not -MAX_ROW_ID - 1 <= row_id <= MAX_ROW_ID:
        raise NotFoundError(f"{what} {row_id} not found (ids are 64-bit integers)")
    row = session.get(model, row_id)
    if row is None:
        raise NotFoundError(f"{what} {row_id} not found")
    return row


def _check_page(limit: int, offset: int) -> None:
    if not 1 <= limit <= MAX_PAGE_SIZE:
        raise ValueError(f"limit must be in 1..{MAX_PAGE_SIZE}, got {limit}")
    if offset < 0:
        raise ValueError(f"offset must be ≥ 0, got {offset}")


def _page(
    session: Session,
    stmt: Select[Any],
    convert: Callable[[Any], T],
    *,
    limit: int,
    offset: int,
) -> Page[T]:
    _check_page(limit, offset)
    total = session.scalar(select(func.count()).select_from(stmt.order_by(None).subquery()))
    rows = session.scalars(stmt.limit(limit).offset(offset)).all()
    return Page(items=[convert(r) for r in rows], total=int(total or 0), limit=limit, offset=offset)


def _nan_to_none(value: float | None) -> float | None:
    return None if value is None or math.isnan(value) else float(value)


def _none_to_nan(value: float | None) -> float:
    return float("nan") if value is None else float(value)


# --- row → record converters -----------------------------------------------------------------


def device_record(row: DeviceRow) -> Device:
    """Convert a devices row to a :class:`Device`."""
    return Device(
        id=row.id,
        kind=row.kind,
        name=row.name,
        backend=row.backend,
        config=dict(row.config or {}),
        serial=row.serial,
        created_at=row.created_at,
    )


def calibration_record(row: CalibrationRow) -> Calibration:
    """Convert a calibrations row to a :class:`Calibration` (NULL R² → NaN)."""
    return Calibration(
        id=row.id,
        device_id=row.device_id,
        name=row.name,
        force_slope=row.force_slope,
        force_intercept=row.force_intercept,
        force_r2=_none_to_nan(row.force_r2),
        deformation_slope=row.deformation_slope,
        deformation_intercept=row.deformation_intercept,
        deformation_r2=_none_to_nan(row.deformation_r2),
        date=row.date,
        source=row.source,
        raw_data=None if row.raw_data is None else dict(row.raw_data),
        created_at=row.created_at,
    )


def velocity_model_record(row: VelocityModelRow) -> VelocityModel:
    """Convert a velocity_models row to a :class:`VelocityModel` (without the artefact bytes)."""
    return VelocityModel(
        id=row.id,
        name=row.name,
        sha256=row.sha256,
        size_bytes=len(row.artefact),
        metadata=dict(row.meta or {}),
        cv_mse_deg2=row.cv_mse_deg2,
        cv_r2=row.cv_r2,
        training_campaign_id=row.training_campaign_id,
        created_at=row.created_at,
    )


def campaign_record(row: CampaignRow) -> Campaign:
    """Convert a campaigns row to a :class:`Campaign`."""
    return Campaign(
        id=row.id,
        name=row.name,
        preset=row.preset,
        status=row.status,
        config=dict(row.config or {}),
        body_region=row.body_region,
        robot_device_id=row.robot_device_id,
        sensor_device_id=row.sensor_device_id,
        model_id=row.model_id,
        created_at=row.created_at,
        updated_at=row.updated_at,
    )


def run_record(row: RunRow) -> Run:
    """Convert a runs row to a :class:`Run`."""
    return Run(
        id=row.id,
        campaign_id=row.campaign_id,
        index_in_campaign=row.index_in_campaign,
        status=row.status,
        speed_deg_s=row.speed_deg_s,
        drift_ma_s=row.drift_ma_s,
        compensation=bool(row.compensation),
        repetition=row.repetition,
        conditions=dict(row.conditions or {}),
        stop_time_s=row.stop_time_s,
        stop_reason=row.stop_reason,
        error=row.error,
        log=row.log,
        metrics=None if row.metrics is None else dict(row.metrics),
        verdict=None if row.verdict is None else dict(row.verdict),
        deadline_misses=row.deadline_misses,
        queued_at=row.queued_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
        physical=bool(row.physical),
        device_cell_id=row.device_cell_id,
    )


def series_info(row: SeriesRow) -> SeriesInfo:
    """Convert a series row to a :class:`SeriesInfo` (metadata only, no samples)."""
    return SeriesInfo(
        run_id=row.run_id,
        channel=row.channel,
        dtype=row.dtype,
        codec=row.codec,
        n_samples=row.n_samples,
        t0_s=row.t0_s,
        rate_hz=row.rate_hz,
        units=row.units,
        sha256=row.sha256,
        time_codec=row.time_codec,
        stored_bytes=len(row.data) + (len(row.time) if row.time is not None else 0),
    )


# --- devices ---------------------------------------------------------------------------------


def create_device(
    session: Session,
    *,
    kind: str,
    name: str,
    backend: str,
    config: Mapping[str, Any] | None = None,
    serial: str | None = None,
) -> Device:
    """Add a robot or sensor. ``kind`` ∈ {"robot", "sensor"}; ``backend`` e.g. "sim", "ur"."""
    if kind not in DEVICE_KINDS:
        raise ValueError(f"device kind must be one of {DEVICE_KINDS}, got {kind!r}")
    row = DeviceRow(kind=kind, name=name, backend=backend, config=dict(config or {}), serial=serial)

    def work() -> Device:
        session.add(row)
        session.flush()
        return device_record(row)

    return _write(session, work)


def get_device(session: Session, device_id: int) -> Device:
    """The device ``device_id``; raises :class:`NotFoundError`."""
    return device_record(_get_row(session, DeviceRow, device_id, "device"))


def list_devices(
    session: Session, *, kind: str | None = None, limit: int = 100, offset: int = 0
) -> Page[Device]:
    """Devices by id, optionally of one ``kind``."""
    stmt = select(DeviceRow).order_by(DeviceRow.id)
    if kind is not None:
        stmt = stmt.where(DeviceRow.kind == kind)
    return _page(session, stmt, device_record, limit=limit, offset=offset)


def update_device(
    session: Session,
    device_id: int,
    *,
    name: str | None = None,
    backend: str | None = None,
    config: Mapping[str, Any] | None = None,
    serial: str | None = None,
) -> Device:
    """Change the given fields of a device (``None`` leaves a field as it is)."""

    def work() -> Device:
        row = _get_row(session, DeviceRow, device_id, "device")
        if name is not None:
            row.name = name
        if backend is not None:
            row.backend = backend
        if config is not None:
            row.config = dict(config)
        if serial is not None:
            row.serial = serial
        session.flush()
        return device_record(row)

    return _write(session, work)


def delete_device(session: Session, device_id: int) -> None:
    """Delete a device and its calibrations. Refused (StorageError) while a campaign uses it."""

    def work() -> None:
        _get_row(session, DeviceRow, device_id, "device")
        session.execute(delete(DeviceRow).where(DeviceRow.id == device_id))

    try:
        _write(session, work)
    except IntegrityError as exc:
        raise StorageError(f"device {device_id} is used by a campaign") from exc


# --- calibrations ----------------------------------------------------------------------------


def create_calibration(
    session: Session,
    *,
    device_id: int,
    name: str,
    force_slope: float,
    force_intercept: float,
    deformation_slope: float,
    deformation_intercept: float,
    force_r2: float | None = None,
    deformation_r2: float | None = None,
    date: str = "",
    source: str = "",
    raw_data: Mapping[str, Any] | None = None,
) -> Calibration:
    """Attach a calibration to a sensor device.

    Units: force slope N/count, intercept N; deformation slope mm/count, intercept mm (both vs
    Δcounts); R² dimensionless (None/NaN = unknown). ``date`` is an ISO date string.

    Raises:
        ImplausibleCalibrationError: a slope outside the device's plausible band (nothing is
            written; :func:`app.core.calibration.check_plausible_slopes`).
    """
    check_plausible_slopes(force_slope, deformation_slope)

    def work() -> Calibration:
        _get_row(session, DeviceRow, device_id, "device")
        row = CalibrationRow(
            device_id=device_id,
            name=name,
            force_slope=float(force_slope),
            force_intercept=float(force_intercept),
            force_r2=_nan_to_none(force_r2),
            deformation_slope=float(deformation_slope),
            deformation_intercept=float(deformation_intercept),
            deformation_r2=_nan_to_none(deformation_r2),
            date=date,
            source=source,
            raw_data=None if raw_data is None else dict(raw_data),
        )
        session.add(row)
        session.flush()
        row.sha256 = calibration_sha256(row)
        detail = {"sha256": row.sha256, "device_id": device_id, "name": name}
        audit.append(session, "system", "calibration.created", f"calibration:{row.id}", "", detail)
        return calibration_record(row)

    return _write(session, work)


def store_device_calibration(
    session: Session,
    *,
    device_id: int,
    calibration: DeviceCalibration,
    date: str = "",
    source: str | None = None,
    raw_data: Mapping[str, Any] | None = None,
) -> Calibration:
    """:func:`create_calibration` with a :class:`~app.core.calibration.DeviceCalibration`'s
    fits and name (``source``: its own unless given)."""
    return create_calibration(
        session,
        device_id=device_id,
        name=calibration.name,
        force_slope=calibration.force_fit.slope,
        force_intercept=calibration.force_fit.intercept,
        force_r2=calibration.force_fit.r2,
        deformation_slope=calibration.deformation_fit.slope,
        deformation_intercept=calibration.deformation_fit.intercept,
        deformation_r2=calibration.deformation_fit.r2,
        date=date,
        source=calibration.source if source is None else source,
        raw_data=raw_data,
    )


def get_calibration(session: Session, calibration_id: int) -> Calibration:
    """The calibration ``calibration_id``; raises :class:`NotFoundError`."""
    return calibration_record(_get_row(session, CalibrationRow, calibration_id, "calibration"))


def list_calibrations(
    session: Session, *, device_id: int | None = None, limit: int = 100, offset: int = 0
) -> Page[Calibration]:
    """Calibrations, newest first, optionally of one device."""
    stmt = select(CalibrationRow).order_by(
        CalibrationRow.created_at.desc(), CalibrationRow.id.desc()
    )
    if device_id is not None:
        stmt = stmt.where(CalibrationRow.device_id == device_id)
    return _page(session, stmt, calibration_record, limit=limit, offset=offset)


# --- velocity models -------------------------------------------------------------------------


def create_velocity_model(
    session: Session,
    *,
    name: str,
    artefact: bytes,
    metadata: Mapping[str, Any] | None = None,
    cv_mse_deg2: float | None = None,
    cv_r2: float | None = None,
    training_campaign_id: int | None = None,
) -> VelocityModel:
    """Store a trained model: ``artefact`` is the safetensors file's bytes (SHA-256 computed).

    ``cv_mse_deg2``: cross-validated MSE in deg²; ``cv_r2``: dimensionless.
    """
    blob = bytes(artefact)
    row = VelocityModelRow(
        name=name,
        artefact=blob,
        sha256=hashlib.sha256(blob).hexdigest(),
        meta=dict(metadata or {}),
        cv_mse_deg2=_nan_to_none(cv_mse_deg2),
        cv_r2=_nan_to_none(cv_r2),
        training_campaign_id=training_campaign_id,
    )

    def work() -> VelocityModel:
        if training_campaign_id is not None:
            _get_row(session, CampaignRow, training_campaign_id, "campaign")
        session.add(row)
        session.flush()
        detail = {"sha256": row.sha256, "name": name, "training_campaign_id": training_campaign_id}
        audit.append(session, "system", "model.created", f"model:{row.id}", "", detail)
        return velocity_model_record(row)

    return _write(session, work)


def get_velocity_model(session: Session, model_id: int) -> VelocityModel:
    """The model ``model_id`` (metadata; see :func:`load_velocity_model_artefact`)."""
    return velocity_model_record(_get_row(session, VelocityModelRow, model_id, "velocity model"))


def load_velocity_model_artefact(session: Session, model_id: int) -> bytes:
    """The safetensors bytes of a model, checked against its SHA-256."""
    row = _get_row(session, VelocityModelRow, model_id, "velocity model")
    if hashlib.sha256(row.artefact).hexdigest() != row.sha256:
        raise SeriesIntegrityError(f"velocity model {model_id}: artefact SHA-256 mismatch")
    return bytes(row.artefact)


def list_velocity_models(
    session: Session, *, limit: int = 100, offset: int = 0
) -> Page[VelocityModel]:
    """Models, newest first."""
    stmt = select(VelocityModelRow).order_by(
        VelocityModelRow.created_at.desc(), VelocityModelRow.id.desc()
    )
    return _page(session, stmt, velocity_model_record, limit=limit, offset=offset)


def delete_velocity_model(session: Session, model_id: int) -> None:
    """Delete a model. Refused (StorageError) while a campaign uses it."""

    def work() -> None:
        _get_row(session, VelocityModelRow, model_id, "velocity model")
        session.execute(delete(VelocityModelRow).where(VelocityModelRow.id == model_id))

    try:
        _write(session, work)
    except IntegrityError as exc:
        raise StorageError(f"velocity model {model_id} is used by a campaign") from exc


# --- campaigns -------------------------------------------------------------------------------


def create_campaign(
    session: Session,
    *,
    name: str,
    preset: str | None = None,
    config: Mapping[str, Any] | None = None,
    body_region: str | None = None,
    robot_device_id: int | None = None,
    sensor_device_id: int | None = None,
    model_id: int | None = None,
    status: str = "created",
    runs: Iterable[RunSpec] = (),
) -> Campaign:
    """Create a campaign, and (in the same transaction) its queued ``runs``, numbered 0, 1, …"""
    specs = list(runs)

    def work() -> Campaign:
        for ref, model, what in (
            (robot_device_id, DeviceRow, "device"),
            (sensor_device_id, DeviceRow, "device"),
            (model_id, VelocityModelRow, "velocity model"),
        ):
            if ref is not None:
                _get_row(session, model, ref, what)
        row = CampaignRow(
            name=name,
            preset=preset,
            status=status,
            config=dict(config or {}),
            body_region=body_region,
            robot_device_id=robot_device_id,
            sensor_device_id=sensor_device_id,
            model_id=model_id,
        )
        session.add(row)
        session.flush()
        _add_runs(session, row.id, specs)
        return campaign_record(row)

    return _write(session, work)


def get_campaign(session: Session, campaign_id: int) -> Campaign:
    """The campaign ``campaign_id``; raises :class:`NotFoundError`."""
    return campaign_record(_get_row(session, CampaignRow, campaign_id, "campaign"))


def list_campaigns(
    session: Session,
    *,
    status: str | None = None,
    name_contains: str | None = None,
    device_id: int | None = None,
    created_from_s: float | None = None,
    created_before_s: float | None = None,
    limit: int = 50,
    offset: int = 0,
) -> Page[Campaign]:
    """Campaigns, newest first (by id), optionally only those with one ``status``, a name
    containing ``name_contains`` (case-insensitive, taken literally: ``%`` and ``_`` are not
    wildcards), ``device_id`` as their robot or sensor, and created in
    [``created_from_s``, ``created_before_s``) (Unix s)."""
    stmt = select(CampaignRow).order_by(CampaignRow.id.desc())
    if status is not None:
        stmt = stmt.where(CampaignRow.status == status)
    if name_contains:
        pattern = "%" + re.sub(r"([\\%_])", r"\\\1", name_contains) + "%"
        stmt = stmt.where(CampaignRow.name.ilike(pattern, escape="\\"))
    if device_id is not None:
        stmt = stmt.where(
            (CampaignRow.robot_device_id == device_id) | (CampaignRow.sensor_device_id == device_id)
        )
    if created_from_s is not None:
        stmt = stmt.where(CampaignRow.created_at >= created_from_s)
    if created_before_s is not None:
        stmt = stmt.where(CampaignRow.created_at < created_before_s)
    return _page(session, stmt, campaign_record, limit=limit, offset=offset)


def count_runs_by_status(session: Session, campaign_id: int) -> dict[str, int]:
    """{status: number of runs} of one campaign (every status present, zeros included)."""
    counts = dict.fromkeys(RUN_STATUSES, 0)
    stmt = (
        select(RunRow.status, func.count())
        .where(RunRow.campaign_id == campaign_id)
        .group_by(RunRow.status)
    )
    for status, n in session.execute(stmt):
        counts[status] = int(n)
    return counts


def _delete_analyses(session: Session, subject_kind: str, ids) -> None:
    """Delete the analyses of these campaigns/runs (they have no foreign key to cascade: an
    id SQLite reuses must not inherit a deleted subject's analyses)."""
    session.execute(
        delete(AnalysisRow).where(
            AnalysisRow.subject_kind == subject_kind, AnalysisRow.subject_id.in_(ids)
        )
    )


def delete_campaign(session: Session, campaign_id: int) -> None:
    """Delete a campaign with its runs, their series (ON DELETE CASCADE) and the analyses of
    the campaign and its runs."""

    def work() -> None:
        _get_row(session, CampaignRow, campaign_id, "campaign")
        run_ids = select(RunRow.id).where(RunRow.campaign_id == campaign_id)
        _delete_analyses(session, "run", run_ids)
        _delete_analyses(session, "campaign", [campaign_id])
        session.execute(delete(CampaignRow).where(CampaignRow.id == campaign_id))

    _write(session, work)


# --- runs ------------------------------------------------------------------------------------


#: Longest phase name kept in the ``phase`` column (a longer one stays in the JSON only).
_PHASE_CHARS = 32


def _lenient(kind: str, value: Any, default: Any) -> Any:
    """One column value from a conditions value: ``default`` when absent, None when unusable."""
    if value is None:
        return default
    if kind == "text":
        return value if isinstance(value, str) and len(value) <= _PHASE_CHARS else None
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if kind == "int":
        if isinstance(value, int):  # exact, whatever its size
            return value if abs(value) < MAX_ROW_ID else None
        return int(value) if math.isfinite(value) and value == int(value) else None
    return float(value) if math.isfinite(value) else None


def condition_columns(conditions: Mapping[str, Any]) -> dict[str, Any]:
    """The run columns derived from a ``conditions`` object (migration 0005): the stop rule,
    hold, seed and phase, each with :class:`~app.core.conditions.RunConditions`' default when
    absent and NULL when its value is unusable — a column never refuses a write (the JSON is
    the record; :meth:`RunConditions.from_json` is where a bad value is named)."""
    rule = StopRule()
    return {
        "stop_current_a": _lenient("float", conditions.get("stop_current_a"), rule.threshold_a),
        "stop_signal": _lenient("text", conditions.get("stop_signal"), rule.signal),
        "median_window": _lenient("int", conditions.get("median_window"), rule.median_window),
        "hold_s": _lenient("float", conditions.get("hold_s"), HOLD_S),
        "seed": _lenient("int", conditions.get("seed"), None),
        "phase": _lenient("text", conditions.get("phase"), None),
    }


def _add_runs(session: Session, campaign_id: int, specs: Sequence[RunSpec]) -> list[RunRow]:
    next_index = session.scalar(
        select(func.coalesce(func.max(RunRow.index_in_campaign) + 1, 0)).where(
            RunRow.campaign_id == campaign_id
        )
    )
    rows = []
    for spec in specs:
        index = spec.index_in_campaign
        if index is None:
            index = int(next_index or 0)
        next_index = max(int(next_index or 0), index + 1)
        rows.append(
            RunRow(
                campaign_id=campaign_id,
                index_in_campaign=index,
                status="queued",
                speed_deg_s=float(spec.speed_deg_s),
                drift_ma_s=float(spec.drift_ma_s),
                compensation=bool(spec.compensation),
                repetition=int(spec.repetition),
                conditions=dict(spec.conditions),
                **condition_columns(spec.conditions),
                physical=bool(spec.physical),
                device_cell_id=spec.device_cell_id,
                queued_at=time.time(),
            )
        )
    session.add_all(rows)
    session.flush()
    return rows


def create_runs(session: Session, campaign_id: int, specs: Iterable[RunSpec]) -> list[Run]:
    """Queue runs in a campaign (one transaction). Unnumbered specs continue after the highest
    ``index_in_campaign``; a duplicate index raises :class:`StorageError`."""
    spec_list = list(specs)

    def work() -> list[Run]:
        _get_row(session, CampaignRow, campaign_id, "campaign")
        return [run_record(r) for r in _add_runs(session, campaign_id, spec_list)]

    try:
        return _write(session, work)
    except IntegrityError as exc:
        raise StorageError(f"campaign {campaign_id}: duplicate index_in_campaign") from exc


def create_run(session: Session, campaign_id: int, spec: RunSpec) -> Run:
    """Queue one run (see :func:`create_runs`)."""
    return create_runs(session, campaign_id, [spec])[0]


def get_run(session: Session, run_id: int) -> Run:
    """The run ``run_id``; raises :class:`NotFoundError`."""
    return run_record(_get_row(session, RunRow, run_id, "run"))


def list_runs(
    session: Session,
    *,
    campaign_id: int | None = None,
    status: str | Sequence[str] | None = None,
    phase: str | None = None,
    stop_signal: str | None = None,
    seed: int | None = None,
    limit: int = 100,
    offset: int = 0,
) -> Page[Run]:
    """Runs ordered by campaign then ``index_in_campaign``, filtered by campaign and/or status
    (one status or several) and by the condition columns ``phase``, ``stop_signal`` and
    ``seed`` (all given must hold)."""
    stmt = select(RunRow).order_by(RunRow.campaign_id, RunRow.index_in_campaign, RunRow.id)
    if campaign_id is not None:
        stmt = stmt.where(RunRow.campaign_id == campaign_id)
    for column, value in ((RunRow.phase, phase), (RunRow.stop_signal, stop_signal)):
        if value is not None:
            stmt = stmt.where(column == value)
    if seed is not None:
        stmt = stmt.where(RunRow.seed == int(seed))
    if status is not None:
        wanted = [status] if isinstance(status, str) else list(status)
        stmt = stmt.where(RunRow.status.in_(wanted))
    return _page(session, stmt, run_record, limit=limit, offset=offset)


def check_transition(current: str, new: str) -> None:
    """Raise :class:`IllegalTransitionError` unless ``current → new`` is allowed."""
    if new not in ALLOWED_TRANSITIONS:
        raise IllegalTransitionError(f"unknown run status {new!r}")
    allowed = ALLOWED_TRANSITIONS.get(current, frozenset())
    if new not in allowed:
        options = ", ".join(sorted(allowed)) or "none: it is final"
        raise IllegalTransitionError(
            f"run status cannot go {current!r} → {new!r} (allowed from {current!r}: {options})"
        )


def transition_run(
    session: Session,
    run_id: int,
    new_status: str,
    *,
    expected: str | None = None,
    now_s: float | None = None,
    **fields: Any,
) -> Run:
    """Move a run to ``new_status`` if the state machine allows it, atomically.

    The UPDATE is conditional on the status read (compare-and-set), so two workers cannot both
    start the same run: the loser gets :class:`IllegalTransitionError`. ``expected`` (optional)
    asserts the current status. ``running`` sets ``started_at``; a terminal status sets
    ``finished_at`` (``now_s``, default now). ``fields`` may set ``error``, ``stop_time_s``,
    ``stop_reason``, ``metrics``, ``verdict``, ``deadline_misses``, ``device_cell_id``.
    """
    allowed_fields = {
        "error",
        "stop_time_s",
        "stop_reason",
        "metrics",
        "verdict",
        "deadline_misses",
        "device_cell_id",
    }
    unknown = set(fields) - allowed_fields
    if unknown:
        raise TypeError(f"transition_run got unexpected fields {sorted(unknown)}")
    now = time.time() if now_s is None else float(now_s)

    def work() -> Run:
        current = session.scalar(select(RunRow.status).where(RunRow.id == run_id))
        if current is None:
            raise NotFoundError(f"run {run_id} not found")
        if expected is not None and current != expected:
            raise IllegalTransitionError(
                f"run {run_id} is {current!r}, expected {expected!r} (→ {new_status!r})"
            )
        check_transition(current, new_status)
        values: dict[str, Any] = {"status": new_status, **fields}
        if new_status == "running":
            values["started_at"] = now
        if new_status in TERMINAL_STATUSES:
            values["finished_at"] = now
        result = session.execute(
            update(RunRow)
            .where(RunRow.id == run_id, RunRow.status == current)
            .values(**values)
            .execution_options(synchronize_session=False)
        )
        if result.rowcount != 1:  # type: ignore[attr-defined]
            raise IllegalTransitionError(
                f"run {run_id} changed status concurrently (was {current!r}, wanted {new_status!r})"
            )
        row = _get_row(session, RunRow, run_id, "run")
        session.refresh(row)
        if new_status in TERMINAL_STATUSES:
            _seal_and_log(session, row, f"run.{new_status}")
        return run_record(row)

    return _write(session, work)


def _seal_and_log(session: Session, row: RunRow, action: str, **detail: Any) -> str:
    """Seal a finished run and record the seal in the audit log (the caller's transaction)."""
    sha = seal_run(session, row)
    entry = {"sha256": sha, "campaign_id": row.campaign_id, "status": row.status, **detail}
    audit.append(session, "system", action, f"run:{row.id}", "", entry)
    session.flush()
    return sha


def start_run(session: Session, run_id: int, *, device_cell_id: str | None = None) -> Run:
    """queued → running."""
    extra = {} if device_cell_id is None else {"device_cell_id": device_cell_id}
    return transition_run(session, run_id, "running", expected="queued", **extra)


def finish_run(
    session: Session,
    run_id: int,
    *,
    stop_time_s: float | None,
    stop_reason: str | None,
    metrics: Mapping[str, Any] | None = None,
    verdict: Mapping[str, Any] | None = None,
    deadline_misses: int = 0,
) -> Run:
    """running → done, with the results (``stop_time_s`` in s from run start)."""
    return transition_run(
        session,
        run_id,
        "done",
        stop_time_s=stop_time_s,
        stop_reason=stop_reason,
        metrics=None if metrics is None else dict(metrics),
        verdict=None if verdict is None else dict(verdict),
        deadline_misses=int(deadline_misses),
    )


def reassess_run_verdicts(
    session: Session, verdicts: Mapping[int, Mapping[str, Any]], note: str
) -> int:
    """Replace the verdicts of done runs (``{run_id: verdict}``) in one transaction, appending
    ``note`` and the new label to each changed run's log; returns how many changed. A run that
    is not ``done`` is left alone (its verdict is not final)."""

    def work() -> int:
        changed = 0
        for run_id, verdict in verdicts.items():
            row = session.get(RunRow, run_id)
            if row is None or row.status != "done" or row.verdict == dict(verdict):
                continue
            old = (row.verdict or {}).get("label")
            row.verdict = dict(verdict)
            row.log = (row.log or "") + f"{note}: verdict {old} -> {verdict.get('label')}\n"
            _seal_and_log(
                session, row, "run.reassessed", previous_sha256=row.evidence_sha256, note=note
            )
            changed += 1
        return changed

    return _write(session, work)


def fail_run(session: Session, run_id: int, error: str) -> Run:
    """queued/running → failed, recording ``error`` (e.g. a traceback)."""
    return transition_run(session, run_id, "failed", error=error)


def cancel_run(session: Session, run_id: int) -> Run:
    """queued/running → cancelled."""
    return transition_run(session, run_id, "cancelled")


def interrupt_run(session: Session, run_id: int, error: str | None = None) -> Run:
    """running → interrupted (worker stopped, e-stop, lost connection…)."""
    extra = {} if error is None else {"error": error}
    return transition_run(session, run_id, "interrupted", **extra)


def append_run_log(session: Session, run_id: int, text: str) -> None:
    """Append ``text`` to a run's log (a newline is added if missing)."""
    line = text if text.endswith("\n") else text + "\n"

    def work() -> None:
        result = session.execute(
            update(RunRow)
            .where(RunRow.id == run_id)
            .values(log=RunRow.log + line)
            .execution_options(synchronize_session=False)
        )
        if result.rowcount != 1:  # type: ignore[attr-defined]
            raise NotFoundError(f"run {run_id} not found")

    _write(session, work)


def delete_run(session: Session, run_id: int) -> None:
    """Delete a run, its series (ON DELETE CASCADE) and its analyses."""

    def work() -> None:
        _get_row(session, RunRow, run_id, "run")
        _delete_analyses(session, "run", [run_id])
        session.execute(delete(RunRow).where(RunRow.id == run_id))

    _write(session, work)


# --- series ----------------------------------------------------------------------------------


def _series_row(
    run_id: int,
    channel: str,
    data: ChannelData,
    time_cache: dict[int, series_codec.EncodedTime],
) -> SeriesRow:
    """Encode one channel. ``time_cache`` (keyed by ``id`` of the time array, valid while the
    caller holds the arrays) encodes a time axis shared by several channels only once."""
    t_s, values, units = data
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"channel {channel!r}: values must be 1-D, got shape {arr.shape}")
    enc = series_codec.encode(arr, kind="auto")
    row = SeriesRow(
        run_id=run_id,
        channel=channel,
        dtype=enc.dtype,
        codec=enc.codec,
        n_samples=enc.n,
        units=units,
        sha256=enc.sha256,
        data=enc.blob,
    )
    if t_s is not None:
        t = np.asarray(t_s, dtype=np.float64)
        if t.shape != arr.shape:
            raise ValueError(
                f"channel {channel!r}: time axis has {t.shape} samples, values {arr.shape}"
            )
        et = time_cache.get(id(t_s))
        if et is None:
            et = time_cache[id(t_s)] = series_codec.encode_time(t)
        row.t0_s, row.rate_hz, row.time_codec = et.t0_s, et.rate_hz, et.codec
        if et.series is not None:
            row.time, row.time_sha256 = et.series.blob, et.series.sha256
    return row


def save_series(
    session: Session,
    run_id: int,
    channels: Mapping[str, ChannelData],
    *,
    replace: bool = False,
) -> list[SeriesInfo]:
    """Store several channels of a run in one transaction: all of them or none.

    ``channels``: name → (time axis in s or None, 1-D values, units). Every channel is encoded
    before anything is written. An existing channel raises :class:`StorageError` unless
    ``replace=True`` (then it is overwritten in the same transaction).
    """

    def work() -> list[SeriesInfo]:
        _get_row(session, RunRow, run_id, "run")
        time_cache: dict[int, series_codec.EncodedTime] = {}
        rows = [_series_row(run_id, name, data, time_cache) for name, data in channels.items()]
        if replace and rows:
            session.execute(
                delete(SeriesRow).where(
                    SeriesRow.run_id == run_id, SeriesRow.channel.in_(list(channels))
                )
            )
        session.add_all(rows)
        session.flush()
        return [series_info(r) for r in rows]

    try:
        return _write(session, work)
    except IntegrityError as exc:
        raise StorageError(
            f"run {run_id}: a channel already exists (pass replace=True to overwrite)"
        ) from exc


def _series_row_for(session: Session, run_id: int, channel: str) -> SeriesRow:
    row = session.scalars(
        select(SeriesRow).where(SeriesRow.run_id == run_id, SeriesRow.channel == channel)
    ).one_or_none()
    if row is None:
        raise NotFoundError(f"run {run_id} has no channel {channel!r}")
    return row


def load_series(session: Session, run_id: int, channel: str) -> LoadedSeries:
    """(t_s or None, values, units) of one channel, decoded and SHA-256 checked."""
    row = _series_row_for(session, run_id, channel)
    values = series_codec.decode(
        row.data, dtype=row.dtype, codec=row.codec, n=row.n_samples, sha256=row.sha256
    )
    t_s = None
    if row.time_codec is not None:
        t_s = series_codec.decode_time(
            n=row.n_samples,
            codec=row.time_codec,
            t0_s=row.t0_s,
            rate_hz=row.rate_hz,
            blob=row.time,
            sha256=row.time_sha256,
        )
    return LoadedSeries(t_s=t_s, values=values, units=row.units)


def list_series(session: Session, run_id: int) -> list[SeriesInfo]:
    """The channels of a run (name, dtype, codec, n, time axis, units, SHA-256), by name."""
    stored = func.length(SeriesRow.data) + func.coalesce(func.length(SeriesRow.time), 0)
    stmt = (
        select(
            SeriesRow.run_id,
            SeriesRow.channel,
            SeriesRow.dtype,
            SeriesRow.codec,
            SeriesRow.n_samples,
            SeriesRow.t0_s,
            SeriesRow.rate_hz,
            SeriesRow.units,
            SeriesRow.sha256,
            SeriesRow.time_codec,
            stored.label("stored_bytes"),
        )
        .where(SeriesRow.run_id == run_id)
        .order_by(SeriesRow.channel)
    )
    return [SeriesInfo(**row._asdict()) for row in session.execute(stmt)]


# --- additions for the job queue and the web service (issue 4) ------------------------------


#: Campaign statuses at which it is sealed (again after a re-queue finishes).
CAMPAIGN_FINAL_STATUSES = frozenset({"done", "failed", "cancelled"})


def _seal_campaign_and_log(session: Session, row: CampaignRow, action: str) -> str:
    sha = seal_campaign(session, row)
    audit.append(session, "system", action, f"campaign:{row.id}", "", {"sha256": sha})
    session.flush()
    return sha


def set_campaign_status_if(
    session: Session, campaign_id: int, expected: Iterable[str], new_status: str
) -> Campaign | None:
    """Compare-and-set a campaign's status: move to ``new_status`` only if the current status is
    one of ``expected``. Returns the updated campaign, or None when another writer got there
    first (or the status was not expected). Raises :class:`NotFoundError` for a missing id."""
    wanted = list(expected)

    def work() -> Campaign | None:
        _get_row(session, CampaignRow, campaign_id, "campaign")
        result = session.execute(
            update(CampaignRow)
            .where(CampaignRow.id == campaign_id, CampaignRow.status.in_(wanted))
            .values(status=new_status, updated_at=time.time())
            .execution_options(synchronize_session=False)
        )
        if result.rowcount != 1:  # type: ignore[attr-defined]
            return None
        row = _get_row(session, CampaignRow, campaign_id, "campaign")
        session.refresh(row)
        if new_status in CAMPAIGN_FINAL_STATUSES:
            _seal_campaign_and_log(session, row, f"campaign.{new_status}")
        return campaign_record(row)

    return _write(session, work)


def update_campaign(
    session: Session,
    campaign_id: int,
    *,
    model_id: int | None = None,
    config_updates: Mapping[str, Any] | None = None,
) -> Campaign:
    """Set a campaign's velocity model (``None`` leaves it) and/or merge ``config_updates`` into
    its config (top-level keys replaced)."""

    def work() -> Campaign:
        row = _get_row(session, CampaignRow, campaign_id, "campaign")
        if model_id is not None:
            _get_row(session, VelocityModelRow, model_id, "velocity model")
            row.model_id = model_id
        if config_updates:
            row.config = {**(row.config or {}), **dict(config_updates)}
        row.updated_at = time.time()
        session.flush()
        return campaign_record(row)

    return _write(session, work)


def update_velocity_model_scores(
    session: Session,
    model_id: int,
    *,
    cv_mse_deg2: float | None,
    cv_r2: float | None,
    metadata_updates: Mapping[str, Any] | None = None,
) -> VelocityModel:
    """Record a model's cross-validation scores (MSE in deg², R²) and merge ``metadata_updates``
    into its metadata (the artefact bytes are not touched)."""

    def work() -> VelocityModel:
        row = _get_row(session, VelocityModelRow, model_id, "velocity model")
        row.cv_mse_deg2 = _nan_to_none(cv_mse_deg2)
        row.cv_r2 = _nan_to_none(cv_r2)
        if metadata_updates:
            row.meta = {**(row.meta or {}), **dict(metadata_updates)}
        session.flush()
        return velocity_model_record(row)

    return _write(session, work)


def import_recorded_runs(
    session: Session,
    campaign_id: int,
    items: Sequence[tuple[RunSpec, Mapping[str, ChannelData], Mapping[str, Any]]],
) -> list[Run]:
    """Store already-recorded runs (e.g. uploaded bundles) as ``done`` runs, with their series,
    in ONE transaction: every run and channel, or nothing.

    ``items``: (spec, channels as for :func:`save_series`, results) where results may hold
    ``stop_time_s``, ``stop_reason``, ``metrics``, ``verdict``.
    """

    def work() -> list[Run]:
        _get_row(session, CampaignRow, campaign_id, "campaign")
        rows = _add_runs(session, campaign_id, [spec for spec, _, _ in items])
        now = time.time()
        for row, (_, channels, results) in zip(rows, items, strict=True):
            row.status = "done"
            row.started_at = row.finished_at = now
            row.stop_time_s = results.get("stop_time_s")
            row.stop_reason = results.get("stop_reason")
            row.metrics = None if results.get("metrics") is None else dict(results["metrics"])
            row.verdict = None if results.get("verdict") is None else dict(results["verdict"])
            time_cache: dict[int, series_codec.EncodedTime] = {}
            session.add_all(
                [_series_row(row.id, name, data, time_cache) for name, data in channels.items()]
            )
        session.flush()
        for row in rows:
            _seal_and_log(session, row, "run.imported")
        _seal_campaign_and_log(
            session, _get_row(session, CampaignRow, campaign_id, "campaign"), "campaign.imported"
        )
        return [run_record(r) for r in rows]

    try:
        return _write(session, work)
    except IntegrityError as exc:
        raise StorageError(f"campaign {campaign_id}: could not import runs ({exc.orig})") from exc


# --- additions for the sim-vs-real mismatch analysis (issue 5) -------------------------------


def update_run_conditions(session: Session, run_id: int, updates: Mapping[str, Any]) -> Run:
    """Merge ``updates`` into a run's conditions (top-level keys replaced; any status).

    For results attached to a run after the fact (e.g. ``conditions["mismatch"]``); the run's
    recorded conditions themselves are never changed by callers."""

    def work() -> Run:
        row = _get_row(session, RunRow, run_id, "run")
        row.conditions = {**(row.conditions or {}), **dict(updates)}
        for name, value in condition_columns(row.conditions).items():
            setattr(row, name, value)
        session.flush()
        return run_record(row)

    return _write(session, work)
