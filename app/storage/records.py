"""Domain records returned by :mod:`app.storage.repository` (frozen, no ORM state).

Timestamps are float seconds since the Unix epoch (UTC). Units are in the field names or docs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Generic, NamedTuple, TypeVar

import numpy as np

T = TypeVar("T")


@dataclass(frozen=True)
class Page(Generic[T]):
    """One page of a listing: ``items`` and the ``total`` number of matching rows."""

    items: list[T]
    total: int
    limit: int
    offset: int

    @property
    def has_next(self) -> bool:
        """Whether rows remain after this page."""
        return self.offset + len(self.items) < self.total


@dataclass(frozen=True)
class Device:
    """A robot or sensor. ``backend``: e.g. "sim", "ur", "fdc2214-serial"."""

    id: int
    kind: str
    name: str
    backend: str
    config: dict[str, Any]
    serial: str | None
    created_at: float


@dataclass(frozen=True)
class Calibration:
    """Linear fits vs Δcounts: force (N/count, N) and deformation (mm/count, mm); R² NaN when
    unknown. ``raw_data``: the indentation test's points, if kept."""

    id: int
    device_id: int
    name: str
    force_slope: float
    force_intercept: float
    force_r2: float
    deformation_slope: float
    deformation_intercept: float
    deformation_r2: float
    date: str
    source: str
    raw_data: dict[str, Any] | None
    created_at: float


@dataclass(frozen=True)
class VelocityModel:
    """A stored velocity network (artefact bytes via ``load_velocity_model_artefact``).

    ``cv_mse_deg2``: cross-validated MSE (deg²); ``cv_r2``: dimensionless; ``size_bytes``: the
    artefact's size.
    """

    id: int
    name: str
    sha256: str
    size_bytes: int
    metadata: dict[str, Any]
    cv_mse_deg2: float | None
    cv_r2: float | None
    training_campaign_id: int | None
    created_at: float


@dataclass(frozen=True)
class Campaign:
    """A campaign of runs; ``status`` is free text owned by the campaign runner."""

    id: int
    name: str
    preset: str | None
    status: str
    config: dict[str, Any]
    body_region: str | None
    robot_device_id: int | None
    sensor_device_id: int | None
    model_id: int | None
    created_at: float
    updated_at: float


@dataclass(frozen=True)
class Analysis:
    """A background analysis of a campaign or run (``analyses`` row); ``overlay`` is the
    decompressed overlay JSON (``None`` when none is stored). Times: Unix s."""

    id: int
    kind: str
    subject_kind: str
    subject_id: int
    status: str
    parameters: dict[str, Any]
    result: dict[str, Any] | None
    overlay: Any
    error: str | None
    queued_at: float
    started_at: float | None
    finished_at: float | None


@dataclass(frozen=True)
class RunSpec:
    """What to queue: set speed (deg/s), current drift (mA/s), compensation on/off, repetition,
    and every other condition (stop signal, threshold, window, cycle, pose, seed…) in
    ``conditions``. ``index_in_campaign`` None → next free index."""

    speed_deg_s: float
    drift_ma_s: float
    compensation: bool
    repetition: int = 0
    conditions: dict[str, Any] = field(default_factory=dict)
    physical: bool = False
    device_cell_id: str | None = None
    index_in_campaign: int | None = None


@dataclass(frozen=True)
class Run:
    """One run as stored. ``stop_time_s``: s from run start; ``*_at``: epoch seconds."""

    id: int
    campaign_id: int
    index_in_campaign: int
    status: str
    speed_deg_s: float
    drift_ma_s: float
    compensation: bool
    repetition: int
    conditions: dict[str, Any]
    stop_time_s: float | None
    stop_reason: str | None
    error: str | None
    log: str
    metrics: dict[str, Any] | None
    verdict: dict[str, Any] | None
    deadline_misses: int
    queued_at: float
    started_at: float | None
    finished_at: float | None
    physical: bool
    device_cell_id: str | None


@dataclass(frozen=True)
class SeriesInfo:
    """A stored channel's metadata. ``rate_hz`` None → irregular (or no) time axis;
    ``sha256``: of the raw little-endian value bytes; ``stored_bytes``: value + time blobs."""

    run_id: int
    channel: str
    dtype: str
    codec: str
    n_samples: int
    t0_s: float | None
    rate_hz: float | None
    units: str
    sha256: str
    time_codec: str | None
    stored_bytes: int


class LoadedSeries(NamedTuple):
    """A decoded channel: time axis in s (None if stored without one), values, units."""

    t_s: np.ndarray | None
    values: np.ndarray
    units: str
