"""Collect a report's data from the store (the only part of :mod:`app.reports` that reads it).

:func:`campaign_report_data` and :func:`run_report_data` turn a campaign or a run into a
:class:`~app.reports.data.ReportData` using the repository, the campaign summaries of
:mod:`app.services.summaries`, the stored series (traces and SHA-256s) and the velocity-net
artefact;
:func:`git_commit` reads the commit at report time. Nothing here renders; nothing is written.
"""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

import app
from app.analysis.iso15066 import (
    DEFAULT_REGION,
    FIELD_FORCE_QS,
    FIELD_FORCE_TR,
    FIELD_PRESSURES_QS,
    BodyRegion,
    get_region,
)
from app.analysis.metrics import MetricSettings
from app.analysis.validity import verdict_view
from app.analysis.verdict import DEFAULT_TRANSIENT_WINDOW_S
from app.core.calibration import DeviceCalibration, LinearFit
from app.core.conditions import RunConditions
from app.core.params import twin_device_calibration
from app.devices import registry
from app.jobs import campaigns as cj
from app.jobs import mismatch as mj
from app.jobs.breach import stored as breach_stored
from app.jobs.headline import stored as headline_stored
from app.jobs.recordings import load_recording
from app.nn.artefact import ModelArtefactError, load_model
from app.reports.data import (
    AuditLine,
    CalibrationInfo,
    DeviceInfo,
    Evidence,
    MismatchInfo,
    ModelCard,
    Protocol,
    ReportData,
    RunSummary,
    SeriesHash,
    Trace,
)
from app.services import summaries
from app.services.compare import OverlayError, campaign_comparison, run_overlay
from app.storage import repository as repo
from app.storage.errors import NotFoundError, StorageError
from app.storage.records import Campaign, Device, Run

RESULTS_ATTACHMENT = "results.json"


# --- environment -----------------------------------------------------------------------------


def git_commit(repo_dir: str | Path | None = None) -> str:
    """``git rev-parse HEAD`` of the source tree (``-dirty`` appended when tracked files have
    uncommitted changes), or ``"unknown"`` when git or the repository is not available."""
    where = Path(repo_dir) if repo_dir is not None else Path(app.__file__).resolve().parent.parent
    try:
        head = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if len(head) != 40:
        return "unknown"
    return head + ("-dirty" if status else "")


# --- pieces ----------------------------------------------------------------------------------


def _distinct(items: Iterable[Any]) -> tuple[Any, ...]:
    out: list[Any] = []
    for v in items:
        if v is not None and v not in out:
            out.append(v)
    try:
        return tuple(sorted(out))
    except TypeError:
        return tuple(out)


def _scalar_details(config: dict[str, Any], skip: Iterable[str]) -> tuple[tuple[str, str], ...]:
    skip = set(skip)
    rows = []
    for k, v in sorted(config.items()):
        if k in skip or isinstance(v, dict | list):
            continue
        rows.append((f"Config: {k}", str(v)))
    return tuple(rows[:12])


def _backends(runs: Sequence[Run]) -> tuple[str, ...]:
    return _distinct(str(r.conditions.get("backend", "sim")) for r in runs)


def robot_info(device: Device | None, runs: Sequence[Run]) -> DeviceInfo:
    """The robot as configured; without a device row, what the runs say (the twin)."""
    versions = _distinct(r.conditions.get("controller_version") for r in runs)
    if device is None:
        sim = all(b == "sim" for b in _backends(runs))
        return DeviceInfo(
            role="robot",
            device_id=None,
            name="UR10 digital twin (no robot device configured)" if sim else "not recorded",
            backend=", ".join(_backends(runs)) or "not recorded",
            model=registry.spec("robot", "sim").model if sim else None,
            serial=None,
            controller_version=", ".join(map(str, versions)) or None,
        )
    cfg = dict(device.config)
    model = cfg.get("model") or cfg.get("robot_model")
    spec = registry.spec("robot", device.backend)
    if model is None and spec is not None and not spec.hardware:
        model = spec.model or None  # the twin and the fake controller are what their spec says
    version = cfg.get("controller_version") or (", ".join(map(str, versions)) or None)
    return DeviceInfo(
        role="robot",
        device_id=device.id,
        name=device.name,
        backend=device.backend,
        model=None if model is None else str(model),
        serial=device.serial,
        controller_version=None if version is None else str(version),
        details=_scalar_details(cfg, ("model", "robot_model", "controller_version")),
    )


