"""Campaigns as queued units: planning, stages, progress, cancel and re-queue.

A campaign's ``config["stages"]`` lists what happens in order; ``campaign.status`` names the
current stage while it is active:

====================  ==============================================================  =========
preset                stages (status while in it)                                     runs
====================  ==============================================================  =========
``paper-replication`` calibration (``calibrating``) → training (``training``) →       12 + 24
                      evaluation (``evaluating``)
``custom``            runs (``running``)                                               any
====================  ==============================================================  =========

Other statuses: ``created`` (not queued yet), ``done``, ``failed`` (a stage ended with failed,
interrupted or cancelled runs, or training failed: re-queue to continue), ``cancelling`` (cancel
asked while runs are running: they are flagged, see :func:`cancel_requested`) and
``cancelled``. Stage changes are compare-and-set on the status, so of several workers finishing
the last runs of a stage exactly one enqueues the next stage.

A run's ``conditions`` hold ``phase`` (its stage), ``seed`` and ``stream_id`` (its noise stream;
kept on re-queue, so a re-queued simulated run reproduces), ``hold_s``, the stop rule and the
device calibration. Re-queue never reopens a finished run: it adds a copy with
``conditions["requeue_of"]``; progress counts only the latest attempt of each run.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy.orm import Session

from app.analysis.calibration_fit import ols_fit
from app.analysis.campaign_verdict import (
    RunVerdictInput,
    campaign_repeatability,
    campaign_verdict,
)
from app.analysis.iso15066 import DEFAULT_REGION, get_region
from app.analysis.validity import reassess_verdict
from app.campaigns import (
    CALIBRATION_SPEEDS_DEG_S,
    EVALUATION_DRIFTS_MA_S,
    EVALUATION_SPEED_DEG_S,
    HOLD_S,
    REPETITIONS,
)
from app.compensator import GAIN_GRID_KI, GAIN_GRID_KP, NET_KWARGS
from app.core.conditions import RunConditions
from app.core.control import StopRule
from app.core.params import twin_device_calibration
from app.devices.registry import physical_runs
from app.devices.stored_config import (
    DeviceConfigError,
    check_pairing,
    driven_robot_backends,
    robot_device,
)
from app.jobs import analysis_state
from app.jobs.recordings import calibration_to_conditions
from app.storage import repository as repo
from app.storage.errors import IllegalTransitionError, NotFoundError
from app.storage.records import Campaign, Run, RunSpec

if TYPE_CHECKING:
    from app.jobs.system import JobSystem

PRESET_PAPER = "paper-replication"
PRESET_CUSTOM = "custom"
PRESET_UPLOAD = "upload"
PRESETS = (PRESET_PAPER, PRESET_CUSTOM)

#: The paper's stop rule (1.75 A on the measured current, median window 40): the defaults.
_DEFAULT_STOP = StopRule()
ACTIVE_RUN_STATUSES = ("queued", "running")
#: The campaign-config key of the allowable-drift headline (:mod:`app.jobs.headline`).
HEADLINE_KEY = "headline"
#: The campaign-config key of the twin breach search (:mod:`app.jobs.breach`).
BREACH_KEY = "breach"
FINAL_CAMPAIGN_STATUSES = ("done", "failed", "cancelled")

PAPER_STAGES: tuple[dict[str, str], ...] = (
    {"name": "calibration", "kind": "runs", "phase": "calibration", "status": "calibrating"},
    {"name": "training", "kind": "train", "status": "training"},
    {"name": "evaluation", "kind": "runs", "phase": "evaluation", "status": "evaluating"},
)
CUSTOM_STAGES: tuple[dict[str, str], ...] = (
    {"name": "runs", "kind": "runs", "phase": "main", "status": "running"},
)
#: Every status a campaign can have (created, each stage's, cancelling, the final ones).
CAMPAIGN_STATUSES: tuple[str, ...] = (
    "created",
    *dict.fromkeys(st["status"] for st in (*PAPER_STAGES, *CUSTOM_STAGES)),
    "cancelling",
    *FINAL_CAMPAIGN_STATUSES,
)


#: Most runs one campaign may plan (the paper's replication is 36; a 50-speed sweep at 4 drift
#: rates, compensation off and on, 3 repetitions is 1,200).
MAX_RUNS_PER_CAMPAIGN = 2000


class PlanError(ValueError):
    """A campaign request that cannot be planned; ``field`` names the offending input."""

    def __init__(self, field_name: str, detail: str) -> None:
        super().__init__(f"{field_name}: {detail}")
        self.field = field_name
        self.detail = detail


class CampaignStateError(ValueError):
    """An operation that the campaign's status does not allow (e.g. queueing it twice)."""


