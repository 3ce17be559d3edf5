"""Pydantic v2 request and response models of the REST API (units in the field names)."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.analysis.validity import verdict_view
from app.jobs.campaigns import CampaignRequest, TrainingOptions
from app.storage.records import Calibration, Campaign, Device, Run, SeriesInfo, VelocityModel
from app.vocabulary import CHANNELS
from app.web.timestamps import CreatedUtc, LifecycleUtc, UpdatedUtc

T = TypeVar("T")


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


class PageOut(BaseModel, Generic[T]):
    """One page of a list: ``items``, ``total`` matching rows, ``limit``, ``offset``."""

    items: list[T]
    total: int
    limit: int
    offset: int


# --- devices and calibrations ----------------------------------------------------------------


class DeviceIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: Literal["robot", "sensor"]
    name: str = Field(min_length=1, max_length=200)
    backend: str = Field(min_length=1, max_length=64, description='e.g. "sim", "ur"')
    config: dict[str, Any] = Field(default_factory=dict)
    serial: str | None = Field(default=None, max_length=128)


class DeviceOut(CreatedUtc):
    id: int
    kind: str
    name: str
    backend: str
    config: dict[str, Any]
    serial: str | None
    created_at: float

    @classmethod
    def of(cls, d: Device) -> DeviceOut:
        return cls(**asdict(d))


class CalibrationIn(BaseModel):
    """Linear fits vs Δcounts: force N/count and N; deformation mm/count and mm."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    force_slope: float = Field(allow_inf_nan=False)
    force_intercept: float = Field(allow_inf_nan=False)
    deformation_slope: float = Field(allow_inf_nan=False)
    deformation_intercept: float = Field(allow_inf_nan=False)
    force_r2: float | None = Field(default=None, ge=-1e9, le=1.0)
    deformation_r2: float | None = Field(default=None, ge=-1e9, le=1.0)
    date: str = Field(default="", max_length=32)
    source: str = ""


class CalibrationOut(CreatedUtc):
    id: int
    device_id: int
    name: str
    force_slope: float
    force_intercept: float
    force_r2: float | None
    deformation_slope: float
    deformation_intercept: float
    deformation_r2: float | None
    date: str
    source: str
    raw_data: dict[str, Any] | None
    created_at: float

    @classmethod
    def of(cls, c: Calibration) -> CalibrationOut:
        data = asdict(c)
        data["force_r2"] = _finite_or_none(c.force_r2)
        data["deformation_r2"] = _finite_or_none(c.deformation_r2)
        return cls(**data)


# --- models ----------------------------------------------------------------------------------


class ModelOut(CreatedUtc):
    id: int
    name: str
    sha256: str
    size_bytes: int
    metadata: dict[str, Any]
    cv_mse_deg2: float | None = Field(description="cross-validated MSE, (deg/s)²")
    cv_r2: float | None
    training_campaign_id: int | None
    created_at: float

    @classmethod
    def of(cls, m: VelocityModel) -> ModelOut:
        return cls(**asdict(m))


class TrainModelIn(BaseModel):
    """Train a new velocity net from a campaign's done, drift-free, uncompensated runs."""

    model_config = ConfigDict(extra="forbid")

    campaign_id: int = Field(ge=1)
    name: str = Field(min_length=1, max_length=200)


class AcceptedOut(BaseModel):
    status: Literal["queued"] = "queued"
    detail: str


# --- campaigns -------------------------------------------------------------------------------

Speed = Field(gt=0.0, le=180.0)


_TRAINING_DEFAULTS = TrainingOptions()


class TrainingIn(BaseModel):
    """Velocity-net training options; the defaults are ``driftguard replicate``'s
    (:data:`app.compensator.NET_KWARGS`), so the web and the CLI train the same net."""

    model_config = ConfigDict(extra="forbid")

    hidden_units: int = Field(default=_TRAINING_DEFAULTS.hidden_units, ge=1, le=200)
    l2: float = Field(default=_TRAINING_DEFAULTS.l2, ge=0.0, le=10.0)
    max_iter: int = Field(default=_TRAINING_DEFAULTS.max_iter, ge=1, le=20000)
    cv_folds: int = Field(
        default=_TRAINING_DEFAULTS.cv_folds, ge=0, le=20, description="0 = no cross-validation"
    )


