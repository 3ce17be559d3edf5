"""Sweeps over REST: queue one (its chunks go to the queue's workers) and read its state and,
once merged, P(exceed) against drift rate with 95 % bands (:mod:`app.analysis.sweep`)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Response, status
from pydantic import BaseModel, ConfigDict, Field, computed_field

from app.analysis.iso15066 import DEFAULT_REGION
from app.analysis.sweep import SweepSpec
from app.jobs import sweeps as sweep_jobs
from app.storage import sweeps as store
from app.web.deps import CurrentUser, JobsDep, PageDep, SessionDep
from app.web.problems import ApiProblem
from app.web.routing import one_hop_router
from app.web.schemas import PageOut
from app.web.timestamps import utc_iso

router = one_hop_router(prefix="/sweeps", tags=["sweeps"])

#: Largest sweep one request may queue (runs), and the chunk sizes it may ask for.
MAX_RUNS = 1_000_000
_Drift = Annotated[float, Field(ge=0.0, le=10_000.0)]
_Speed = Annotated[float, Field(gt=0.0, le=30.0)]
_Positive = Annotated[float, Field(gt=0.0, le=10_000.0)]
_Range = tuple[_Positive, _Positive]


class SweepIn(BaseModel):
    """A sweep to queue (the fields of :class:`~app.analysis.sweep.SweepSpec`)."""

    model_config = ConfigDict(extra="forbid")

    drift_ma_s: list[_Drift] = Field(
        default=[0.0, 15.0, 30.0, 45.0, 60.0, 90.0, 120.0, 180.0, 240.0],
        min_length=1,
        max_length=50,
        description="drift rates (mA/s)",
    )
    compensation: list[Literal["none", "drift-observer"]] = Field(
        default=["none", "drift-observer"], min_length=1, max_length=2
    )
    runs_per_point: int = Field(default=1000, ge=1, le=100_000)
    speeds_deg_s: list[_Speed] = Field(default=[2.0, 4.0, 6.0], min_length=1, max_length=20)
    stiffness_a_n: _Range = (8.0, 14.0)
    stiffness_b_per_m: _Range = (160.0, 230.0)
    lever_arm_m: _Range = (0.55, 0.62)
    region: str = Field(default=DEFAULT_REGION, max_length=64)
    stop_threshold_a: float = Field(default=1.75, gt=0.0, le=100.0)
    duration_s: float = Field(default=6.0, gt=0.0, le=60.0)
    seed: int = Field(default=0, ge=0, le=2**63 - 1)
    preset: Literal["paper-fit", "ur10-identified"] = "paper-fit"
    chunk_runs: int = Field(default=20_000, ge=5_000, le=200_000, description="runs per task")


class SweepPointOut(BaseModel):
    drift_ma_s: float
    compensation: str
    runs: int
    exceedances: int
    no_stop: int
    no_contact: int = 0
    p_exceed: float
    ci95_low: float
    ci95_high: float
    peak_force_n_median: float
    peak_force_n_p99: float


class SweepOut(BaseModel):
    """A sweep: state, chunk counts, spec; once merged its points (``*_at`` Unix s, beside
    ``*_at_utc`` ISO 8601)."""

    id: int
    status: Literal["queued", "running", "merging", "done", "failed"]
    n_runs: int
    chunk_runs: int
    chunks: dict[str, int]
    spec: dict[str, Any]
    limit_n: float | None = None
    points: list[SweepPointOut] | None = None
    allowable_drift_ma_s_at_1pct: dict[str, float | None] | None = None
    allowable_is_lower_bound: dict[str, bool] | None = None
    error: str | None = None
    queued_at: float
    finished_at: float | None = None

    @computed_field(description="queued_at as ISO 8601 UTC with offset")  # type: ignore[prop-decorator]
    @property
    def queued_at_utc(self) -> str | None:
        return utc_iso(self.queued_at)

    @computed_field(description="finished_at as ISO 8601 UTC with offset")  # type: ignore[prop-decorator]
    @property
    def finished_at_utc(self) -> str | None:
        return utc_iso(self.finished_at)

    @classmethod
    def of(cls, info: dict[str, Any]) -> SweepOut:
        summary = info.get("summary") or {}
        return cls(
            **{k: info[k] for k in ("id", "status", "n_runs", "chunk_runs", "chunks", "spec")},
            limit_n=summary.get("limit_n"),
            points=summary.get("points"),
            allowable_drift_ma_s_at_1pct=summary.get("allowable_drift_ma_s_at_1pct"),
            allowable_is_lower_bound=summary.get("allowable_is_lower_bound"),
            error=info["error"],
            queued_at=info["queued_at"],
            finished_at=info["finished_at"],
        )


def spec_from_body(body: SweepIn) -> SweepSpec:
    fields = body.model_dump(exclude={"chunk_runs"})
    try:
        spec = SweepSpec.from_dict(fields)
    except ValueError as exc:
        raise ApiProblem(422, "validation-error", "Invalid request", f"body: {exc}") from None
    if spec.n_runs > MAX_RUNS:
        raise ApiProblem(
            422,
            "validation-error",
            "Invalid request",
            f"body: the sweep has {spec.n_runs:,} runs (points × runs_per_point); "
            f"at most {MAX_RUNS:,} per request",
            field="body.runs_per_point",
        )
    return spec


@router.post("", response_model=SweepOut, status_code=status.HTTP_202_ACCEPTED)
def queue_sweep(
    body: SweepIn, session: SessionDep, jobs: JobsDep, user: CurrentUser, response: Response
) -> SweepOut:
    """Store the sweep and queue one task per chunk of runs; poll its URL for the result."""
    sweep_id = sweep_jobs.submit(jobs, spec_from_body(body), chunk_runs=body.chunk_runs)
    response.headers["Location"] = f"/api/v1/sweeps/{sweep_id}"
    return SweepOut.of(store.get_sweep(session, sweep_id))


@router.get("", response_model=PageOut[SweepOut])
def list_sweeps(session: SessionDep, page: PageDep, user: CurrentUser) -> PageOut[SweepOut]:
    """Sweeps, newest first."""
    items, total = store.list_sweeps(session, limit=page.limit, offset=page.offset)
    return PageOut(
        items=[SweepOut.of(i) for i in items], total=total, limit=page.limit, offset=page.offset
    )


@router.get("/{sweep_id}", response_model=SweepOut)
def get_sweep(sweep_id: int, session: SessionDep, user: CurrentUser) -> SweepOut:
    """A sweep's state; once every chunk is merged, its points and allowable drift."""
    return SweepOut.of(store.get_sweep(session, sweep_id))