@dataclass(frozen=True)
class TrainingOptions:
    """Velocity-net training: hidden units, L2, L-BFGS iterations, CV folds (0 = no CV)."""

    hidden_units: int = int(NET_KWARGS["hidden_units"])
    l2: float = float(NET_KWARGS["l2"])
    max_iter: int = int(NET_KWARGS["max_iter"])
    cv_folds: int = 5


@dataclass(frozen=True)
class CampaignRequest:
    """What a user asks for. Speeds °/s, drifts mA/s, hold s, stop current A.

    ``paper-replication`` uses ``calibration_speeds_deg_s`` (no drift, no compensation) then
    ``evaluation_speed_deg_s`` × ``drifts_ma_s`` × compensation off/on; ``custom`` uses
    ``speeds_deg_s`` × ``drifts_ma_s`` × ``compensation``. Both × ``repetitions``.
    """

    name: str
    preset: str = PRESET_PAPER
    body_region: str | None = None
    robot_device_id: int | None = None
    sensor_device_id: int | None = None
    #: The sensor calibration the campaign converts counts with (None: the sensor's only one;
    #: a sensor with several must be told which — never a silent "newest").
    calibration_id: int | None = None
    model_id: int | None = None
    seed: int = 0
    repetitions: int = REPETITIONS
    hold_s: float = HOLD_S
    speeds_deg_s: tuple[float, ...] = (EVALUATION_SPEED_DEG_S,)
    drifts_ma_s: tuple[float, ...] = EVALUATION_DRIFTS_MA_S
    compensation: tuple[bool, ...] = (False,)
    calibration_speeds_deg_s: tuple[float, ...] = CALIBRATION_SPEEDS_DEG_S
    evaluation_speed_deg_s: float = EVALUATION_SPEED_DEG_S
    stop_current_a: float = _DEFAULT_STOP.threshold_a
    stop_signal: str = _DEFAULT_STOP.signal
    median_window: int = _DEFAULT_STOP.median_window
    gains: dict[str, float] | None = None
    training: TrainingOptions = field(default_factory=TrainingOptions)
    gain_grid_kp: tuple[float, ...] = GAIN_GRID_KP
    gain_grid_ki: tuple[float, ...] = GAIN_GRID_KI


# --- planning --------------------------------------------------------------------------------


def _device(session: Session, device_id: int | None, kind: str, field_name: str):
    if device_id is None:
        return None
    try:
        dev = repo.get_device(session, device_id)
    except NotFoundError:
        raise PlanError(field_name, f"device {device_id} does not exist") from None
    if dev.kind != kind:
        raise PlanError(field_name, f"device {device_id} is a {dev.kind}, not a {kind}")
    return dev


def _raw_force_columns(raw_data: dict[str, Any] | None) -> tuple[list[float], list[float]]:
    """(Δcounts, force_n) of an uploaded indentation test, if kept (empty lists otherwise)."""
    text = (raw_data or {}).get("csv")
    if not text:
        return [], []
    counts: list[float] = []
    forces: list[float] = []
    try:
        for row in csv.DictReader(io.StringIO(str(text).lstrip("\ufeff"))):
            cells = {(k or "").strip().lower(): (v or "").strip() for k, v in row.items()}
            f = cells.get("force_n", "")
            c = cells.get("delta_counts", cells.get("counts", ""))
            if f:
                forces.append(float(f))
                counts.append(float(c) if c else float("nan"))
    except (ValueError, csv.Error):
        return [], []
    return counts, forces


def _raw_force_range(raw_data: dict[str, Any] | None) -> list[float] | None:
    """[low, high] N of an uploaded indentation test's ``force_n`` column, if kept."""
    _, forces = _raw_force_columns(raw_data)
    return [min(forces), max(forces)] if forces else None