def sensor_info(device: Device | None, runs: Sequence[Run]) -> DeviceInfo:
    """The biofidelic measuring device; without a device row, what the runs say."""
    if device is None:
        sim = all(b == "sim" for b in _backends(runs))
        return DeviceInfo(
            role="sensor",
            device_id=None,
            name=(
                "Forearm surrogate twin with FDC2214 (no sensor device configured)"
                if sim
                else "not recorded"
            ),
            backend=", ".join(_backends(runs)) or "not recorded",
            model="capacitive FDC2214 in a biofidelic forearm surrogate — simulated"
            if sim
            else None,
        )
    cfg = dict(device.config)
    model = cfg.get("model") or cfg.get("sensor_model")
    if model is None and device.backend == "sim":
        model = "capacitive FDC2214 in a biofidelic forearm surrogate — simulated"
    return DeviceInfo(
        role="sensor",
        device_id=device.id,
        name=device.name,
        backend=device.backend,
        model=None if model is None else str(model),
        serial=device.serial,
        details=_scalar_details(cfg, ("model", "sensor_model")),
    )


def _r2(value: Any) -> float | None:
    if value is None:
        return None
    f = float(value)
    return f if math.isfinite(f) else None


def run_calibration_range(c: dict[str, Any]) -> tuple[float, float] | None:
    """The fitted force range (N) of a run's stored calibration, as the scorer resolves it."""
    rng = c.get("force_range_n")
    cal = DeviceCalibration(
        name=str(c.get("name", "")),
        force_fit=LinearFit(*(float(v) for v in c["force_fit"])),
        deformation_fit=LinearFit(*(float(v) for v in c["deformation_fit"])),
        force_range_n=None if not rng else (float(rng[0]), float(rng[1])),
    )
    return cal.fit_force_range_n()


def calibrations_of(session: Session, runs: Sequence[Run]) -> tuple[CalibrationInfo, ...]:
    """The distinct calibrations the runs used (from ``run.conditions["calibration"]``), with
    R² and date from the stored calibration where the runs name one."""
    groups: dict[str, tuple[dict[str, Any], list[int]]] = {}
    for r in runs:
        c = r.conditions.get("calibration")
        if not c:
            continue
        key = json.dumps(c, sort_keys=True, default=str)
        groups.setdefault(key, (c, []))[1].append(r.id)
    twin = twin_device_calibration()
    out = []
    for c, ids in groups.values():
        fs, fi = (float(v) for v in c["force_fit"])
        ds, di = (float(v) for v in c["deformation_fit"])
        f_r2 = _r2(c.get("force_r2"))
        d_r2 = _r2(c.get("deformation_r2"))
        date = str(c.get("date", ""))
        source = str(c.get("source", ""))
        cal_id = c.get("calibration_id")
        if cal_id is not None:
            try:
                stored = repo.get_calibration(session, int(cal_id))
                f_r2, d_r2 = _r2(stored.force_r2), _r2(stored.deformation_r2)
                date = stored.date or date
                source = stored.source or source
            except NotFoundError:
                source += f" (calibration {cal_id} no longer stored)"
        elif c.get("name") == twin.name and np.allclose(
            [fs, fi, ds, di],
            [
                twin.force_fit.slope,
                twin.force_fit.intercept,
                twin.deformation_fit.slope,
                twin.deformation_fit.intercept,
            ],
        ):
            f_r2, d_r2 = _r2(twin.force_fit.r2), _r2(twin.deformation_fit.r2)
        out.append(
            CalibrationInfo(
                name=str(c.get("name", "")),
                calibration_id=None if cal_id is None else int(cal_id),
                force_slope_n_per_count=fs,
                force_intercept_n=fi,
                force_r2=f_r2,
                deformation_slope_mm_per_count=ds,
                deformation_intercept_mm=di,
                deformation_r2=d_r2,
                date=date,
                source=source,
                run_ids=tuple(ids),
                force_range_n=run_calibration_range(c),
            )
        )
    return tuple(out)


