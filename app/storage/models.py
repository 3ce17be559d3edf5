"""SQLAlchemy 2 typed ORM rows (the database schema). No engine or session is made here.

Conventions: timestamps are float seconds since the Unix epoch (UTC), ``*_s``/``*_hz``/``*_deg_s``
name the unit of a column; JSON columns hold plain dicts. Constraint names follow
:data:`NAMING_CONVENTION` so Alembic (batch mode on SQLite) can address them.

These rows are storage details: the rest of the app uses the records and functions in
:mod:`app.storage.repository`.
"""

from __future__ import annotations

import time
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    Double,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

NAMING_CONVENTION: dict[str, str] = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

#: Allowed values of ``runs.status`` (enforced by a CHECK constraint).
RUN_STATUSES: tuple[str, ...] = ("queued", "running", "done", "failed", "cancelled", "interrupted")
#: Allowed values of ``devices.kind``.
DEVICE_KINDS: tuple[str, ...] = ("robot", "sensor")


def _in_list(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


def _now_s() -> float:
    """Current time, float seconds since the Unix epoch."""
    return time.time()


class Base(DeclarativeBase):
    """Declarative base with the project's constraint naming convention."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class DeviceRow(Base):
    """A robot or a sensor (twin or real), with its backend's configuration."""

    __tablename__ = "devices"
    __table_args__ = (CheckConstraint(_in_list("kind", DEVICE_KINDS), name="kind"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    name: Mapped[str] = mapped_column(String(200))
    #: e.g. ``"sim"``, ``"ur"``, ``"fdc2214-serial"``.
    backend: Mapped[str] = mapped_column(String(64))
    config: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    serial: Mapped[str | None] = mapped_column(String(128))
    created_at: Mapped[float] = mapped_column(Double, default=_now_s)


class CalibrationRow(Base):
    """Force (N) and deformation (mm) vs Δcounts linear fits of one sensor device."""

    __tablename__ = "calibrations"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    #: N per count, N, dimensionless (NULL = unknown).
    force_slope: Mapped[float] = mapped_column(Double)
    force_intercept: Mapped[float] = mapped_column(Double)
    force_r2: Mapped[float | None] = mapped_column(Double)
    #: mm per count, mm, dimensionless (NULL = unknown).
    deformation_slope: Mapped[float] = mapped_column(Double)
    deformation_intercept: Mapped[float] = mapped_column(Double)
    deformation_r2: Mapped[float | None] = mapped_column(Double)
    #: ISO date of the indentation test (may be empty).
    date: Mapped[str] = mapped_column(String(32), default="")
    source: Mapped[str] = mapped_column(Text, default="")
    raw_data: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    created_at: Mapped[float] = mapped_column(Double, default=_now_s)
    #: Hex SHA-256 of the calibration's values (:func:`app.storage.evidence.calibration_sha256`).
    sha256: Mapped[str | None] = mapped_column(String(64))


class VelocityModelRow(Base):
    """A trained velocity network: the safetensors file's bytes and its cross-validation scores."""

    __tablename__ = "velocity_models"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    artefact: Mapped[bytes] = mapped_column(LargeBinary)
    #: Hex SHA-256 of ``artefact``.
    sha256: Mapped[str] = mapped_column(String(64))
    #: Column ``metadata`` (the attribute name is reserved by SQLAlchemy).
    meta: Mapped[dict[str, Any]] = mapped_column("metadata", JSON, default=dict)
    #: Cross-validated mean squared error, deg²; and R² (dimensionless).
    cv_mse_deg2: Mapped[float | None] = mapped_column(Double)
    cv_r2: Mapped[float | None] = mapped_column(Double)
    #: use_alter: campaigns ↔ velocity_models reference each other.
    training_campaign_id: Mapped[int | None] = mapped_column(
        ForeignKey("campaigns.id", ondelete="SET NULL", use_alter=True), index=True
    )
    created_at: Mapped[float] = mapped_column(Double, default=_now_s)


class CampaignRow(Base):
    """A planned set of runs (a preset expanded into conditions) on one robot + sensor."""

    __tablename__ = "campaigns"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    preset: Mapped[str | None] = mapped_column(String(100))
    #: Free text, owned by the campaign runner (e.g. "created", "running", "done").
    status: Mapped[str] = mapped_column(String(32), default="created", index=True)
    config: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    body_region: Mapped[str | None] = mapped_column(String(64))
    robot_device_id: Mapped[int | None] = mapped_column(
        ForeignKey("devices.id", ondelete="RESTRICT"), index=True
    )
    sensor_device_id: Mapped[int | None] = mapped_column(
        ForeignKey("devices.id", ondelete="RESTRICT"), index=True
    )
    model_id: Mapped[int | None] = mapped_column(
        ForeignKey("velocity_models.id", ondelete="RESTRICT"), index=True
    )
    created_at: Mapped[float] = mapped_column(Double, default=_now_s)
    updated_at: Mapped[float] = mapped_column(Double, default=_now_s, onupdate=_now_s)
    #: Hex SHA-256 over its runs' seals when it last finished
    #: (:func:`app.storage.evidence.campaign_sha256`).
    evidence_sha256: Mapped[str | None] = mapped_column(String(64))


class RunRow(Base):
    """One collision test run. The row is the truth about its status (the queue carries ids)."""

    __tablename__ = "runs"
    __table_args__ = (
        CheckConstraint(_in_list("status", RUN_STATUSES), name="status"),
        UniqueConstraint("campaign_id", "index_in_campaign"),
        Index("ix_runs_campaign_id_status", "campaign_id", "status"),
        Index("ix_runs_status", "status"),
        Index("ix_runs_campaign_id_phase", "campaign_id", "phase"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"))
    index_in_campaign: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    speed_deg_s: Mapped[float] = mapped_column(Double)
    #: Current drift rate, mA/s.
    drift_ma_s: Mapped[float] = mapped_column(Double)
    compensation: Mapped[bool] = mapped_column(Boolean)
    repetition: Mapped[int] = mapped_column(Integer, default=0)
    #: Everything else: stop signal, threshold, window, cycle, pose, seed… (the record)
    conditions: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    # The most queried fields of ``conditions`` as columns (migration 0005), written from
    # :class:`app.core.conditions.RunConditions` in the same transaction as ``conditions``.
    #: Stop threshold, A.
    stop_current_a: Mapped[float | None] = mapped_column(Double)
    #: ``measured`` or ``filtered``.
    stop_signal: Mapped[str | None] = mapped_column(String(32))
    #: Median-filter window of the stop rule, samples.
    median_window: Mapped[int | None] = mapped_column(Integer)
    #: Hold after the expected stop, s.
    hold_s: Mapped[float | None] = mapped_column(Double)
    #: The simulated run's noise seed (NULL: a recorded run).
    seed: Mapped[int | None] = mapped_column(BigInteger)
    #: Campaign stage (``calibration``, ``evaluation``, ``main``; NULL: not stated).
    phase: Mapped[str | None] = mapped_column(String(32))
    stop_time_s: Mapped[float | None] = mapped_column(Double)
    stop_reason: Mapped[str | None] = mapped_column(Text)
    error: Mapped[str | None] = mapped_column(Text)
    log: Mapped[str] = mapped_column(Text, default="")
    metrics: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    verdict: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    deadline_misses: Mapped[int] = mapped_column(Integer, default=0)
    queued_at: Mapped[float] = mapped_column(Double, default=_now_s)
    started_at: Mapped[float | None] = mapped_column(Double)
    finished_at: Mapped[float | None] = mapped_column(Double)
    physical: Mapped[bool] = mapped_column(Boolean, default=False)
    device_cell_id: Mapped[str | None] = mapped_column(Text)
    #: Hex SHA-256 sealing a finished run (:func:`app.storage.evidence.run_sha256`); NULL
    #: while it runs (or for a run finished before seals existed).
    evidence_sha256: Mapped[str | None] = mapped_column(String(64))


class SeriesRow(Base):
    """One channel of one run: compressed samples (see :mod:`app.storage.series_codec`).

    Time axis: regular → ``t0_s`` + ``rate_hz`` and no ``time`` blob; irregular → ``time`` blob
    (``rate_hz`` NULL); none at all → ``time_codec`` NULL.
    """

    __tablename__ = "series"
    __table_args__ = (Index("ix_series_run_id_channel", "run_id", "channel", unique=True),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    channel: Mapped[str] = mapped_column(String(64))
    #: numpy dtype name of the values, e.g. "float64", "int64".
    dtype: Mapped[str] = mapped_column(String(16))
    codec: Mapped[str] = mapped_column(String(64))
    n_samples: Mapped[int] = mapped_column(Integer)
    t0_s: Mapped[float | None] = mapped_column(Double)
    rate_hz: Mapped[float | None] = mapped_column(Double)
    units: Mapped[str] = mapped_column(String(32), default="")
    #: Hex SHA-256 of the values' raw little-endian bytes (uncompressed).
    sha256: Mapped[str] = mapped_column(String(64))
    data: Mapped[bytes] = mapped_column(LargeBinary)
    #: "regular-div" | "regular-mul" | a series codec (irregular, with ``time``) | NULL (no axis).
    time_codec: Mapped[str | None] = mapped_column(String(64))
    time: Mapped[bytes | None] = mapped_column(LargeBinary)
    #: Hex SHA-256 of the raw float64 time bytes when a ``time`` blob is stored.
    time_sha256: Mapped[str | None] = mapped_column(String(64))


#: Roles, least to most privileged (``users.role``, ``api_tokens.role``; CHECK constraints).
ROLES: tuple[str, ...] = ("viewer", "engineer", "admin")


class UserRow(Base):
    """A person (or a rig's service account) who may sign in. Never deleted: disabled."""

    __tablename__ = "users"
    __table_args__ = (
        CheckConstraint(_in_list("role", ROLES), name="role"),
        UniqueConstraint("name"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(64))
    role: Mapped[str] = mapped_column(String(16))
    #: argon2id hash (PHC string, ``$argon2id$…``); never the password.
    password_hash: Mapped[str] = mapped_column(String(255))
    #: True for a generated one-time password: the next sign-in must set a new one.
    password_expired: Mapped[bool] = mapped_column(Boolean, default=False)
    disabled: Mapped[bool] = mapped_column(Boolean, default=False)
    #: Raised by a password change or a disable: browser sessions of older versions end.
    session_version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[float] = mapped_column(Double, default=_now_s)


class ApiTokenRow(Base):
    """A bearer token for the REST API: stored as the SHA-256 of its secret (shown once)."""

    __tablename__ = "api_tokens"
    __table_args__ = (CheckConstraint(_in_list("role", ROLES), name="role"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"), index=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    #: A token acts with this role, never above its user's.
    role: Mapped[str] = mapped_column(String(16))
    #: Hex SHA-256 of the token's secret part.
    secret_sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[float] = mapped_column(Double, default=_now_s)
    #: Unix seconds; every token expires.
    expires_at: Mapped[float] = mapped_column(Double)
    revoked_at: Mapped[float | None] = mapped_column(Double)
    last_used_at: Mapped[float | None] = mapped_column(Double)


class AuditRow(Base):
    """One entry of the append-only audit log (:mod:`app.storage.audit`): a hash chain."""

    __tablename__ = "audit_log"
    __table_args__ = (UniqueConstraint("prev_sha256"),)

    #: Set by the appender (it is part of the hashed entry), not by the database.
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    #: Unix seconds.
    at: Mapped[float] = mapped_column(Double)
    #: User name, or "system" (worker, recovery), or "cli:<os user>".
    actor: Mapped[str] = mapped_column(String(200))
    #: e.g. "run.done", "login", "http.POST", "calibration.created".
    action: Mapped[str] = mapped_column(String(100), index=True)
    #: e.g. "run:12", a request path.
    subject: Mapped[str] = mapped_column(String(500), default="")
    #: Client address, "worker" or "cli".
    source: Mapped[str] = mapped_column(String(200), default="")
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    prev_sha256: Mapped[str] = mapped_column(String(64))
    sha256: Mapped[str] = mapped_column(String(64))


#: Allowed values of ``analyses.status`` and ``analyses.subject_kind`` (CHECK constraints).
ANALYSIS_STATUSES: tuple[str, ...] = ("queued", "running", "done", "failed")
ANALYSIS_SUBJECTS: tuple[str, ...] = ("campaign", "run")


class AnalysisRow(Base):
    """A background analysis of a stored campaign or run (e.g. ``kind`` ``"mismatch"``): its
    state, the parameters it was asked with, its result and a binary overlay. One row per kind
    and subject: asking again replaces it. The job row is the truth, as for runs."""

    __tablename__ = "analyses"
    __table_args__ = (
        CheckConstraint(_in_list("status", ANALYSIS_STATUSES), name="status"),
        CheckConstraint(_in_list("subject_kind", ANALYSIS_SUBJECTS), name="subject_kind"),
        UniqueConstraint("kind", "subject_kind", "subject_id"),
        Index("ix_analyses_status", "status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    subject_kind: Mapped[str] = mapped_column(String(16))
    #: The campaign's or run's id (no foreign key: the subject kind says which table).
    subject_id: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    #: What it was asked with (e.g. ``{"run_ids": [...]}``).
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    #: zlib-compressed JSON of the analysis's overlay data (large; read only by the pages/PDF).
    overlay: Mapped[bytes | None] = mapped_column(LargeBinary)
    #: The analysis's binary output as it is served (a campaign report's PDF); loaded only on
    #: request (:func:`app.storage.analyses.artefact`).
    artefact: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    error: Mapped[str | None] = mapped_column(Text)
    queued_at: Mapped[float] = mapped_column(Double, default=_now_s)
    started_at: Mapped[float | None] = mapped_column(Double)
    finished_at: Mapped[float | None] = mapped_column(Double)


#: Allowed values of ``sweeps.status`` and ``sweep_chunks.status``.
SWEEP_STATUSES: tuple[str, ...] = ("queued", "running", "merging", "done", "failed")
CHUNK_STATUSES: tuple[str, ...] = ("queued", "done", "failed")


class SweepRow(Base):
    """A sweep (:mod:`app.analysis.sweep`) split into chunks of runs as queue tasks: its spec,
    state and, once every chunk is stored, the merged summary. The rows are the truth."""

    __tablename__ = "sweeps"
    __table_args__ = (CheckConstraint(_in_list("status", SWEEP_STATUSES), name="status"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    n_runs: Mapped[int] = mapped_column(Integer)
    chunk_runs: Mapped[int] = mapped_column(Integer)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)
    queued_at: Mapped[float] = mapped_column(Double, default=_now_s)
    finished_at: Mapped[float | None] = mapped_column(Double)


class SweepChunkRow(Base):
    """Runs ``start``…``stop − 1`` of a sweep: their peak force (N) and stop time (s, NaN: no
    stop) as little-endian float64 bytes, exactly as computed."""

    __tablename__ = "sweep_chunks"
    __table_args__ = (
        CheckConstraint(_in_list("status", CHUNK_STATUSES), name="status"),
        UniqueConstraint("sweep_id", "start"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    sweep_id: Mapped[int] = mapped_column(ForeignKey("sweeps.id", ondelete="CASCADE"))
    start: Mapped[int] = mapped_column(Integer)
    stop: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    peak_force_n: Mapped[bytes | None] = mapped_column(LargeBinary)
    stop_time_s: Mapped[bytes | None] = mapped_column(LargeBinary)
    #: ``host:pid`` of the worker that computed it.
    worker: Mapped[str | None] = mapped_column(String(128))
    error: Mapped[str | None] = mapped_column(Text)
    finished_at: Mapped[float | None] = mapped_column(Double)