def _raw_force_covariance(row) -> list[list[float]] | None:
    """OLS covariance of the force fit's (slope, intercept) from the calibration's kept raw
    data — only where refitting that data gives the row's own slope and intercept (a row whose
    numbers were entered or changed by hand has no covariance to claim)."""
    counts, forces = _raw_force_columns(row.raw_data)
    x, y = np.asarray(counts, float), np.asarray(forces, float)
    if x.size < 3 or not np.all(np.isfinite(x)) or float(np.ptp(x)) == 0.0:
        return None
    fit = ols_fit(x, y)
    same = math.isclose(fit.slope, row.force_slope, rel_tol=1e-9, abs_tol=1e-15) and math.isclose(
        fit.intercept, row.force_intercept, rel_tol=1e-9, abs_tol=1e-9
    )
    if not same or fit.covariance is None:
        return None
    return [list(r) for r in fit.covariance]


def _chosen_calibration(session: Session, sensor_device_id: int | None, calibration_id: int | None):
    """The calibration a campaign names (checked against its sensor), the sensor's only one, or
    None (no sensor, or one without calibrations: the twin's device calibration)."""
    if calibration_id is not None:
        if sensor_device_id is None:
            raise PlanError("calibration_id", "a calibration needs its sensor_device_id")
        try:
            c = repo.get_calibration(session, calibration_id)
        except NotFoundError:
            raise PlanError(
                "calibration_id", f"calibration {calibration_id} does not exist"
            ) from None
        if c.device_id != sensor_device_id:
            raise PlanError(
                "calibration_id",
                f"calibration {calibration_id} belongs to device {c.device_id}, not to the "
                f"sensor {sensor_device_id}",
            )
        return c
    if sensor_device_id is None:
        return None
    page = repo.list_calibrations(session, device_id=sensor_device_id, limit=20)
    if page.total > 1:
        ids = ", ".join(str(c.id) for c in page.items)
        raise PlanError(
            "calibration_id",
            f"sensor {sensor_device_id} has {page.total} calibrations ({ids}"
            f"{', …' if page.total > len(page.items) else ''}): name the one this campaign uses",
        )
    return page.items[0] if page.items else None


def _sensor_calibration(
    session: Session, sensor_device_id: int | None, calibration_id: int | None = None
) -> dict[str, Any]:
    c = _chosen_calibration(session, sensor_device_id, calibration_id)
    if c is None:
        return calibration_to_conditions(twin_device_calibration())
    out = {
        "name": c.name,
        "force_fit": [c.force_slope, c.force_intercept],
        "deformation_fit": [c.deformation_slope, c.deformation_intercept],
        "source": f"calibration {c.id} of device {sensor_device_id}",
        "calibration_id": c.id,
    }
    rng = _raw_force_range(c.raw_data)
    if rng is not None:
        out["force_range_n"] = rng
    cov = _raw_force_covariance(c)
    if cov is not None:
        out["force_fit_covariance"] = cov
    return out


def plan_runs(
    req: CampaignRequest, *, calibration: dict[str, Any], physical: bool
) -> list[RunSpec]:
    """The campaign's runs, in order, with their conditions (see the module docstring)."""
    base = RunConditions(
        stop=StopRule(float(req.stop_current_a), req.stop_signal, int(req.median_window)),
        hold_s=float(req.hold_s),
        calibration=calibration,
        backend="physical" if physical else "sim",
    ).to_json()
    cells: list[tuple[str, int, float, float, bool, int]] = []  # phase, seed, v, d, comp, rep
    if req.preset == PRESET_PAPER:
        cells += [
            ("calibration", req.seed, v, 0.0, False, r)
            for v in req.calibration_speeds_deg_s
            for r in range(req.repetitions)
        ]
        cells += [
            ("evaluation", req.seed + 2, req.evaluation_speed_deg_s, d, c, r)
            for c in (False, True)
            for d in req.drifts_ma_s
            for r in range(req.repetitions)
        ]
    else:
        cells += [
            ("main", req.seed, v, d, c, r)
            for c in req.compensation
            for v in req.speeds_deg_s
            for d in req.drifts_ma_s
            for r in range(req.repetitions)
        ]
    if len(cells) > MAX_RUNS_PER_CAMPAIGN:
        raise PlanError(
            "repetitions",
            f"the conditions × repetitions make {len(cells)} runs; a campaign holds at most "
            f"{MAX_RUNS_PER_CAMPAIGN} (split the sweep into several campaigns)",
        )
    stream: dict[str, int] = {}
    specs = []
    for phase, seed, v, d, comp, rep in cells:
        sid = stream.get(phase, 0)
        stream[phase] = sid + 1
        specs.append(
            RunSpec(
                speed_deg_s=float(v),
                drift_ma_s=float(d),
                compensation=bool(comp),
                repetition=rep,
                conditions={**base, "phase": phase, "seed": int(seed), "stream_id": sid},
                physical=physical,
            )
        )
    return specs


