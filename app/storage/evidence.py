"""Seals over stored evidence and the check of the whole store (``driftguard verify``).

- A **series** carries the SHA-256 of its values' raw bytes (and of its time axis), checked
  whenever it is decoded (:mod:`app.storage.series_codec`).
- A **run** is sealed when it reaches a final status (and again when its verdict is
  reassessed): :func:`run_sha256` over its identity, conditions (without the analysis results
  attached later, :data:`POST_RUN_CONDITION_KEYS`), results, verdict and every series' name,
  shape and hashes. The seal is stored on the run *and* in its audit entry.
- A **campaign** is sealed when it finishes: :func:`campaign_sha256` over its identity and its
  runs' seals.
- A **calibration** is sealed when created: :func:`calibration_sha256` over its values.

:func:`verify_store` re-hashes everything and walks the audit chain: a series whose bytes no
longer match, a run or calibration whose content changed after its seal, a seal that differs
from the one its audit entry recorded (content and stored seal changed together), a broken or
edited chain — each is named. Runs that finished before seals existed are listed as unsealed.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.storage import series_codec
from app.storage.audit import canonical_json, head, verify_chain
from app.storage.errors import SeriesIntegrityError
from app.storage.models import AuditRow, CalibrationRow, CampaignRow, RunRow, SeriesRow

#: Keys of ``run.conditions`` written after a run ended (analysis results), outside its seal.
POST_RUN_CONDITION_KEYS = frozenset({"mismatch"})
#: Final run statuses (sealed).
SEALED_STATUSES = frozenset({"done", "failed", "cancelled", "interrupted"})
SEAL_VERSION = 1


def _sha(obj: Any) -> str:
    return hashlib.sha256(canonical_json(obj)).hexdigest()


def run_sha256(row: RunRow, series: Iterable[SeriesRow]) -> str:
    """The seal of a run (see the module docstring)."""
    conditions = {
        k: v for k, v in (row.conditions or {}).items() if k not in POST_RUN_CONDITION_KEYS
    }
    return _sha(
        {
            "seal": SEAL_VERSION,
            "run": {
                "id": row.id,
                "campaign_id": row.campaign_id,
                "index_in_campaign": row.index_in_campaign,
                "status": row.status,
                "speed_deg_s": row.speed_deg_s,
                "drift_ma_s": row.drift_ma_s,
                "compensation": bool(row.compensation),
                "repetition": row.repetition,
                "conditions": conditions,
                "stop_time_s": row.stop_time_s,
                "stop_reason": row.stop_reason,
                "metrics": row.metrics,
                "verdict": row.verdict,
                "physical": bool(row.physical),
                "started_at": row.started_at,
                "finished_at": row.finished_at,
            },
            "series": sorted(
                [
                    s.channel,
                    s.dtype,
                    s.codec,
                    s.n_samples,
                    s.t0_s,
                    s.rate_hz,
                    s.units,
                    s.sha256,
                    s.time_codec,
                    s.time_sha256,
                ]
                for s in series
            ),
        }
    )


def campaign_sha256(row: CampaignRow, runs: Sequence[tuple[int, str | None]]) -> str:
    """The seal of a campaign: its identity and its runs' (id, seal), by id."""
    return _sha(
        {
            "seal": SEAL_VERSION,
            "campaign": {
                "id": row.id,
                "name": row.name,
                "preset": row.preset,
                "body_region": row.body_region,
                "robot_device_id": row.robot_device_id,
                "sensor_device_id": row.sensor_device_id,
                "model_id": row.model_id,
                "created_at": row.created_at,
            },
            "runs": sorted([int(i), s] for i, s in runs),
        }
    )


def calibration_sha256(row: CalibrationRow) -> str:
    """The seal of a calibration: every value it was created with."""
    return _sha(
        {
            "seal": SEAL_VERSION,
            "calibration": {
                "id": row.id,
                "device_id": row.device_id,
                "name": row.name,
                "force_slope": row.force_slope,
                "force_intercept": row.force_intercept,
                "force_r2": row.force_r2,
                "deformation_slope": row.deformation_slope,
                "deformation_intercept": row.deformation_intercept,
                "deformation_r2": row.deformation_r2,
                "date": row.date,
                "source": row.source,
                "raw_data": row.raw_data,
                "created_at": row.created_at,
            },
        }
    )


def seal_run(session: Session, row: RunRow) -> str:
    """Compute and store a run's seal (in the caller's transaction)."""
    series = session.scalars(select(SeriesRow).where(SeriesRow.run_id == row.id)).all()
    row.evidence_sha256 = run_sha256(row, series)
    return row.evidence_sha256


def seal_campaign(session: Session, row: CampaignRow) -> str:
    """Compute and store a campaign's seal (in the caller's transaction)."""
    runs = session.execute(
        select(RunRow.id, RunRow.evidence_sha256).where(RunRow.campaign_id == row.id)
    ).all()
    row.evidence_sha256 = campaign_sha256(row, [(i, s) for i, s in runs])
    return row.evidence_sha256


# --------------------------------------------------------------------------------------------
@dataclass
class VerifyReport:
    """What :func:`verify_store` checked and found."""

    series: int = 0
    runs: int = 0
    campaigns: int = 0
    calibrations: int = 0
    audit_entries: int = 0
    chain_head: str | None = None
    problems: list[str] = field(default_factory=list)
    unsealed_runs: list[int] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "checked": {
                "series": self.series,
                "runs": self.runs,
                "campaigns": self.campaigns,
                "calibrations": self.calibrations,
                "audit_entries": self.audit_entries,
            },
            "chain_head_sha256": self.chain_head,
            "problems": list(self.problems),
            "unsealed_runs": list(self.unsealed_runs),
        }


