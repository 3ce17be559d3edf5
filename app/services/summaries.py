"""Campaign summaries from stored results (pure functions over run records).

:func:`condition_table` — the Fig. 10 table: per (drift, compensation) mean ± SD of the
steady-state force (N) and deformation (mm), steady-state current (A), worst margins against
the region's limits, pass/fail. :func:`allowable_drift` — paper §4 fit over the no-compensation
runs (every run a point) with the conservative bound, as :func:`app.replication.allowable_drift`
but from stored metrics.

Invalid runs (:mod:`app.analysis.validity`: no contact, no stop, …) are excluded from both —
they are neither passes nor fails — and every row / fit says how many were excluded.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from app.analysis.allowable_drift import compute_allowable_drift, paper_style
from app.analysis.campaign_verdict import campaign_verdict as _campaign_verdict
from app.analysis.iso15066 import DEFAULT_REGION, LIMIT_TABLE, get_region
from app.analysis.validity import verdict_view
from app.jobs.campaigns import verdict_inputs
from app.storage.records import Campaign, Run


def evaluation_runs(runs: Sequence[Run]) -> list[Run]:
    """Done runs of the evaluation phase (or of a custom/uploaded campaign)."""
    return [
        r
        for r in runs
        if r.status == "done" and r.metrics and r.conditions.get("phase") != "calibration"
    ]


def is_invalid(run: Run) -> bool:
    """Whether the run's verdict is ``invalid`` (see :func:`app.analysis.validity.verdict_view`)."""
    v = verdict_view(run.verdict, run.metrics)
    return v is not None and v.get("label") == "invalid"


def split_invalid(runs: Sequence[Run]) -> tuple[list[Run], list[Run]]:
    """(valid, invalid) of ``runs``, order kept."""
    valid = [r for r in runs if not is_invalid(r)]
    return valid, [r for r in runs if is_invalid(r)]


def _sd(values: np.ndarray) -> float:
    return float(values.std(ddof=1)) if values.size > 1 else 0.0


def _metric(run: Run, key: str) -> float:
    value = (run.metrics or {}).get(key)
    return float("nan") if value is None else float(value)


def condition_table(runs: Sequence[Run], region_id: str | None) -> list[dict[str, Any]]:
    """One row per (speed, drift, compensation) over the done evaluation runs."""
    region = get_region(region_id or DEFAULT_REGION)
    groups: dict[tuple[float, float, bool], list[Run]] = {}
    for r in evaluation_runs(runs):
        groups.setdefault((r.speed_deg_s, r.drift_ma_s, r.compensation), []).append(r)
    out = []
    for (speed, drift, comp), group in sorted(groups.items(), key=lambda kv: (kv[0][2], kv[0][:2])):
        rs, invalid = split_invalid(group)
        f = np.array([_metric(r, "steady_state_force_n") for r in rs])
        d = np.array([_metric(r, "steady_state_deformation_mm") for r in rs])
        cur = np.array([_metric(r, "steady_state_current_a") for r in rs])
        verdicts = [verdict_view(r.verdict, r.metrics) or {} for r in rs]
        qs = [v.get("quasi_static_margin_n") for v in verdicts if v]
        tr = [
            v.get("transient_margin_n") for v in verdicts if v.get("transient_margin_n") is not None
        ]
        if not rs:
            label = "invalid"
        else:
            labels = {v.get("label") for v in verdicts}
            label = "fail" if "fail" in labels else "pass" if labels == {"pass"} else "inconclusive"
        out.append(
            {
                "speed_deg_s": speed,
                "drift_ma_s": drift,
                "compensation": comp,
                "n_runs": len(rs),
                "run_ids": [r.id for r in rs],
                "n_invalid_excluded": len(invalid),
                "invalid_run_ids": [r.id for r in invalid],
                "force_mean_n": float(np.mean(f)) if rs else None,
                "force_sd_n": _sd(f) if rs else None,
                "deformation_mean_mm": float(np.mean(d)) if rs else None,
                "deformation_sd_mm": _sd(d) if rs else None,
                "current_ss_mean_a": float(np.mean(cur)) if rs else None,
                "peak_force_max_n": max(_metric(r, "peak_force_n") for r in rs) if rs else None,
                "quasi_static_limit_n": region.force_quasi_static_n,
                "transient_limit_n": region.force_transient_n,
                "quasi_static_margin_min_n": min(qs) if qs else None,
                "transient_margin_min_n": min(tr) if tr else None,
                "verdict": label,
                "body_region": region.region_id,
                "limit_table": LIMIT_TABLE["name"],
            }
        )
    return out


def campaign_verdict(campaign: Campaign, runs: Sequence[Run]) -> dict[str, Any]:
    """The campaign verdict (pass / fail / inconclusive with counts): the one stored when the
    campaign was done, else computed now from its evaluation runs (``stored`` says which)."""
    stored = campaign.config.get("verdict")
    if stored:
        return {**stored, "stored": True}
    ev = [r for r in runs if r.conditions.get("phase") != "calibration"]
    inputs = verdict_inputs(ev)
    return {**_campaign_verdict(inputs), "stored": False}


def allowable_drift(runs: Sequence[Run], region_id: str | None) -> dict[str, Any]:
    """Allowable drift from the no-compensation evaluation runs (raises ValueError when the
    campaign has too few points: at least 3 runs with differing forces, incl. drift 0)."""
    region = get_region(region_id or DEFAULT_REGION)
    off, invalid = split_invalid([r for r in evaluation_runs(runs) if not r.compensation])
    f = np.array([_metric(r, "steady_state_force_n") for r in off])
    cur = np.array([_metric(r, "steady_state_current_a") for r in off])
    zero = [_metric(r, "steady_state_current_a") for r in off if r.drift_ma_s == 0.0]
    if not zero:
        raise ValueError("no done drift-free, uncompensated run: I_ss(0) is unknown")
    durations = [_metric(r, "run_duration_s") for r in off]
    duration = float(np.nanmean(durations)) if np.isfinite(durations).any() else None
    fit = compute_allowable_drift(
        f, cur, region.force_quasi_static_n, float(np.mean(zero)), run_duration_s=duration
    )
    out = fit.to_dict()
    out["body_region"] = region.region_id
    out["limit_table"] = LIMIT_TABLE["name"]
    out["excluded_invalid"] = {"n": len(invalid), "run_ids": [r.id for r in invalid]}
    out["points"] = [
        {"run_id": r.id, "drift_ma_s": r.drift_ma_s, "force_n": float(fi), "current_a": float(ci)}
        for r, fi, ci in zip(off, f, cur, strict=True)
    ]
    out["paper_fit"] = paper_style(-0.0296, 2.604, region.force_quasi_static_n, 1.21).to_dict()
    return out