def protocol_of(campaign: Campaign, runs: Sequence[Run], superseded: int = 0) -> Protocol:
    """The test protocol: distinct settings over ``runs`` plus the campaign's request."""
    req = campaign.config.get("request", {}) or {}
    counts = dict.fromkeys(("done", "queued", "running", "failed", "cancelled", "interrupted"), 0)
    for r in runs:
        counts[r.status] = counts.get(r.status, 0) + 1
    ms = MetricSettings()
    windows = _distinct(
        float(r.verdict["transient_window_s"])
        for r in runs
        if r.verdict and r.verdict.get("transient_window_s") is not None
    ) or (DEFAULT_TRANSIENT_WINDOW_S,)
    poses = _distinct(tuple(r.conditions["pose_deg"]) for r in runs if r.conditions.get("pose_deg"))
    reps = {r.repetition for r in runs}
    gains = campaign.config.get("gains")
    return Protocol(
        preset=campaign.preset,
        stages=tuple(s.get("name", "") for s in campaign.config.get("stages", [])),
        speeds_deg_s=_distinct(r.speed_deg_s for r in runs),
        drifts_ma_s=_distinct(r.drift_ma_s for r in runs),
        compensation=_distinct(r.compensation for r in runs),
        repetitions=int(req.get("repetitions") or (max(reps) + 1 if reps else 0)) or None,
        hold_s=_distinct(r.conditions.get("hold_s") for r in runs),
        stop_signal=_distinct(r.conditions.get("stop_signal") for r in runs),
        stop_current_a=_distinct(r.conditions.get("stop_current_a") for r in runs),
        median_window_samples=_distinct(r.conditions.get("median_window") for r in runs),
        robot_cycle_s=_distinct(r.conditions.get("cycle_s") for r in runs),
        sensor_rate_hz=_distinct(r.conditions.get("sensor_rate_hz") for r in runs),
        transient_window_s=windows,
        settle_window_s=ms.settle_window_s,
        contact_force_n=ms.contact_force_n,
        rest_speed_rad_s=ms.rest_speed_rad_s,
        gains=None if not gains else {k: float(v) for k, v in gains.items()},
        seed=req.get("seed"),
        backends=_backends(runs),
        pose_deg=tuple(float(v) for v in poses[0]) if len(poses) == 1 else None,
        run_counts=counts,
        superseded_runs=superseded,
    )


def run_summary(r: Run) -> RunSummary:
    """A run's stored conditions and results."""
    err = (r.error or "").strip()
    return RunSummary(
        run_id=r.id,
        index_in_campaign=r.index_in_campaign,
        phase=r.conditions.get("phase"),
        status=r.status,
        speed_deg_s=r.speed_deg_s,
        drift_ma_s=r.drift_ma_s,
        compensation=r.compensation,
        repetition=r.repetition,
        stop_time_s=r.stop_time_s,
        stop_reason=r.stop_reason,
        metrics=r.metrics,
        verdict=verdict_view(r.verdict, r.metrics),
        backend=r.conditions.get("backend"),
        started_at=r.started_at,
        finished_at=r.finished_at,
        error=err.splitlines()[-1][:500] if err else None,
        deadline_misses=int(r.deadline_misses),
        executor=r.conditions.get("executor"),
    )


def trace_of(session: Session, run: Run) -> Trace | None:
    """A run's recorded traces (None when it has no usable recording)."""
    try:
        rec = load_recording(session, run)
    except (NotFoundError, ValueError, KeyError, StorageError):
        return None
    m = run.metrics or {}
    contact = m.get("contact_time_s")
    conds = RunConditions.from_json(run.conditions)
    return Trace.of_recording(
        rec,
        run_id=run.id,
        speed_deg_s=run.speed_deg_s,
        drift_ma_s=run.drift_ma_s,
        compensation=run.compensation,
        stop_current_a=conds.stop_current_a,
        stop_signal=conds.stop_signal,
        stop_time_s=run.stop_time_s,
        contact_time_s=None if contact is None else float(contact),
    )


