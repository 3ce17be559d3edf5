"""Decision-grade answers for a twin campaign (:class:`app.campaigns.CampaignResult`): every run
scored with its validity and uncertainty, the campaign verdict, and the headline allowable
drift D\\* per compensation mode — the same core functions the job layer calls on stored runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .analysis.campaign_verdict import RunVerdictInput, campaign_repeatability, campaign_verdict
from .analysis.drift_probability import (
    DEFAULT_MC_RUNS,
    Compensator,
    ObservedRun,
    headline_drift,
)
from .analysis.iso15066 import DEFAULT_REGION, get_region
from .analysis.scoring import judge_run
from .analysis.validity import reassess_verdict
from .campaigns import CampaignResult
from .core.params import PlantParams


def score_campaign(
    res: CampaignResult, plant: PlantParams, region_id: str = DEFAULT_REGION
) -> list[dict[str, Any]]:
    """:func:`app.analysis.scoring.judge_run` of every run, then every verdict
    re-assessed with the repeatability the campaign's repeated conditions show."""
    lever = float(np.asarray(plant.lever_arm_m))
    scored = [
        judge_run(
            spec,
            rec,
            body_region=region_id,
            lever_arm_m=lever,
            drift_a_per_s=spec.drift_ma_s * 1e-3,
        ).scored()
        for spec, rec in zip(res.specs, res.recordings, strict=True)
    ]
    rep = campaign_repeatability(verdict_inputs(res, scored))
    for s in scored:
        s["verdict"] = reassess_verdict(s["verdict"], rep)
    return scored


def verdict_inputs(res: CampaignResult, scored: list[dict[str, Any]]) -> list[RunVerdictInput]:
    return [
        RunVerdictInput(
            run_id=i,
            condition=(spec.speed_deg_s, spec.drift_ma_s, spec.compensation),
            verdict=s["verdict"],
            metrics=s["metrics"],
        )
        for i, (spec, s) in enumerate(zip(res.specs, scored, strict=True))
    ]


def run_rows(res: CampaignResult, scored: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per-run rows for replication.json: the spec and metrics (as before) plus ``verdict``
    (label), ``validity`` and ``uncertainty`` (F and U of both judged forces)."""
    rows = res.rows()
    for row, s in zip(rows, scored, strict=True):
        v = s["verdict"]
        unc = v.get("uncertainty") or {}
        row["verdict"] = v["label"]
        row["validity"] = s["validity"]
        row["uncertainty"] = {
            key: {
                "force_n": (unc.get(key) or {}).get("force_n"),
                "expanded_n": (unc.get(key) or {}).get("expanded_n"),
                "label": (unc.get(key) or {}).get("label"),
            }
            for key in ("quasi_static", "transient")
        }
    return rows


def observed_runs(
    res: CampaignResult, scored: list[dict[str, Any]], compensation: bool
) -> list[ObservedRun]:
    """The valid runs of one compensation mode as the D\\* calibration sees them."""
    out = []
    for i, (spec, s) in enumerate(zip(res.specs, scored, strict=True)):
        v = s["verdict"]
        if spec.compensation != compensation or v["label"] == "invalid":
            continue
        m = s["metrics"]
        out.append(
            ObservedRun(
                speed_deg_s=spec.speed_deg_s,
                drift_ma_s=spec.drift_ma_s,
                force_n=float(m["steady_state_force_n"]),
                stop_time_s=s["stop_time_s"],
                run_duration_s=m.get("run_duration_s"),
                stop_threshold_a=spec.stop_current_a,
                stop_signal=spec.stop_signal,
                median_window=spec.median_window,
                failed=v["label"] == "fail",
                run_id=i,
            )
        )
    return out


def headline(
    res: CampaignResult,
    scored: list[dict[str, Any]],
    plant: PlantParams,
    *,
    compensators: dict[str, Compensator],
    region_id: str = DEFAULT_REGION,
    seed: int = 0,
    n_runs: int = DEFAULT_MC_RUNS,
    include_off: bool = True,
) -> dict[str, Any]:
    """``{"off": D* of the uncompensated runs, "on": of the compensated ones, ...}``:
    ``compensators`` maps a mode name (``"on"``, or a variant's name) to what simulates it."""
    limit = get_region(region_id).force_quasi_static_n
    out: dict[str, Any] = {}
    modes: list[tuple[str, bool, Compensator]] = (
        [("off", False, Compensator())] if include_off else []
    )
    modes += [(name, True, comp) for name, comp in compensators.items()]
    for name, comp_on, comp in modes:
        runs = observed_runs(res, scored, comp_on)
        if not runs:
            continue
        out[name] = headline_drift(
            runs,
            plant=plant,
            limit_n=limit,
            compensation=comp_on,
            compensator=comp,
            seed=seed,
            n_runs=n_runs,
        )
    return out


def campaign_summary(res: CampaignResult, scored: list[dict[str, Any]]) -> dict[str, Any]:
    """The campaign verdict (:func:`app.analysis.campaign_verdict.campaign_verdict`)."""
    return campaign_verdict(verdict_inputs(res, scored))


__all__ = ["campaign_summary", "headline", "observed_runs", "run_rows", "score_campaign"]
