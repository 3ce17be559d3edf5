"""What a compliance report holds: plain, frozen data (no ORM rows, no sessions).

:mod:`app.reports.gather` fills these from the store; :mod:`app.reports.pdf` turns them into
bytes. Units are in the field names (SI unless the name says otherwise: ``_deg_s``, ``_ma_s``,
``_mm``). ``None`` means "not recorded" and is printed as such, never guessed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np

from app.analysis.iso15066 import BodyRegion
from app.core.recording import RunRecording
from app.core.units import rad_to_deg


@dataclass(frozen=True)
class DeviceInfo:
    """A robot or biofidelic sensor as configured (``device_id`` None: no device recorded)."""

    role: str
    device_id: int | None
    name: str
    backend: str
    model: str | None = None
    serial: str | None = None
    controller_version: str | None = None
    details: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class CalibrationInfo:
    """A force / deformation vs Δcounts calibration used by some runs (R² None: unknown)."""

    name: str
    calibration_id: int | None
    force_slope_n_per_count: float
    force_intercept_n: float
    force_r2: float | None
    deformation_slope_mm_per_count: float
    deformation_intercept_mm: float
    deformation_r2: float | None
    date: str
    source: str
    run_ids: tuple[int, ...] = ()
    force_range_n: tuple[float, float] | None = None
    """The force range (N) the fits were made on (None: not recorded)."""


@dataclass(frozen=True)
class Protocol:
    """Test protocol: every setting a report must state. Lists hold the distinct values over
    the reported runs (one value in a homogeneous campaign)."""

    preset: str | None
    stages: tuple[str, ...]
    speeds_deg_s: tuple[float, ...]
    drifts_ma_s: tuple[float, ...]
    compensation: tuple[bool, ...]
    repetitions: int | None
    hold_s: tuple[float, ...]
    stop_signal: tuple[str, ...]
    stop_current_a: tuple[float, ...]
    median_window_samples: tuple[int, ...]
    robot_cycle_s: tuple[float, ...]
    sensor_rate_hz: tuple[float, ...]
    transient_window_s: tuple[float, ...]
    settle_window_s: float
    contact_force_n: float
    rest_speed_rad_s: float
    gains: dict[str, float] | None
    seed: int | None
    backends: tuple[str, ...]
    pose_deg: tuple[float, ...] | None
    run_counts: dict[str, int]
    superseded_runs: int = 0


@dataclass(frozen=True)
class RunSummary:
    """One run's conditions and stored results (``metrics`` / ``verdict`` as stored)."""

    run_id: int
    index_in_campaign: int
    phase: str | None
    status: str
    speed_deg_s: float
    drift_ma_s: float
    compensation: bool
    repetition: int
    stop_time_s: float | None
    stop_reason: str | None
    metrics: dict[str, Any] | None
    verdict: dict[str, Any] | None
    backend: str | None
    started_at: float | None
    finished_at: float | None
    error: str | None = None
    deadline_misses: int = 0
    executor: dict[str, Any] | None = None
    """The real-time executor's account of a physical run (stop reason, timing), if any."""


@dataclass(frozen=True)
class Trace:
    """Recorded traces of one run for the Fig. 9-style plots (times in s from run start;
    currents A, velocities deg/s, force N, deformation mm; ``v_pred`` NaN without the net)."""

    run_id: int
    drift_ma_s: float
    compensation: bool
    speed_deg_s: float
    t_s: np.ndarray
    current_raw_a: np.ndarray
    current_meas_a: np.ndarray
    current_filt_a: np.ndarray
    v_meas_deg_s: np.ndarray
    v_cmd_deg_s: np.ndarray
    v_pred_deg_s: np.ndarray
    sensor_t_s: np.ndarray
    force_n: np.ndarray
    deformation_mm: np.ndarray
    stop_time_s: float | None
    contact_time_s: float | None
    stop_current_a: float
    stop_signal: str

    @classmethod
    def of_recording(
        cls,
        rec: RunRecording,
        *,
        run_id: int,
        speed_deg_s: float,
        drift_ma_s: float,
        compensation: bool,
        stop_current_a: float,
        stop_signal: str,
        stop_time_s: float | None,
        contact_time_s: float | None,
    ) -> Trace:
        """A recording's traces, velocities converted to deg/s (the edge where degrees are
        shown); a NaN stop or contact time becomes None."""

        def finite(value: float | None) -> float | None:
            return None if value is None or not np.isfinite(value) else float(value)

        return cls(
            run_id=run_id,
            drift_ma_s=float(drift_ma_s),
            compensation=bool(compensation),
            speed_deg_s=float(speed_deg_s),
            t_s=np.asarray(rec.t_s, float),
            current_raw_a=np.asarray(rec.current_raw_a, float),
            current_meas_a=np.asarray(rec.current_meas_a, float),
            current_filt_a=np.asarray(rec.current_filt_a, float),
            v_meas_deg_s=rad_to_deg(np.asarray(rec.qd_rad_s, float)),
            v_cmd_deg_s=rad_to_deg(np.asarray(rec.v_cmd_rad_s, float)),
            v_pred_deg_s=rad_to_deg(np.asarray(rec.v_pred_rad_s, float)),
            sensor_t_s=np.asarray(rec.sensor_t_s, float),
            force_n=np.asarray(rec.force_n, float),
            deformation_mm=np.asarray(rec.deformation_mm, float),
            stop_time_s=finite(stop_time_s),
            contact_time_s=finite(contact_time_s),
            stop_current_a=float(stop_current_a),
            stop_signal=stop_signal,
        )