def create_campaign(session: Session, req: CampaignRequest) -> Campaign:
    """Validate ``req`` against the store and create the campaign with its (queued) runs.

    Nothing is enqueued: call :func:`queue_campaign`. Raises :class:`PlanError` naming a field.
    """
    if req.preset not in PRESETS:
        raise PlanError("preset", f"unknown preset {req.preset!r}; one of {', '.join(PRESETS)}")
    region = req.body_region or DEFAULT_REGION
    try:
        get_region(region)
    except ValueError as exc:
        raise PlanError("body_region", str(exc)) from None
    robot = _device(session, req.robot_device_id, "robot", "robot_device_id")
    _device(session, req.sensor_device_id, "sensor", "sensor_device_id")
    if req.model_id is not None:
        try:
            repo.get_velocity_model(session, req.model_id)
        except NotFoundError:
            raise PlanError("model_id", f"velocity model {req.model_id} does not exist") from None
    if req.preset == PRESET_CUSTOM and any(req.compensation) and req.model_id is None:
        raise PlanError("model_id", "compensated runs need a velocity model")
    physical = robot is not None and physical_runs(robot.backend)
    if robot is not None and robot.backend in driven_robot_backends():
        sensor = _device(session, req.sensor_device_id, "sensor", "sensor_device_id")
        try:
            robot_device(robot.backend, robot.config)
        except DeviceConfigError as exc:
            raise PlanError("robot_device_id", str(exc)) from None
        try:
            check_pairing(robot.backend, None if sensor is None else sensor.backend)
        except DeviceConfigError as exc:
            raise PlanError("sensor_device_id", str(exc)) from None
    calibration = _sensor_calibration(session, req.sensor_device_id, req.calibration_id)
    specs = plan_runs(req, calibration=calibration, physical=physical)
    stages = PAPER_STAGES if req.preset == PRESET_PAPER else CUSTOM_STAGES
    config = {
        "request": _plain(asdict(req)),
        "stages": [dict(s) for s in stages],
        "training": asdict(req.training),
    }
    if req.gains is not None:
        config["gains"] = {k: float(v) for k, v in req.gains.items()}
    return repo.create_campaign(
        session,
        name=req.name,
        preset=req.preset,
        config=config,
        body_region=region,
        robot_device_id=req.robot_device_id,
        sensor_device_id=req.sensor_device_id,
        model_id=req.model_id if req.preset == PRESET_CUSTOM else None,
        runs=specs,
    )


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


# --- reading state ---------------------------------------------------------------------------


def all_runs(session: Session, campaign_id: int) -> list[Run]:
    """Every run of a campaign, in campaign order (all pages)."""
    out: list[Run] = []
    offset = 0
    while True:
        page = repo.list_runs(
            session, campaign_id=campaign_id, limit=repo.MAX_PAGE_SIZE, offset=offset
        )
        out.extend(page.items)
        if not page.has_next:
            return out
        offset += len(page.items)


def latest_attempts(runs: Iterable[Run]) -> list[Run]:
    """Runs not superseded by a re-queued copy."""
    runs = list(runs)
    superseded = {r.conditions.get("requeue_of") for r in runs}
    return [r for r in runs if r.id not in superseded]


def stages_of(campaign: Campaign) -> list[dict[str, str]]:
    """The campaign's stages (an uploaded campaign has none)."""
    return [dict(s) for s in campaign.config.get("stages", [])]


def stage_index(campaign: Campaign) -> int | None:
    """Index of the active stage, or None when the campaign is not in a stage."""
    for i, st in enumerate(stages_of(campaign)):
        if st["status"] == campaign.status:
            return i
    return None