def _latest_seals(session: Session, prefix: str) -> dict[int, str]:
    """subject id → the seal its newest audit entry with a ``sha256`` recorded."""
    out: dict[int, str] = {}
    rows = session.execute(
        select(AuditRow.subject, AuditRow.detail)
        .where(AuditRow.subject.like(f"{prefix}:%"))
        .order_by(AuditRow.id)
    )
    for subject, detail in rows:
        sha = (detail or {}).get("sha256")
        if isinstance(sha, str):
            try:
                out[int(subject.split(":", 1)[1])] = sha
            except ValueError:
                continue
    return out


def verify_store(session: Session) -> VerifyReport:
    """Re-hash every series, run, campaign and calibration and walk the audit chain."""
    rep = VerifyReport()
    for s in session.scalars(select(SeriesRow).order_by(SeriesRow.id)).yield_per(200):
        rep.series += 1
        try:
            series_codec.decode(
                s.data, dtype=s.dtype, codec=s.codec, n=s.n_samples, sha256=s.sha256
            )
            if s.time_codec is not None:
                series_codec.decode_time(
                    n=s.n_samples,
                    codec=s.time_codec,
                    t0_s=s.t0_s,
                    rate_hz=s.rate_hz,
                    blob=s.time,
                    sha256=s.time_sha256,
                )
        except (SeriesIntegrityError, ValueError) as exc:
            rep.problems.append(f"run {s.run_id} series {s.channel!r}: {exc}")
    audited_runs = _latest_seals(session, "run")
    for row in session.scalars(select(RunRow).order_by(RunRow.id)):
        if row.status not in SEALED_STATUSES:
            continue
        rep.runs += 1
        if row.evidence_sha256 is None:
            rep.unsealed_runs.append(row.id)
            continue
        rep.problems.extend(_run_problems(session, row, audited_runs))
    audited_campaigns = _latest_seals(session, "campaign")
    for row in session.scalars(select(CampaignRow).order_by(CampaignRow.id)):
        if row.evidence_sha256 is None:
            continue
        rep.campaigns += 1
        runs = session.execute(
            select(RunRow.id, RunRow.evidence_sha256).where(RunRow.campaign_id == row.id)
        ).all()
        if campaign_sha256(row, [(i, s) for i, s in runs]) != row.evidence_sha256:
            rep.problems.append(
                f"campaign {row.id}: its runs or identity changed after it was sealed"
            )
        if audited_campaigns.get(row.id) != row.evidence_sha256:
            rep.problems.append(
                f"campaign {row.id}: its stored seal differs from the one the audit log recorded"
            )
    audited_cal = _latest_seals(session, "calibration")
    for row in session.scalars(select(CalibrationRow).order_by(CalibrationRow.id)):
        if row.sha256 is None:
            continue
        rep.calibrations += 1
        if calibration_sha256(row) != row.sha256:
            rep.problems.append(f"calibration {row.id}: its values changed after it was sealed")
        if audited_cal.get(row.id) != row.sha256:
            rep.problems.append(
                f"calibration {row.id}: its stored seal differs from the one the audit log recorded"
            )
    rep.audit_entries, chain_problems = verify_chain(session)
    rep.problems.extend(chain_problems)
    h = head(session)
    rep.chain_head = h.sha256 if h else None
    return rep


def run_seals(session: Session, run_ids: Iterable[int]) -> dict[int, str | None]:
    """run id → its seal (None: not sealed)."""
    ids = list(run_ids)
    if not ids:
        return {}
    rows = session.execute(select(RunRow.id, RunRow.evidence_sha256).where(RunRow.id.in_(ids)))
    return {int(i): s for i, s in rows}


def campaign_seal(session: Session, campaign_id: int) -> str | None:
    return session.scalar(select(CampaignRow.evidence_sha256).where(CampaignRow.id == campaign_id))


def _run_problems(session: Session, row: RunRow, audited: dict[int, str]) -> list[str]:
    """What no longer matches for one sealed run: its content against its seal, its seal
    against the one its audit entry recorded."""
    out = []
    series = session.scalars(select(SeriesRow).where(SeriesRow.run_id == row.id)).all()
    if run_sha256(row, series) != row.evidence_sha256:
        out.append(
            f"run {row.id} (campaign {row.campaign_id}): its content changed after it was sealed"
        )
    logged = audited.get(row.id)
    if logged is None:
        out.append(f"run {row.id}: sealed, but no audit entry records its seal")
    elif logged != row.evidence_sha256:
        out.append(f"run {row.id}: its stored seal differs from the one the audit log recorded")
    return out


def verify_runs(session: Session, run_ids: Iterable[int]) -> list[str]:
    """The seal problems of some runs, worded as :func:`verify_store` words them (series
    bytes are checked whenever they are read)."""
    ids = list(run_ids)
    if not ids:
        return []
    audited = _latest_seals(session, "run")
    problems: list[str] = []
    for row in session.scalars(select(RunRow).where(RunRow.id.in_(ids)).order_by(RunRow.id)):
        if row.status in SEALED_STATUSES and row.evidence_sha256 is not None:
            problems.extend(_run_problems(session, row, audited))
    return problems