def representative_runs(runs: Sequence[Run], max_drifts: int = 3) -> list[Run]:
    """Fig. 9's runs: the first repetition of the lowest, a middle and the highest drift rate,
    compensation off and on (done evaluation runs at the most common speed)."""
    ev, _ = summaries.split_invalid(summaries.evaluation_runs(runs))
    if not ev:
        return []
    speeds = [r.speed_deg_s for r in ev]
    speed = max(set(speeds), key=speeds.count)
    ev = [r for r in ev if r.speed_deg_s == speed]
    drifts = sorted({r.drift_ma_s for r in ev})
    if len(drifts) > max_drifts:
        drifts = [drifts[0], drifts[len(drifts) // 2], drifts[-1]][:max_drifts]
    chosen = []
    for d in drifts:
        for comp in (False, True):
            cands = sorted(
                (r for r in ev if r.drift_ma_s == d and r.compensation == comp),
                key=lambda r: (r.repetition, r.id),
            )
            if cands:
                chosen.append(cands[0])
    return chosen


def model_card(session: Session, model_id: int) -> ModelCard:
    """The stored velocity model with its artefact's verified JSON document."""
    model = repo.get_velocity_model(session, model_id)
    doc: dict[str, Any] | None = None
    error = None
    try:
        blob = repo.load_velocity_model_artefact(session, model_id)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "model.safetensors"
            path.write_bytes(blob)
            _mlp, doc = load_model(path)
    except (ModelArtefactError, StorageError) as exc:
        error = str(exc)
    return ModelCard(
        model_id=model.id,
        name=model.name,
        sha256=model.sha256,
        size_bytes=model.size_bytes,
        created_at=model.created_at,
        training_campaign_id=model.training_campaign_id,
        cv_mse_deg2=model.cv_mse_deg2,
        cv_r2=model.cv_r2,
        training=dict(model.metadata),
        artefact_doc=doc,
        artefact_error=error,
    )


def integrity_of(session: Session, runs: Sequence[Run]) -> tuple[SeriesHash, ...]:
    """Every stored channel of ``runs`` with its SHA-256, by run then channel."""
    out = []
    for r in runs:
        for s in repo.list_series(session, r.id):
            out.append(
                SeriesHash(
                    run_id=r.id,
                    channel=s.channel,
                    dtype=s.dtype,
                    n_samples=s.n_samples,
                    rate_hz=s.rate_hz,
                    units=s.units,
                    sha256=s.sha256,
                )
            )
    return tuple(out)


def evidence_of(session: Session, campaign_id: int, runs: Sequence[Run]) -> Evidence:
    """The seals of the campaign and ``runs`` and the newest audit entries about them."""
    from app.storage import audit
    from app.storage.evidence import campaign_seal, run_seals, verify_runs

    ids = [r.id for r in runs]
    seals = run_seals(session, ids)
    subjects = [f"campaign:{campaign_id}", *(f"run:{i}" for i in ids)]
    subjects += [
        f"/api/v1/campaigns/{campaign_id}{tail}" for tail in ("", "/queue", "/cancel", "/requeue")
    ]
    subjects += [f"/campaigns/{campaign_id}{tail}" for tail in ("/cancel", "/requeue")]
    entries = audit.entries_for(session, subjects, limit=40)
    note_rows = audit.entries_with_action(session, "note", subjects)
    notes = tuple(
        (r.id, r.at, r.actor, r.subject, str((r.detail or {}).get("text", ""))) for r in note_rows
    )
    head = audit.head(session)
    return Evidence(
        problems=tuple(verify_runs(session, ids)),
        campaign_seal=campaign_seal(session, campaign_id),
        run_seals=tuple((i, seals.get(i)) for i in ids),
        chain_head=head.sha256 if head else None,
        chain_length=head.id if head else 0,
        entries=tuple(
            AuditLine(e.id, e.at, e.actor, e.action, e.subject, e.source, e.sha256) for e in entries
        ),
        notes=notes,
    )


def _evidence_notices(ev: Evidence) -> tuple[str, ...]:
    return tuple(
        f"EVIDENCE CHECK FAILED: {p}. What this report shows for it may have been altered; "
        "run 'driftguard verify'."
        for p in ev.problems
    )


def _notices(
    region: BodyRegion,
    runs: Sequence[Run],
    model: ModelCard | None,
    superseded: int,
) -> tuple[str, ...]:
    out = []
    backends = _backends(runs)
    if "sim" in backends:
        out.append(
            "Results come from DriftGuard's simulated collision twin, not from measurements on a "
            "physical robot cell. They do not by themselves demonstrate conformity of a cell."
        )
    if region.unconfirmed:
        names = {
            FIELD_FORCE_QS: "quasi-static force",
            FIELD_FORCE_TR: "transient force",
            FIELD_PRESSURES_QS: "quasi-static pressures",
        }
        fields = ", ".join(names.get(f, f) for f in region.unconfirmed_fields)
        out.append(
            f"Limit values of {region.name} are UNCONFIRMED against a primary source ({fields})."
        )
    pending = [r for r in runs if r.status != "done"]
    if pending:
        out.append(
            f"{len(pending)} of {len(runs)} runs are not done "
            f"({', '.join(sorted({r.status for r in pending}))}); they have no verdict."
        )
    if superseded:
        out.append(f"{superseded} earlier attempts were re-queued; only the latest are reported.")
    if model is not None and model.artefact_error:
        out.append(f"The velocity-net artefact failed verification: {model.artefact_error}")
    if model is not None and model.cv_r2 is None:
        out.append("The velocity net's cross-validation scores are not computed yet.")
    return tuple(out)


def mismatch_info(
    entry: dict[str, Any] | None, scope: str, target_id: int, prefer_run: int | None = None
) -> MismatchInfo | None:
    """A done analysis entry as report data (None unless done with a result). The overlay
    kept is ``prefer_run``'s, else that of the run with the strongest located window."""
    if not entry or entry.get("status") != "done" or not entry.get("result"):
        return None
    result = entry["result"]
    overlays = mj.unpack_overlays(entry.get("overlays"))
    chosen = None
    if overlays:
        if prefer_run is not None:
            chosen = next((o for o in overlays if o.get("run_id") == prefer_run), None)
        if chosen is None:
            located = result.get("located") or []
            name = located[0].get("run") if located else None
            chosen = next((o for o in overlays if o.get("run") == name), overlays[0])
    return MismatchInfo(
        scope=scope,
        target_id=target_id,
        run_ids=tuple(int(i) for i in entry.get("run_ids") or ()),
        finished_at=entry.get("finished_at"),
        result=result,
        overlay=chosen,
    )


def _mismatch_payload(info: MismatchInfo | None) -> dict[str, Any]:
    """The analysis in results.json (absent without one, so older documents keep their ids)."""
    if info is None:
        return {}
    r = info.result
    keys = ("verdict", "effects", "located", "rms_before", "rms_after", "noise_floor")
    return {
        "mismatch": {
            "scope": info.scope,
            "target_id": info.target_id,
            "run_ids": list(info.run_ids),
            **{k: r.get(k) for k in keys},
            "baseline_parameters": r.get("baseline_parameters"),
        }
    }


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _stored_or_none(state: dict[str, Any]) -> dict[str, Any] | None:
    """A background job's stored state, or ``None`` when it was never asked for."""
    return None if state.get("status") == "not computed" else state


def _done_result(state: dict[str, Any]) -> dict[str, Any] | None:
    """The result of a background job's stored state when it is done, else ``None``."""
    return state.get("result") if state.get("status") == "done" else None


#: Samples per overlaid channel fetched for print (as ``figures.MAX_POINTS`` decimates to).
OVERLAY_PRINT_POINTS = 1200


def _overlay_payload(overlay: dict[str, Any]) -> dict[str, Any]:
    """What the results attachment keeps of an overlay: the runs and their time zeros (the
    traces themselves are in the runs' series, hashed in the integrity section)."""
    return {
        "align": overlay["align"],
        "runs": [
            {k: r[k] for k in ("run_id", "campaign_id", "label", "t_ref_s", "body_region")}
            for r in overlay["runs"]
        ],
        "unaligned": overlay["unaligned"],
        "force_limits": overlay["force_limits"],
    }


def _results_json(payload: dict[str, Any]) -> bytes:
    return json.dumps(payload, sort_keys=True, indent=1, default=_json_default).encode("utf-8")


def _payload(
    kind: str,
    campaign: Campaign,
    region: BodyRegion,
    runs: Sequence[RunSummary],
    conditions: Sequence[dict[str, Any]],
    allowable: dict[str, Any] | None,
    model: ModelCard | None,
    integrity: Sequence[SeriesHash],
    headline: dict[str, Any] | None = None,
) -> dict[str, Any]:
    return {
        "format": "driftguard-report-results/1",
        "kind": kind,
        "campaign_id": campaign.id,
        "campaign_name": campaign.name,
        "body_region": region.to_dict(),
        "conditions": list(conditions),
        "runs": [
            {
                "run_id": r.run_id,
                "phase": r.phase,
                "status": r.status,
                "speed_deg_s": r.speed_deg_s,
                "drift_ma_s": r.drift_ma_s,
                "compensation": r.compensation,
                "repetition": r.repetition,
                "stop_time_s": r.stop_time_s,
                "metrics": r.metrics,
                "verdict": r.verdict,
            }
            for r in runs
        ],
        "allowable_drift": allowable,
        "allowable_drift_headline": headline,
        "campaign_verdict": campaign.config.get("verdict"),
        "model": None
        if model is None
        else {"model_id": model.model_id, "sha256": model.sha256, "cv_r2": model.cv_r2},
        "series": [
            {"run_id": s.run_id, "channel": s.channel, "n_samples": s.n_samples, "sha256": s.sha256}
            for s in integrity
        ],
    }


def _now(generated_at: datetime | None) -> datetime:
    if generated_at is None:
        return datetime.now(UTC).replace(microsecond=0)
    return generated_at if generated_at.tzinfo else generated_at.replace(tzinfo=UTC)


def _device_or_none(session: Session, device_id: int | None) -> Device | None:
    if device_id is None:
        return None
    try:
        return repo.get_device(session, device_id)
    except NotFoundError:
        return None


# --- entry points ----------------------------------------------------------------------------


def campaign_report_data(
    session: Session,
    campaign_id: int,
    *,
    generated_at: datetime | None = None,
    commit: str | None = None,
    compare_with: int | None = None,
    overlay_runs: list[int] | None = None,
    overlay_align: str = "contact",
) -> ReportData:
    """Everything the campaign report shows (raises NotFoundError for an unknown id); with
    ``compare_with``, also this campaign against that one, and with ``overlay_runs`` those runs
    (of any campaigns) overlaid at ``overlay_align`` (each a section of its own)."""
    campaign = repo.get_campaign(session, campaign_id)
    comparison = (
        None if compare_with is None else campaign_comparison(session, compare_with, campaign_id)
    )
    try:
        overlay = (
            None
            if overlay_runs is None
            else run_overlay(session, overlay_runs, overlay_align, max_points=OVERLAY_PRINT_POINTS)
        )
    except NotFoundError as exc:  # a run named in the request, not the report's subject
        raise OverlayError("query.overlay_runs", str(exc)) from None
    headline = _stored_or_none(headline_stored(session, campaign_id))
    breach = breach_stored(session, campaign_id)
    every = cj.all_runs(session, campaign_id)
    runs = cj.latest_attempts(every)
    superseded = len(every) - len(runs)
    region = get_region(campaign.body_region or DEFAULT_REGION)
    conditions = summaries.condition_table(runs, region.region_id)
    try:
        allowable = summaries.allowable_drift(runs, region.region_id)
        note = ""
    except (ValueError, ZeroDivisionError, FloatingPointError) as exc:
        allowable, note = None, f"Not available for this campaign: {exc}."
    model = None if campaign.model_id is None else model_card(session, campaign.model_id)
    model_note = (
        "No velocity network: compensation is off in every run of this campaign."
        if model is None
        else ""
    )
    summaries_ = tuple(run_summary(r) for r in runs)
    traces = tuple(t for t in (trace_of(session, r) for r in representative_runs(runs)) if t)
    integrity = integrity_of(session, runs)
    mismatch = mismatch_info(mj.campaign_analysis(session, campaign.id), "campaign", campaign.id)
    blob = _results_json(
        _payload(
            "campaign",
            campaign,
            region,
            summaries_,
            conditions,
            allowable,
            model,
            integrity,
            headline,
        )
        | _mismatch_payload(mismatch)
        | ({} if comparison is None else {"comparison": comparison})
        | ({} if overlay is None else {"overlay": _overlay_payload(overlay)})
    )
    digest = hashlib.sha256(blob).hexdigest()
    ev = evidence_of(session, campaign.id, runs)
    return ReportData(
        kind="campaign",
        document_id=f"DG-C{campaign.id:05d}-{digest[:8].upper()}",
        generated_at=_now(generated_at),
        software_version=app.__version__,
        git_commit=commit if commit is not None else git_commit(),
        campaign_id=campaign.id,
        campaign_name=campaign.name,
        campaign_status=campaign.status,
        campaign_created_at=campaign.created_at,
        robot=robot_info(_device_or_none(session, campaign.robot_device_id), runs),
        sensor=sensor_info(_device_or_none(session, campaign.sensor_device_id), runs),
        calibrations=calibrations_of(session, runs),
        region=region,
        protocol=protocol_of(campaign, runs, superseded),
        runs=summaries_,
        conditions=tuple(conditions),
        traces=traces,
        allowable_drift=allowable,
        allowable_drift_note=note,
        breach_search=_done_result(breach),
        breach_search_status=str(breach["status"]),
        headline=headline,
        model=model,
        model_note=model_note,
        integrity=integrity,
        notices=(*_notices(region, runs, model, superseded), *_evidence_notices(ev)),
        attachments={RESULTS_ATTACHMENT: blob},
        mismatch=mismatch,
        evidence=ev,
        comparison=comparison,
        overlay=overlay,
    )


def run_report_data(
    session: Session,
    run_id: int,
    *,
    generated_at: datetime | None = None,
    commit: str | None = None,
) -> ReportData:
    """Everything the single-run report shows (raises NotFoundError for an unknown id)."""
    run = repo.get_run(session, run_id)
    campaign = repo.get_campaign(session, run.campaign_id)
    region = get_region(campaign.body_region or DEFAULT_REGION)
    runs = [run]
    model = None
    if run.compensation and campaign.model_id is not None:
        model = model_card(session, campaign.model_id)
    model_note = (
        "No velocity network: compensation is off in this run."
        if not run.compensation
        else "Compensation is on but the campaign records no velocity model."
    )
    summary = (run_summary(run),)
    trace = trace_of(session, run) if run.status == "done" else None
    integrity = integrity_of(session, runs)
    mismatch = mismatch_info(mj.run_analysis(session, run.id), "run", run.id)
    if mismatch is None:
        whole = mismatch_info(
            mj.campaign_analysis(session, campaign.id), "campaign", campaign.id, prefer_run=run.id
        )
        mismatch = whole if whole is not None and run.id in whole.run_ids else None
    blob = _results_json(
        _payload(
            "run",
            campaign,
            region,
            summary,
            (),
            None,
            model,
            integrity,
            _stored_or_none(headline_stored(session, campaign.id)),
        )
        | _mismatch_payload(mismatch)
    )
    digest = hashlib.sha256(blob).hexdigest()
    ev = evidence_of(session, campaign.id, runs)
    return ReportData(
        kind="run",
        document_id=f"DG-R{run.id:05d}-{digest[:8].upper()}",
        generated_at=_now(generated_at),
        software_version=app.__version__,
        git_commit=commit if commit is not None else git_commit(),
        campaign_id=campaign.id,
        campaign_name=campaign.name,
        campaign_status=campaign.status,
        campaign_created_at=campaign.created_at,
        robot=robot_info(_device_or_none(session, campaign.robot_device_id), runs),
        sensor=sensor_info(_device_or_none(session, campaign.sensor_device_id), runs),
        calibrations=calibrations_of(session, runs),
        region=region,
        protocol=protocol_of(campaign, runs),
        runs=summary,
        traces=() if trace is None else (trace,),
        allowable_drift=None,
        allowable_drift_note=(
            "The allowable drift is fitted over many runs (the uncompensated runs at several "
            f"drift rates): see the report of campaign {campaign.id}."
        ),
        breach_search=None,
        model=model,
        model_note=model_note,
        integrity=integrity,
        notices=(*_notices(region, runs, model, 0), *_evidence_notices(ev)),
        run_id=run.id,
        attachments={RESULTS_ATTACHMENT: blob},
        mismatch=mismatch,
        evidence=ev,
    )