def progress(session: Session, campaign_id: int) -> dict[str, Any]:
    """Progress of a campaign: counts by status (latest attempts), fraction finished, stage."""
    campaign = repo.get_campaign(session, campaign_id)
    runs = all_runs(session, campaign_id)
    latest = latest_attempts(runs)
    counts = dict.fromkeys(("queued", "running", "done", "failed", "cancelled", "interrupted"), 0)
    for r in latest:
        counts[r.status] += 1
    total = len(latest)
    finished = total - counts["queued"] - counts["running"]
    i = stage_index(campaign)
    stages = stages_of(campaign)
    return {
        "campaign_id": campaign_id,
        "status": campaign.status,
        "stage": None if i is None else stages[i]["name"],
        "stages": [s["name"] for s in stages],
        "total_runs": total,
        "counts": counts,
        "finished_runs": finished,
        "fraction_done": (counts["done"] / total) if total else 0.0,
        "superseded_runs": len(runs) - total,
        "active": campaign.status not in (*FINAL_CAMPAIGN_STATUSES, "created"),
        "model_id": campaign.model_id,
        "error": campaign.config.get("error"),
    }


def cancel_requested(session: Session, run_id: int) -> bool:
    """Whether a running run has been asked to stop (campaign cancelling, or the run flagged)."""
    run = repo.get_run(session, run_id)
    campaign = repo.get_campaign(session, run.campaign_id)
    if campaign.status in ("cancelling", "cancelled"):
        return True
    return run_id in set(campaign.config.get("cancel_run_ids", []))


# --- moving between stages -------------------------------------------------------------------


def task_batches(system: JobSystem, runs: Sequence[Run]) -> list[list[int]]:
    """Split queued runs into task batches: physical one by one, simulated up to the batch size
    grouped by (phase, speed) so each batch is one twin call."""
    groups: dict[tuple[Any, ...], list[int]] = {}
    for r in runs:
        key = ("physical", r.id) if r.physical else (r.conditions.get("phase"), r.speed_deg_s)
        groups.setdefault(key, []).append(r.id)
    size = max(1, system.sim_batch_size)
    out = []
    for ids in groups.values():
        out += [ids[i : i + size] for i in range(0, len(ids), size)]
    return out


def _enter_stage(system: JobSystem, campaign: Campaign, stage: dict[str, str]) -> None:
    if stage["kind"] == "train":
        system.enqueue_training(campaign.id)
        return
    with system.session_factory() as s:
        runs = [
            r
            for r in latest_attempts(all_runs(s, campaign.id))
            if r.conditions.get("phase") == stage["phase"] and r.status == "queued"
        ]
    if not runs:
        advance_campaign(system, campaign.id)
        return
    for batch in task_batches(system, runs):
        system.enqueue_runs(batch)


def queue_campaign(system: JobSystem, campaign_id: int) -> Campaign:
    """Start a ``created`` campaign: enter its first stage (raises CampaignStateError)."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        stages = stages_of(campaign)
        if not stages:
            raise CampaignStateError(f"campaign {campaign_id} has nothing to queue")
        moved = repo.set_campaign_status_if(s, campaign_id, ["created"], stages[0]["status"])
    if moved is None:
        raise CampaignStateError(
            f"campaign {campaign_id} is {campaign.status!r}; only a 'created' campaign can be "
            "queued (use requeue for failed runs)"
        )
    _enter_stage(system, moved, stages[0])
    with system.session_factory() as s:
        return repo.get_campaign(s, campaign_id)


def advance_campaign(system: JobSystem, campaign_id: int) -> None:
    """Move the campaign on if its current stage is complete (safe to call any time)."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        runs = latest_attempts(all_runs(s, campaign_id))
        if campaign.status == "cancelling":
            if not any(r.status in ACTIVE_RUN_STATUSES for r in runs):
                repo.set_campaign_status_if(s, campaign_id, ["cancelling"], "cancelled")
            return
        i = stage_index(campaign)
        if i is None:
            return
        stages = stages_of(campaign)
        stage = stages[i]
        if stage["kind"] == "runs":
            mine = [r for r in runs if r.conditions.get("phase") == stage["phase"]]
            if any(r.status in ACTIVE_RUN_STATUSES for r in mine):
                return
            if any(r.status != "done" for r in mine):
                repo.set_campaign_status_if(s, campaign_id, [stage["status"]], "failed")
                return
        elif campaign.model_id is None or "gains" not in campaign.config:
            return  # the training task advances the campaign when it is done
        if i + 1 == len(stages):
            refresh_uncertainty(s, campaign_id)
            done = repo.set_campaign_status_if(s, campaign_id, [stage["status"]], "done")
            if done is not None and system.headline_mc_runs > 0:
                for key in (HEADLINE_KEY, BREACH_KEY):
                    analysis_state.save(s, key, campaign_id, {"status": "queued"})
                system.enqueue_allowable_drift(campaign_id)
                system.enqueue_breach_search(campaign_id)
            return
        moved = repo.set_campaign_status_if(
            s, campaign_id, [stage["status"]], stages[i + 1]["status"]
        )
    if moved is not None:
        _enter_stage(system, moved, stages[i + 1])


