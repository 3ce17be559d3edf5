"""Comparisons of stored campaigns and runs (what the compare pages and ``/api/v1/compare/*``
show): campaign against campaign — the per-condition forces with their difference and
significance (:func:`app.analysis.compare.compare_conditions`), both campaign verdicts and both
stored headline D* values — and any runs overlaid, aligned at start, contact or stop."""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.analysis.compare import ALPHA, compare_conditions
from app.analysis.iso15066 import DEFAULT_REGION, get_region
from app.core.units import rad_to_deg
from app.jobs import campaigns as cj
from app.jobs.headline import stored as stored_headline
from app.jobs.recordings import load_recording
from app.services import summaries
from app.services.downsample import downsample
from app.storage import repository as repo
from app.storage.errors import NotFoundError, StorageError
from app.vocabulary import label


def campaign_comparison(session: Session, a_id: int, b_id: int) -> dict[str, Any]:
    """Campaign ``b_id`` against ``a_id`` (NotFoundError for an unknown id); each side names
    its body region's quasi-static force limit (N) with the words the figures print."""
    out: dict[str, Any] = {"alpha": ALPHA}
    tables = []
    for side, cid in (("a", a_id), ("b", b_id)):
        campaign = repo.get_campaign(session, cid)
        runs = cj.latest_attempts(cj.all_runs(session, cid))
        table = summaries.condition_table(runs, campaign.body_region)
        tables.append(table)
        headline = stored_headline(session, campaign.id)
        region = get_region(campaign.body_region or DEFAULT_REGION)
        out[side] = {
            "campaign_id": campaign.id,
            "name": campaign.name,
            "status": campaign.status,
            "body_region": campaign.body_region,
            "force_limit_n": region.force_quasi_static_n,
            "force_limit_label": f"{region.name} quasi-static limit "
            f"{region.force_quasi_static_n:g} N",
            "verdict": summaries.campaign_verdict(campaign, runs),
            "headline": headline,
        }
    out["same_body_region"] = out["a"]["body_region"] == out["b"]["body_region"]
    out["conditions"] = compare_conditions(tables[0], tables[1])
    return out


#: Where overlaid runs are aligned: their start, first contact or first stop command.
ALIGNMENTS = ("start", "contact", "stop")
#: Most runs one overlay shows.
MAX_OVERLAY_RUNS = 8


class OverlayError(ValueError):
    """An overlay request that cannot be followed; ``field`` names the query parameter."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def parse_run_ids(text: str | None, field: str = "query.ids") -> list[int]:
    """``"3,5, 8"`` → [3, 5, 8] (1–:data:`MAX_OVERLAY_RUNS` distinct ids, order kept);
    OverlayError naming ``field`` otherwise."""
    parts = [p.strip() for p in (text or "").split(",") if p.strip()]
    if not parts:
        raise OverlayError(field, "name at least one run id (e.g. 3,5,8)")
    if not all(p.isdigit() and int(p) > 0 for p in parts):
        raise OverlayError(field, f"{text!r} is not a comma-separated list of run ids")
    ids = list(dict.fromkeys(int(p) for p in parts))
    if len(ids) > MAX_OVERLAY_RUNS:
        raise OverlayError(field, f"at most {MAX_OVERLAY_RUNS} runs, got {len(ids)}")
    return ids


def check_alignment(align: str, field: str = "query.align") -> str:
    """``align`` if it is one of :data:`ALIGNMENTS`; OverlayError naming ``field`` otherwise."""
    if align not in ALIGNMENTS:
        raise OverlayError(field, f"{align!r} is not one of {', '.join(ALIGNMENTS)}")
    return align


def run_overlay(
    session: Session, run_ids: list[int], align: str = "start", max_points: int = 1500
) -> dict[str, Any]:
    """The runs' measured current (A), contact force (N) and joint-1 position (°) against time
    from the chosen alignment (s): the run start, its first contact or its stop command. A
    run that cannot be aligned (no contact, no stop, no recording) is listed in ``unaligned``
    with the reason, not drawn at a made-up time. ``force_limits``: the quasi-static force
    limit (N) of each body region the drawn runs' campaigns test. NotFoundError for an unknown
    run id."""
    check_alignment(align)
    runs, unaligned = [], []
    limits: dict[str, dict[str, Any]] = {}
    for run_id in run_ids:
        run = repo.get_run(session, run_id)
        campaign = repo.get_campaign(session, run.campaign_id)
        region = get_region(campaign.body_region or DEFAULT_REGION)
        ref = {
            "start": 0.0,
            "contact": (run.metrics or {}).get("contact_time_s"),
            "stop": run.stop_time_s,
        }[align]
        if ref is None or not np.isfinite(ref):
            unaligned.append({"run_id": run_id, "reason": f"the run has no {align} time"})
            continue
        try:
            rec = load_recording(session, run)
        except (NotFoundError, StorageError, ValueError, KeyError):
            unaligned.append({"run_id": run_id, "reason": "the run has no usable recording"})
            continue
        channels = {}
        for name, t, y in (
            ("current", rec.t_s, rec.current_meas_a),
            ("force", rec.sensor_t_s, rec.force_n),
            ("position", rec.t_s, rad_to_deg(np.asarray(rec.q_rad, float))),
        ):
            d = downsample(np.asarray(t, float), np.asarray(y, float), max_points=max_points)
            channels[name] = {
                "t_s": [float(v) - float(ref) for v in d.t_s],
                "values": [None if not np.isfinite(v) else float(v) for v in d.values],
            }
        runs.append(
            {
                "run_id": run.id,
                "campaign_id": campaign.id,
                "campaign_name": campaign.name,
                "label": (
                    f"run {run.id} ({campaign.name}): {run.speed_deg_s:g} °/s, "
                    f"{run.drift_ma_s:g} mA/s, compensation {'on' if run.compensation else 'off'}"
                ),
                "t_ref_s": float(ref),
                "body_region": region.region_id,
                "channels": channels,
            }
        )
        limits.setdefault(
            region.region_id,
            {
                "body_region": region.region_id,
                "label": f"{region.name} quasi-static limit {region.force_quasi_static_n:g} N",
                "force_n": region.force_quasi_static_n,
            },
        )
    return {
        "align": align,
        "runs": runs,
        "unaligned": unaligned,
        "labels": {
            "current": label("controller.current_meas_a"),
            "force": label("derived.force_n"),
            "position": label("robot.actual_q_0"),
        },
        "units": {"current": "A", "force": "N", "position": "°", "t": "s"},
        "force_limits": list(limits.values()),
    }