class GainsIn(BaseModel):
    """PID gains: kp dimensionless, ki 1/s, kd s."""

    model_config = ConfigDict(extra="forbid")

    kp: float = Field(ge=0.0, le=100.0)
    ki: float = Field(default=0.0, ge=0.0, le=100.0)
    kd: float = Field(default=0.0, ge=0.0, le=100.0)


class CampaignIn(BaseModel):
    """A new campaign. ``preset="paper-replication"``: calibration at
    ``calibration_speeds_deg_s`` → train the velocity net → tune gains → evaluation at
    ``evaluation_speed_deg_s`` × ``drifts_ma_s`` × compensation off/on. ``custom``:
    ``speeds_deg_s`` × ``drifts_ma_s`` × ``compensation`` (needs ``model_id`` for on)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    preset: Literal["paper-replication", "custom"] = "paper-replication"
    body_region: str | None = Field(default=None, description="ISO/TS 15066 region id")
    robot_device_id: int | None = Field(default=None, ge=1)
    sensor_device_id: int | None = Field(default=None, ge=1, le=2**63 - 1)
    calibration_id: int | None = Field(
        default=None,
        ge=1,
        le=2**63 - 1,
        description="the sensor calibration to convert counts with; required when the sensor "
        "has more than one",
    )
    model_id: int | None = Field(default=None, ge=1)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    repetitions: int = Field(default=3, ge=1, le=50)
    hold_s: float = Field(default=7.0, gt=0.0, le=60.0)
    speeds_deg_s: list[float] = Field(default=[4.0], min_length=1, max_length=50)
    drifts_ma_s: list[float] = Field(default=[0.0, 30.0, 60.0, 90.0], min_length=1, max_length=50)
    compensation: list[bool] = Field(default=[False], min_length=1, max_length=2)
    calibration_speeds_deg_s: list[float] = Field(
        default=[1.0, 3.0, 5.0, 7.0], min_length=1, max_length=50
    )
    evaluation_speed_deg_s: float = Field(default=4.0, gt=0.0, le=180.0)
    stop_current_a: float = Field(default=1.75, gt=0.0, le=20.0)
    stop_signal: Literal["measured", "filtered"] = "measured"
    median_window: int = Field(default=40, ge=1, le=100_000)
    gains: GainsIn | None = None
    training: TrainingIn = Field(default_factory=TrainingIn)
    gain_grid_kp: list[float] | None = Field(default=None, min_length=1, max_length=20)
    gain_grid_ki: list[float] | None = Field(default=None, min_length=1, max_length=20)
    queue: bool = Field(
        default=True,
        description="queue it right away, as the web form does (false: it stays 'created' "
        "until POST /campaigns/{id}/queue)",
    )

    @field_validator("speeds_deg_s", "calibration_speeds_deg_s")
    @classmethod
    def _speeds(cls, v: list[float]) -> list[float]:
        for x in v:
            if not (math.isfinite(x) and 0.0 < x <= 180.0):
                raise ValueError(f"speed {x} deg/s is outside (0, 180]")
        return v

    @field_validator("drifts_ma_s")
    @classmethod
    def _drifts(cls, v: list[float]) -> list[float]:
        for x in v:
            if not (math.isfinite(x) and 0.0 <= x <= 1000.0):
                raise ValueError(f"drift {x} mA/s is outside [0, 1000]")
        return v

    def to_request(self) -> CampaignRequest:
        """The job layer's request."""
        defaults = CampaignRequest(name=self.name)
        return CampaignRequest(
            name=self.name,
            preset=self.preset,
            body_region=self.body_region,
            robot_device_id=self.robot_device_id,
            sensor_device_id=self.sensor_device_id,
            calibration_id=self.calibration_id,
            model_id=self.model_id,
            seed=self.seed,
            repetitions=self.repetitions,
            hold_s=self.hold_s,
            speeds_deg_s=tuple(self.speeds_deg_s),
            drifts_ma_s=tuple(self.drifts_ma_s),
            compensation=tuple(self.compensation),
            calibration_speeds_deg_s=tuple(self.calibration_speeds_deg_s),
            evaluation_speed_deg_s=self.evaluation_speed_deg_s,
            stop_current_a=self.stop_current_a,
            stop_signal=self.stop_signal,
            median_window=self.median_window,
            gains=None if self.gains is None else self.gains.model_dump(),
            training=TrainingOptions(**self.training.model_dump()),
            gain_grid_kp=tuple(self.gain_grid_kp or defaults.gain_grid_kp),
            gain_grid_ki=tuple(self.gain_grid_ki or defaults.gain_grid_ki),
        )