def verdict_inputs(runs: Iterable[Run]) -> list[RunVerdictInput]:
    """The campaign-verdict rule's view of runs (repeated = same phase, speed, drift, comp)."""
    return [
        RunVerdictInput(
            run_id=r.id,
            condition=(r.conditions.get("phase"), r.speed_deg_s, r.drift_ma_s, r.compensation),
            verdict=r.verdict,
            metrics=r.metrics,
            done=r.status == "done",
        )
        for r in runs
    ]


def refresh_uncertainty(session: Session, campaign_id: int) -> int:
    """Re-assess every done run's verdict with the repeatability its campaign shows (pooled
    per phase over repeated conditions, :mod:`app.analysis.campaign_verdict`); returns how many
    verdicts changed. Called when a campaign is done and after an import."""
    runs = [r for r in latest_attempts(all_runs(session, campaign_id)) if r.status == "done"]
    by_phase: dict[Any, list[Run]] = {}
    for r in runs:
        by_phase.setdefault(r.conditions.get("phase"), []).append(r)
    updates: dict[int, dict[str, Any]] = {}
    for phase_runs in by_phase.values():
        rep = campaign_repeatability(verdict_inputs(phase_runs))
        for r in phase_runs:
            if r.verdict and r.verdict.get("uncertainty_budget"):
                updates[r.id] = reassess_verdict(r.verdict, rep)
    changed = repo.reassess_run_verdicts(
        session, updates, "re-assessed with the campaign's repeatability"
    )
    evaluation = [
        r
        for r in latest_attempts(all_runs(session, campaign_id))
        if r.conditions.get("phase") != "calibration"
    ]
    repo.update_campaign(
        session,
        campaign_id,
        config_updates={"verdict": campaign_verdict(verdict_inputs(evaluation))},
    )
    return changed


def stored_verdict(campaign: Campaign) -> dict[str, Any] | None:
    """The campaign verdict stored when it was done (``None`` before)."""
    v = campaign.config.get("verdict")
    return dict(v) if v else None


def fail_campaign(system: JobSystem, campaign_id: int, from_status: str, error: str) -> None:
    """Mark a campaign ``failed`` from ``from_status`` with ``error`` in its config."""
    with system.session_factory() as s:
        repo.update_campaign(s, campaign_id, config_updates={"error": error})
        repo.set_campaign_status_if(s, campaign_id, [from_status], "failed")


# --- cancel and re-queue ---------------------------------------------------------------------


