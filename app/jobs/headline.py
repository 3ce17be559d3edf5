"""The campaign's headline allowable drift D* per compensation mode, computed once in the
background when a campaign is done and stored as its ``"headline"`` row of the analyses table
(:mod:`app.jobs.analysis_state`), so the web page, the PDF and the API show the same numbers
without a synchronous sweep. Read back it is
``{"status": "queued" | "running" | "done" | "failed", "modes": {"off": {...}, "on": {...}},
"error": ...}``; each mode is
:func:`app.analysis.drift_probability.headline_drift`'s dict (``d_star_ma_s``,
``cumulative_a``, ``confidence``, ``probability``, ...).
"""

from __future__ import annotations

import traceback
from typing import TYPE_CHECKING, Any

from app.analysis.drift_probability import Compensator, ObservedRun, headline_drift
from app.analysis.iso15066 import DEFAULT_REGION, get_region
from app.analysis.validity import verdict_view
from app.core.conditions import RunConditions
from app.core.control import PIDGains
from app.core.params import PlantParams
from app.jobs import analysis_state
from app.jobs import campaigns as campaign_jobs
from app.storage import repository as repo
from app.storage.records import Campaign, Run

if TYPE_CHECKING:
    from app.jobs.system import JobSystem

KEY = campaign_jobs.HEADLINE_KEY
#: Monte-Carlo runs per evaluated drift rate (see the analysis module).
MC_RUNS = 2000


def observed(runs: list[Run], compensation: bool) -> list[ObservedRun]:
    """Valid, done evaluation runs of one compensation mode."""
    out = []
    for r in campaign_jobs.latest_attempts(runs):
        if r.status != "done" or r.compensation != compensation or not r.metrics:
            continue
        if r.conditions.get("phase") == "calibration":
            continue
        v = verdict_view(r.verdict, r.metrics) or {}
        if v.get("label") == "invalid" or r.metrics.get("steady_state_force_n") is None:
            continue
        c = RunConditions.from_json(r.conditions)
        out.append(
            ObservedRun(
                speed_deg_s=r.speed_deg_s,
                drift_ma_s=r.drift_ma_s,
                force_n=float(r.metrics["steady_state_force_n"]),
                stop_time_s=r.stop_time_s,
                run_duration_s=r.metrics.get("run_duration_s"),
                stop_threshold_a=c.stop_current_a,
                stop_signal=c.stop_signal,
                median_window=c.median_window,
                failed=v.get("label") == "fail",
                run_id=r.id,
            )
        )
    return out


def _compensator(session, campaign: Campaign) -> Compensator:
    gains = campaign.config.get("gains")
    if campaign.model_id is None or not gains:
        return Compensator()
    from app.jobs.training import load_predictor

    return Compensator(
        predictor=load_predictor(session, campaign.model_id),
        gains=PIDGains(**{k: float(v) for k, v in gains.items() if k in ("kp", "ki", "kd")}),
    )


def compute(session, campaign: Campaign, *, n_runs: int = MC_RUNS) -> dict[str, Any]:
    """D* of each compensation mode the campaign ran (pure apart from loading its rows)."""
    runs = campaign_jobs.all_runs(session, campaign.id)
    limit = get_region(campaign.body_region or DEFAULT_REGION).force_quasi_static_n
    seed = int(campaign.config.get("request", {}).get("seed", 0))
    modes: dict[str, Any] = {}
    for name, comp_on in (("off", False), ("on", True)):
        obs = observed(runs, comp_on)
        if not obs:
            continue
        modes[name] = headline_drift(
            obs,
            plant=PlantParams(),
            limit_n=limit,
            compensation=comp_on,
            compensator=_compensator(session, campaign) if comp_on else Compensator(),
            seed=seed + 5,
            n_runs=n_runs,
        )
    return modes


def mark_queued(session, campaign_id: int) -> None:
    analysis_state.save(session, KEY, campaign_id, {"status": "queued"})


def compute_and_store(system: JobSystem, campaign_id: int, *, n_runs: int = MC_RUNS) -> None:
    """The ``allowable_drift`` task: compute and store the headline."""
    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        analysis_state.save(s, KEY, campaign_id, {"status": "running"})
        try:
            modes = compute(s, campaign, n_runs=n_runs)
        except Exception as exc:  # stored, shown; the campaign's runs are untouched
            s.rollback()
            analysis_state.save(
                s,
                KEY,
                campaign_id,
                {
                    "status": "failed",
                    "error": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc(limit=5),
                },
            )
            return
        analysis_state.save(s, KEY, campaign_id, {"status": "done", "modes": modes})


def stored(session, campaign_id: int) -> dict[str, Any]:
    """The stored headline (``{"status": "not computed"}`` when none was queued)."""
    return analysis_state.load(session, KEY, campaign_id)


__all__ = ["KEY", "compute", "compute_and_store", "mark_queued", "observed", "stored"]