class CampaignOut(CreatedUtc, UpdatedUtc):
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
    verdict: dict[str, Any] | None = Field(
        default=None,
        description="campaign verdict (pass / fail / inconclusive with counts), set when done",
    )
    headline: dict[str, Any] = Field(
        default_factory=dict,
        description="headline allowable drift D* per compensation mode and its status",
    )

    @classmethod
    def of(cls, c: Campaign, headline: dict[str, Any] | None = None) -> CampaignOut:
        """The campaign as JSON; ``headline``: its stored D* (:func:`app.jobs.headline.stored`,
        which the caller reads in its session; ``None``: not computed)."""
        return cls(
            **asdict(c),
            verdict=c.config.get("verdict"),
            headline=headline or {"status": "not computed"},
        )


class ProgressOut(BaseModel):
    campaign_id: int
    status: str
    stage: str | None
    stages: list[str]
    total_runs: int
    counts: dict[str, int]
    finished_runs: int
    fraction_done: float
    superseded_runs: int
    active: bool
    model_id: int | None
    error: str | None


class RequeueIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    run_ids: list[int] | None = Field(default=None, description="default: every failed run")


# --- runs and series -------------------------------------------------------------------------


class RunOut(LifecycleUtc):
    """A run. ``stop_time_s`` from run start; ``*_at`` epoch seconds (``*_at_utc`` the same as
    ISO 8601); drift mA/s."""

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

    @classmethod
    def of(cls, r: Run) -> RunOut:
        data = asdict(r)
        data["stop_time_s"] = _finite_or_none(r.stop_time_s)
        data["verdict"] = verdict_view(r.verdict, r.metrics)
        return cls(**data)


class SeriesInfoOut(BaseModel):
    run_id: int
    channel: str
    dtype: str
    codec: str
    n_samples: int
    t0_s: float | None
    rate_hz: float | None
    units: str
    sha256: str | None = Field(description="SHA-256 of the raw values (null: derived channel)")
    time_codec: str | None
    stored_bytes: int
    derived: bool = False
    label: str | None = Field(
        default=None,
        description="the channel's name on every human surface (app/vocabulary.py); null: "
        "a channel the vocabulary does not name",
    )
    meaning: str | None = Field(default=None, description="what the channel is, one sentence")

    @model_validator(mode="after")
    def _words(self) -> SeriesInfoOut:
        words = CHANNELS.get(self.channel)
        self.label, self.meaning = (None, None) if words is None else (words.label, words.meaning)
        return self

    @classmethod
    def of(cls, s: SeriesInfo) -> SeriesInfoOut:
        return cls(**asdict(s))


class SeriesOut(BaseModel):
    """Samples of one channel in ``[t0_s, t1_s]`` (s), at most ``max_points``; ``null`` values
    are gap breaks."""

    run_id: int
    channel: str
    units: str
    n_samples: int = Field(description="samples stored")
    n_in_range: int
    n_points: int
    max_points: int
    t0_s: float | None
    t1_s: float | None
    downsampled: bool
    t_s: list[float]
    values: list[float | None]


class UploadOut(BaseModel):
    campaign: CampaignOut
    runs: list[RunOut]


class MeOut(BaseModel):
    """Who the request is authenticated as."""

    name: str
    role: Literal["viewer", "engineer", "admin"]
    #: ``session`` (browser cookie) or ``token`` (bearer API token)
    via: Literal["session", "token"]
    token_id: int | None = None


class HealthOut(BaseModel):
    status: Literal["ok"] = "ok"
    version: str
    database: str
    queue: str