def cancel_campaign(system: JobSystem, campaign_id: int) -> Campaign:
    """Cancel queued runs, flag running ones (they stop and are marked cancelled)."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        if campaign.status in FINAL_CAMPAIGN_STATUSES:
            raise CampaignStateError(f"campaign {campaign_id} is already {campaign.status!r}")
        active = [st["status"] for st in stages_of(campaign)] + ["created", "cancelling"]
        if repo.set_campaign_status_if(s, campaign_id, active, "cancelling") is None:
            raise CampaignStateError(f"campaign {campaign_id} changed status; try again")
        for run in all_runs(s, campaign_id):
            if run.status == "queued":
                try:
                    repo.cancel_run(s, run.id)
                except IllegalTransitionError:
                    pass
    advance_campaign(system, campaign_id)
    with system.session_factory() as s:
        return repo.get_campaign(s, campaign_id)


def cancel_run(system: JobSystem, run_id: int) -> Run:
    """Cancel a queued run, or flag a running one; a finished run raises CampaignStateError."""
    with system.session_factory() as s:
        run = repo.get_run(s, run_id)
        if run.status == "queued":
            try:
                run = repo.cancel_run(s, run_id)
            except IllegalTransitionError:
                run = repo.get_run(s, run_id)
        if run.status == "running":
            campaign = repo.get_campaign(s, run.campaign_id)
            flagged = sorted({*campaign.config.get("cancel_run_ids", []), run_id})
            repo.update_campaign(s, run.campaign_id, config_updates={"cancel_run_ids": flagged})
            repo.append_run_log(s, run_id, "cancel requested")
            return repo.get_run(s, run_id)
        if run.status != "cancelled":
            raise CampaignStateError(f"run {run_id} is {run.status!r}; it cannot be cancelled")
    advance_campaign(system, run.campaign_id)
    return run


REQUEUEABLE = ("failed", "interrupted", "cancelled")


def _copy_spec(run: Run, marks: Mapping[str, Any] | None = None) -> RunSpec:
    return RunSpec(
        speed_deg_s=run.speed_deg_s,
        drift_ma_s=run.drift_ma_s,
        compensation=run.compensation,
        repetition=run.repetition,
        conditions={**run.conditions, "requeue_of": run.id, **(marks or {})},
        physical=run.physical,
        device_cell_id=run.device_cell_id,
    )


def requeue(
    system: JobSystem,
    campaign_id: int,
    run_ids: Sequence[int] | None = None,
    marks: Mapping[str, Any] | None = None,
) -> list[Run]:
    """Re-queue failed / interrupted / cancelled runs (all of the campaign's, or ``run_ids``)
    as new runs, and resume the campaign if it had stopped. Returns the new runs. ``marks``:
    extra condition keys of the copies (e.g. who re-queued them)."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        if campaign.status in ("cancelling", "created"):
            raise CampaignStateError(f"campaign {campaign_id} is {campaign.status!r}")
        latest = latest_attempts(all_runs(s, campaign_id))
        wanted = None if run_ids is None else {int(i) for i in run_ids}
        if wanted is not None:
            known = {r.id: r for r in latest}
            for rid in wanted:
                if rid not in known:
                    raise CampaignStateError(f"run {rid} is not a latest attempt of this campaign")
                if known[rid].status not in REQUEUEABLE:
                    raise CampaignStateError(f"run {rid} is {known[rid].status!r}")
        old = [r for r in latest if r.status in REQUEUEABLE and (wanted is None or r.id in wanted)]
        new_runs = (
            repo.create_runs(s, campaign_id, [_copy_spec(r, marks) for r in old]) if old else []
        )
        stages = stages_of(campaign)
        resume_at = None
        if campaign.status in ("failed", "cancelled"):
            resume_at = _first_incomplete_stage(campaign, latest_attempts(all_runs(s, campaign_id)))
            if resume_at is not None:
                moved = repo.set_campaign_status_if(
                    s, campaign_id, [campaign.status], stages[resume_at]["status"]
                )
                if moved is None:
                    resume_at = None
                else:
                    repo.update_campaign(s, campaign_id, config_updates={"error": None})
                    campaign = moved
    if resume_at is not None:
        _enter_stage(system, campaign, stages[resume_at])
        return new_runs
    i = stage_index(campaign)
    if i is not None and stages[i]["kind"] == "runs":
        current = [r for r in new_runs if r.conditions.get("phase") == stages[i]["phase"]]
        for batch in task_batches(system, current):
            system.enqueue_runs(batch)
    return new_runs


def requeue_run(system: JobSystem, run_id: int) -> Run:
    """Re-queue one failed / interrupted / cancelled run (see :func:`requeue`)."""
    with system.session_factory() as s:
        run = repo.get_run(s, run_id)
    return requeue(system, run.campaign_id, [run_id])[0]


def _first_incomplete_stage(campaign: Campaign, latest: Sequence[Run]) -> int | None:
    for i, st in enumerate(stages_of(campaign)):
        if st["kind"] == "runs":
            if any(r.status != "done" for r in latest if r.conditions.get("phase") == st["phase"]):
                return i
        elif campaign.model_id is None or "gains" not in campaign.config:
            return i
    return None