@dataclass(frozen=True)
class ModelCard:
    """The velocity network: the stored record plus the artefact's own JSON document
    (``artefact_doc`` None with ``artefact_error`` when the artefact failed verification)."""

    model_id: int
    name: str
    sha256: str
    size_bytes: int
    created_at: float
    training_campaign_id: int | None
    cv_mse_deg2: float | None
    cv_r2: float | None
    training: dict[str, Any]
    artefact_doc: dict[str, Any] | None
    artefact_error: str | None = None


@dataclass(frozen=True)
class SeriesHash:
    """One stored channel's integrity record (SHA-256 of the raw little-endian value bytes)."""

    run_id: int
    channel: str
    dtype: str
    n_samples: int
    rate_hz: float | None
    units: str
    sha256: str


@dataclass(frozen=True)
class AuditLine:
    """One audit entry printed in a report (app.storage.audit)."""

    id: int
    at: float
    actor: str
    action: str
    subject: str
    source: str
    sha256: str


@dataclass(frozen=True)
class Evidence:
    """The seals of what a report covers and the audit entries about it, at print time."""

    campaign_seal: str | None
    run_seals: tuple[tuple[int, str | None], ...]
    chain_head: str | None
    chain_length: int
    entries: tuple[AuditLine, ...] = ()
    #: runs whose content or seal no longer matches (printed on the first page)
    problems: tuple[str, ...] = ()
    #: notes on the campaign and its runs (app.services.notes), oldest first:
    #: (audit entry id, time Unix s, author, subject, text)
    notes: tuple[tuple[int, float, str, str, str], ...] = ()


@dataclass(frozen=True)
class MismatchInfo:
    """A stored sim-vs-real mismatch analysis (:mod:`app.jobs.mismatch`) shown in the report.

    ``scope``/``target_id``: what was analysed (the campaign's runs together, or one run);
    ``result``: the ``driftguard mismatch --json`` document; ``overlay``: one run's unpacked
    overlays (recording, baseline and final twin, residuals per channel), None if not stored."""

    scope: str
    target_id: int
    run_ids: tuple[int, ...]
    finished_at: float | None
    result: dict[str, Any]
    overlay: dict[str, Any] | None = None


@dataclass(frozen=True)
class ReportData:
    """Everything one report shows. ``kind``: ``"campaign"`` or ``"run"``.

    ``allowable_drift``: :func:`app.services.summaries.allowable_drift` output (None with
    ``allowable_drift_note`` saying why); ``breach_search``: a stored twin breach search, if
    any; ``notices``: statements every reader must see (simulated data, unconfirmed limits,
    incomplete runs), printed on the first page. ``mismatch``: a stored sim-vs-real mismatch
    analysis, if any (its section is printed only then).
    """

    kind: str
    document_id: str
    generated_at: datetime
    software_version: str
    git_commit: str
    campaign_id: int
    campaign_name: str
    campaign_status: str
    campaign_created_at: float
    robot: DeviceInfo
    sensor: DeviceInfo
    calibrations: tuple[CalibrationInfo, ...]
    region: BodyRegion
    protocol: Protocol
    runs: tuple[RunSummary, ...]
    conditions: tuple[dict[str, Any], ...] = ()
    traces: tuple[Trace, ...] = ()
    allowable_drift: dict[str, Any] | None = None
    allowable_drift_note: str = ""
    breach_search: dict[str, Any] | None = None
    #: the twin breach search job's status (the analyses table, kind ``"breach"``): done, queued,
    #: running, failed or "not computed"
    breach_search_status: str = "not computed"
    #: the campaign's headline D* (app.jobs.headline.stored; None: not computed)
    headline: dict[str, Any] | None = None
    model: ModelCard | None = None
    model_note: str = ""
    integrity: tuple[SeriesHash, ...] = ()
    notices: tuple[str, ...] = ()
    run_id: int | None = None
    attachments: dict[str, bytes] = field(default_factory=dict)
    mismatch: MismatchInfo | None = None
    evidence: Evidence | None = None
    #: campaign against campaign (:func:`app.services.compare.campaign_comparison`, this
    #: campaign as B) when the report was asked for one; printed as its own section
    comparison: dict[str, Any] | None = None
    #: runs overlaid (:func:`app.services.compare.run_overlay`) when the report was asked for
    #: them; printed as its own section
    overlay: dict[str, Any] | None = None

    @property
    def subject(self) -> str:
        """One line naming what the report covers."""
        if self.kind == "run" and self.run_id is not None:
            return f"Run {self.run_id} of campaign {self.campaign_id} “{self.campaign_name}”"
        return f"Campaign {self.campaign_id} “{self.campaign_name}”"
