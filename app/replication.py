"""Replication of the paper on the twin: calibration campaign → net with CV → PID gains →
evaluation campaign → Fig. 10 table, allowable drift and breach search; then the compensator
comparison (the paper's NN + PID against the ``drift-observer`` variant).

PID gains of the paper's compensator: :func:`compensator_gains`, the one rule the CLI and the web
service's training stage both call: a kp × ki grid on the net, run on its own noise seed
(``seed + 1``), never the evaluation's (``seed + 2``). A fixed gain set tuned once over design
nets (:func:`tune_gains_over_nets`, :data:`DESIGN_FIXED_GAINS`) was tried and holds no better
(README, "Compensator"); neither meets a 10 % spread on every seed, the ``drift-observer``
variant does.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .analysis.allowable_drift import compute_allowable_drift, paper_style
from .analysis.drift_probability import Compensator
from .analysis.iso15066 import DEFAULT_REGION, get_region
from .analysis.verdict import verdict
from .assessment import campaign_summary, headline, run_rows, score_campaign
from .campaigns import (
    EVALUATION_DRIFTS_MA_S,
    EVALUATION_SPEED_DEG_S,
    CampaignResult,
    calibration_campaign,
    evaluation_campaign,
    run_campaign,
    run_duration_s,
)
from .compensator import (
    GAIN_GRID_KI,
    GAIN_GRID_KP,
    TUNING_REPETITIONS,
    breach_search,
    compensator_gains,
    fit_drift_observer,
    train_velocity_net,
)
from .core.control import DriftObserver, PIDGains
from .core.params import PlantParams
from .core.twin import Conditions, simulate
from .nn.artefact import save_model
from .nn.cv import CVResult
from .nn.velocity_net import NumpyMLP, VelocityNet

#: Seeds of the nets and noise used to design the fixed gains (:data:`DESIGN_FIXED_GAINS`) and the
#: drift observer's settings (the design set). The seeds the README reports (0–9) are not among
#: them.
GAIN_DESIGN_SEEDS = tuple(range(10, 20))
#: One fixed gain set for every net (kp dimensionless, ki 1/s), from
#: :func:`tune_gains_over_nets` on the design seeds with the default grid: it meets both targets
#: (spread ≤ 10 %, no-drift force within 10 %) on the most design nets. Reported for comparison
#: (``benchmarks/compensator_seeds.py``); the replication uses :func:`compensator_gains`.
DESIGN_FIXED_GAINS = PIDGains(kp=0.2, ki=0.3)
#: Repetitions per drift rate and compensator in the compensator comparison.
COMPARISON_REPETITIONS = 10
#: Name of the paper's compensator (net + PID on v_pred − v_meas) in tables and JSON.
PAPER_COMPENSATOR = "nn-pid"

Progress = Callable[[str], None]


def tune_gains_over_nets(
    nets: list[tuple[NumpyMLP, int]],
    plant: PlantParams,
    *,
    kp_grid=GAIN_GRID_KP,
    ki_grid=GAIN_GRID_KI,
    repetitions: int = TUNING_REPETITIONS,
    target: float = 0.10,
) -> tuple[PIDGains, list[dict]]:
    """Design-time tuning of one gain set over several (net, noise seed) pairs.

    For each gain set and pair: mean force per drift rate (0–90 mA/s, compensation on) and the
    mean no-drift force without compensation on the same noise; per pair the score
    max(spread, |F_on(0)/F_off(0) − 1|). Among gain sets whose runs all reach contact and stop,
    the one with the most pairs scoring ≤ ``target`` wins, ties broken by the median score.
    (The minimax choice, lowest worst score, picks kp 0.02, ki 0.1 on the design set: almost no
    compensation, a 20–30 % spread on every net.) This fixed :data:`DESIGN_FIXED_GAINS` on
    :data:`GAIN_DESIGN_SEEDS`.
    """
    drifts = np.asarray(EVALUATION_DRIFTS_MA_S)
    combos = [(kp, ki) for kp in kp_grid for ki in ki_grid]
    per_combo = len(drifts) * repetitions
    duration = run_duration_s(EVALUATION_SPEED_DEG_S, plant)
    scores = np.zeros((len(combos), len(nets)))
    spreads = np.zeros_like(scores)
    ratios = np.zeros_like(scores)
    ok = np.ones(len(combos), bool)
    for n, (mlp, noise_seed) in enumerate(nets):
        off_cond = Conditions.paper_units(
            np.full(repetitions, EVALUATION_SPEED_DEG_S), 0.0, duration_s=duration
        )
        off = simulate(plant, off_cond, seed=noise_seed, record=False).final_force_true_n.mean()
        cond = Conditions.paper_units(
            np.full(len(combos) * per_combo, EVALUATION_SPEED_DEG_S),
            np.tile(np.repeat(drifts, repetitions), len(combos)),
            compensation=True,
            duration_s=duration,
        )
        gains = PIDGains(
            kp=np.repeat([c[0] for c in combos], per_combo),
            ki=np.repeat([c[1] for c in combos], per_combo),
        )
        res = simulate(plant, cond, seed=noise_seed, predictor=mlp, gains=gains, record=False)
        force = res.final_force_true_n.reshape(len(combos), len(drifts), repetitions)
        stopped = np.isfinite(res.stop_time_s).reshape(len(combos), -1).all(axis=1)
        ok &= stopped & (force > 10.0).reshape(len(combos), -1).all(axis=1)
        f = force.mean(axis=2)
        spreads[:, n] = np.ptp(f, axis=1) / f.mean(axis=1)
        ratios[:, n] = f[:, 0] / off
        scores[:, n] = np.maximum(spreads[:, n], np.abs(ratios[:, n] - 1.0))
    table = [
        {
            "kp": p,
            "ki": i,
            "feasible": bool(ok[j]),
            "worst_score": float(scores[j].max()),
            "median_score": float(np.median(scores[j])),
            "n_meeting": int(np.sum(scores[j] <= target)),
            "spread": [float(v) for v in spreads[j]],
            "no_drift_ratio": [float(v) for v in ratios[j]],
        }
        for j, (p, i) in enumerate(combos)
    ]
    feasible = [t for t in table if t["feasible"]]
    if not feasible:
        return PIDGains(), table
    best = min(feasible, key=lambda t: (-t["n_meeting"], t["median_score"], t["kp"], t["ki"]))
    return PIDGains(kp=best["kp"], ki=best["ki"]), table


def flatness(conditions: list[dict]) -> dict:
    """Spread of the compensated force over the drift rates and its no-drift ratio.

    ``spread`` = (max − min)/mean of the per-drift mean force with compensation on;
    ``no_drift_ratio`` = F(0 mA/s, on) / F(0 mA/s, off).
    """
    c = {(x["drift_ma_s"], x["compensation"]): x for x in conditions}
    on = [c[(d, True)]["force_mean_n"] for d in EVALUATION_DRIFTS_MA_S]
    off = [c[(d, False)]["force_mean_n"] for d in EVALUATION_DRIFTS_MA_S]
    return {
        "drift_ma_s": [float(d) for d in EVALUATION_DRIFTS_MA_S],
        "force_on_n": [float(v) for v in on],
        "force_off_n": [float(v) for v in off],
        "spread": float(np.ptp(on) / np.mean(on)),
        "no_drift_ratio": float(on[0] / off[0]),
    }


def compare_compensators(
    plant: PlantParams,
    mlp: NumpyMLP,
    gains: PIDGains,
    observer: DriftObserver,
    *,
    seed: int,
    repetitions: int = COMPARISON_REPETITIONS,
) -> dict:
    """Both compensators on the same noise (``seed``): 4 °/s × 0–90 mA/s × ``repetitions``.

    The uncompensated runs are shared (same noise streams); each compensator's compensated runs
    use the same streams too, so the rows differ only by the compensator.
    """
    specs = evaluation_campaign(repetitions)
    paper = run_campaign(specs, plant, seed=seed, predictor=mlp, gains=gains)
    variant = run_campaign(specs, plant, seed=seed, observer=observer)
    return {
        "seed": seed,
        "repetitions": repetitions,
        PAPER_COMPENSATOR: flatness(summarise_conditions(paper)),
        DriftObserver.NAME: flatness(summarise_conditions(variant)),
    }


@dataclass
class Replication:
    """Everything the replication produced (JSON via :meth:`to_json`)."""

    calibration: CampaignResult
    evaluation: CampaignResult
    net: VelocityNet
    cv: CVResult
    gains: PIDGains
    gain_table: list[dict]
    conditions: list[dict]
    allowable: dict
    breach: dict
    model_meta: dict
    seed: int
    extra: dict = field(default_factory=dict)
    observer: DriftObserver | None = None
    variant_evaluation: CampaignResult | None = None
    variant_conditions: list[dict] = field(default_factory=list)
    comparison: dict = field(default_factory=dict)
    #: score_campaign output per phase ("calibration", "evaluation", "variant")
    scored: dict = field(default_factory=dict)
    #: D* per compensation mode (:func:`app.assessment.headline`)
    headline: dict = field(default_factory=dict)

    def _rows(self, phase: str, res: CampaignResult) -> list[dict]:
        return run_rows(res, self.scored[phase]) if phase in self.scored else res.rows()

    def to_json(self) -> dict:
        return {
            "driftguard_version": __version__,
            "seed": self.seed,
            "cv_mse": float(self.cv.mse_deg2),
            "cv_mse_units": "(deg/s)^2",
            "cv_r2": float(self.cv.r2),
            "cv": self.cv.to_dict(),
            "gains": {
                "kp": float(self.gains.kp),
                "ki": float(self.gains.ki),
                "kd": float(self.gains.kd),
                "v_max_rad_s": self.gains.v_max_rad_s,
                "engage_after_s": self.gains.engage_after_s,
            },
            "gain_rule": {
                "rule": "per-net kp x ki grid on the tuning noise seed (seed + 1)",
                "tuning_seed": self.seed + 1,
                "evaluation_seed": self.seed + 2,
                "objective": "min spread of the force over 0-90 mA/s among feasible gain sets",
            },
            "gain_tuning": self.gain_table,
            "conditions": self.conditions,
            "compensators": self._compensators(),
            "allowable_drift": {**self.allowable, "headline": self.headline},
            "breach_search": self.breach,
            "runs": {
                "calibration": self._rows("calibration", self.calibration),
                "evaluation": self._rows("evaluation", self.evaluation),
            },
            "campaign_verdict": self._campaign_verdict(),
            **self.extra,
        }

    def _campaign_verdict(self) -> dict | None:
        if "evaluation" not in self.scored:
            return None
        return campaign_summary(self.evaluation, self.scored["evaluation"])

    def _compensators(self) -> dict:
        """Both compensators on the evaluation noise (3 repetitions) and the comparison."""
        out: dict[str, Any] = {
            PAPER_COMPENSATOR: {
                "structure": "v_cmd = v_set + Kp*e + Ki*int(e), e = net(t, q, I_filt) - v_meas",
                "evaluation": flatness(self.conditions),
            }
        }
        if self.observer is not None:
            out[DriftObserver.NAME] = {
                "structure": "I_corr = I_meas + d_hat*t, d_hat from the residual "
                "I_meas - (c0 + c1*v_meas) in free motion",
                "parameters": self.observer.to_dict(),
                "evaluation": flatness(self.variant_conditions),
                "conditions": [c for c in self.variant_conditions if c["compensation"]],
            }
        if self.comparison:
            out["comparison"] = self.comparison
        return out


def summarise_conditions(ev: CampaignResult, region_id: str = DEFAULT_REGION) -> list[dict]:
    """Fig. 10 table: per (drift, compensation) mean ± SD of force and deformation."""
    region = get_region(region_id)
    out = []
    keys = sorted({(s.drift_ma_s, s.compensation) for s in ev.specs}, key=lambda k: (k[1], k[0]))
    for drift, comp in keys:
        idx = [
            i for i, s in enumerate(ev.specs) if s.drift_ma_s == drift and s.compensation == comp
        ]
        m = [ev.metrics[i] for i in idx]
        f = np.array([x.steady_state_force_n for x in m])
        d = np.array([x.steady_state_deformation_mm for x in m])
        cur = np.array([x.steady_state_current_a for x in m])
        verdicts = [
            verdict(
                ev.recordings[i].sensor_t_s,
                ev.recordings[i].force_n,
                None if np.isnan(ev.metrics[i].contact_time_s) else ev.metrics[i].contact_time_s,
                ev.metrics[i].steady_state_force_n,
                region,
            )
            for i in idx
        ]
        worst = min(verdicts, key=lambda v: v.quasi_static_margin_n)
        out.append(
            {
                "drift_ma_s": float(drift),
                "compensation": bool(comp),
                "n_runs": len(idx),
                "force_mean_n": float(f.mean()),
                "force_sd_n": float(f.std(ddof=1)) if len(f) > 1 else 0.0,
                "deformation_mean_mm": float(d.mean()),
                "deformation_sd_mm": float(d.std(ddof=1)) if len(d) > 1 else 0.0,
                "current_ss_mean_a": float(cur.mean()),
                "peak_force_max_n": float(max(x.peak_force_n for x in m)),
                "verdict": "pass" if all(v.passed for v in verdicts) else "fail",
                "quasi_static_margin_n": float(worst.quasi_static_margin_n),
                "quasi_static_margin_pct": float(worst.quasi_static_margin_pct),
                "body_region": region_id,
            }
        )
    return out


def allowable_drift(ev: CampaignResult, region_id: str = DEFAULT_REGION) -> dict:
    """Paper §4 fit over no-compensation runs (every run a point), plus the conservative bound."""
    limit = get_region(region_id).force_quasi_static_n
    idx = [i for i, s in enumerate(ev.specs) if not s.compensation]
    f = np.array([ev.metrics[i].steady_state_force_n for i in idx])
    cur = np.array([ev.metrics[i].steady_state_current_a for i in idx])
    i0 = np.array(
        [ev.metrics[i].steady_state_current_a for i in idx if ev.specs[i].drift_ma_s == 0.0]
    ).mean()
    duration = float(np.mean([ev.recordings[i].t_s[-1] for i in idx]))
    fit = compute_allowable_drift(f, cur, limit, float(i0), run_duration_s=duration)
    out = fit.to_dict()
    out["paper_fit"] = paper_style(-0.0296, 2.604, limit, 1.21).to_dict()
    return out


def replicate(
    *,
    seed: int = 0,
    plant: PlantParams | None = None,
    progress: Progress | None = None,
    preset: str = "paper-fit",
) -> Replication:
    """Run the whole replication on the twin (the baseline ``preset``'s plant unless ``plant``
    is given). ``replication.json`` names the preset and gives both presets side by side on
    the paper's numbers (``baseline_presets``, see :mod:`app.analysis.baseline_presets`)."""
    from .analysis.baseline_presets import preset_comparison

    preset_used = preset if plant is None else "custom"
    plant = plant or PlantParams.preset(preset)
    say = progress or (lambda _msg: None)
    say("calibration campaign")
    calib = run_campaign(calibration_campaign(), plant, seed=seed)
    say("training velocity net (5-fold CV)")
    net, cv, meta = train_velocity_net(calib, seed=seed)
    mlp = net.to_numpy()
    say("tuning PID gains on a separate seed")
    gains, table = compensator_gains(mlp, plant, seed=seed)
    say("evaluation campaign")
    ev = run_campaign(evaluation_campaign(), plant, seed=seed + 2, predictor=mlp, gains=gains)
    observer = fit_drift_observer(calib)
    variant_ev = run_campaign(evaluation_campaign(), plant, seed=seed + 2, observer=observer)
    say("analyses")
    conditions = summarise_conditions(ev)
    allow = allowable_drift(ev)
    breach = breach_search(plant, seed=seed + 3)
    comparison = compare_compensators(plant, mlp, gains, observer, seed=seed + 4)
    say("verdicts with uncertainty; allowable drift D* (Monte Carlo)")
    scored = {
        "calibration": score_campaign(calib, plant),
        "evaluation": score_campaign(ev, plant),
        "variant": score_campaign(variant_ev, plant),
    }
    headline = _headline(
        ev, scored["evaluation"], plant, {"on": Compensator(predictor=mlp, gains=gains)}, seed
    )
    headline |= _headline(
        variant_ev,
        scored["variant"],
        plant,
        {DriftObserver.NAME: Compensator(observer=observer)},
        seed,
        include_off=False,
    )
    return Replication(
        calib,
        ev,
        net,
        cv,
        gains,
        table,
        conditions,
        allow,
        breach,
        meta,
        seed,
        observer=observer,
        variant_evaluation=variant_ev,
        variant_conditions=summarise_conditions(variant_ev),
        comparison=comparison,
        scored=scored,
        headline=headline,
        extra={
            "preset": preset_used,
            "baseline_presets": preset_comparison(seed=seed),
        },
    )


def _headline(ev, scored, plant, compensators, seed, include_off=True) -> dict:
    return headline(
        ev, scored, plant, compensators=compensators, seed=seed + 5, include_off=include_off
    )


def write_outputs(rep: Replication, out_dir: Path) -> dict[str, Path]:
    """replication.json, the model artefact and the Fig. 8/9/10 PNGs."""
    from .plots import plot_fig8, plot_fig9, plot_fig10

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "replication.json"}
    paths["json"].write_text(
        json.dumps(rep.to_json(), indent=1, allow_nan=False, default=_nan_free)
    )
    paths["model"] = save_model(rep.net, out_dir / "velocity_net.safetensors", rep.model_meta)
    paths["fig8"] = plot_fig8(rep.cv, out_dir / "fig8_cv_mse.png")
    paths["fig9"] = plot_fig9(rep.evaluation, out_dir / "fig9_traces.png")
    paths["fig10"] = plot_fig10(rep.conditions, out_dir / "fig10_force_deformation.png")
    return paths


def _nan_free(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def paper_table(rep: Replication) -> list[tuple[str, str, str, str]]:
    """(quantity, paper, twin, tolerance/verdict) rows for the README and the CLI."""
    c = {(x["drift_ma_s"], x["compensation"]): x for x in rep.conditions}
    off = [c[(d, False)]["force_mean_n"] for d in EVALUATION_DRIFTS_MA_S]
    on = [c[(d, True)]["force_mean_n"] for d in EVALUATION_DRIFTS_MA_S]
    spread_on = (max(on) - min(on)) / np.mean(on)
    a = rep.allowable

    def chk(ok: bool) -> str:
        return "ok" if ok else "MISS"

    f0, i0 = c[(0.0, False)]["force_mean_n"], c[(0.0, False)]["current_ss_mean_a"]
    d0, d90 = c[(0.0, False)]["deformation_mean_mm"], c[(90.0, False)]["deformation_mean_mm"]
    return [
        (
            "steady-state force, no drift/comp (N)",
            "~47",
            f"{f0:.1f}",
            chk(abs(f0 / 47 - 1) <= 0.15),
        ),
        (
            "steady-state current, no drift (A)",
            "1.21",
            f"{i0:.3f}",
            chk(abs(i0 / 1.21 - 1) <= 0.10),
        ),
        ("deformation, no drift (mm)", "8.47", f"{d0:.2f}", chk(abs(d0 / 8.47 - 1) <= 0.10)),
        (
            "deformation, 90 mA/s no comp (mm)",
            "10.03",
            f"{d90:.2f}",
            chk(abs(d90 / 10.03 - 1) <= 0.10),
        ),
        (
            "force vs drift, no comp",
            "increasing",
            " < ".join(f"{v:.1f}" for v in off),
            chk(bool(np.all(np.diff(off) > 0))),
        ),
        (
            "force across drift, comp on",
            "flat",
            f"spread {100 * spread_on:.1f} %",
            chk(spread_on <= 0.10),
        ),
        (
            "force at 90 mA/s, comp on vs off (N)",
            "lower",
            f"{on[-1]:.1f} vs {off[-1]:.1f}",
            chk(on[-1] < off[-1]),
        ),
        *_variant_rows(rep, chk),
        ("CV R2", "0.97", f"{rep.cv.r2:.4f}", chk(rep.cv.r2 >= 0.97)),
        ("CV MSE ((deg/s)^2)", "0.0027", f"{rep.cv.mse_deg2:.4f}", chk(rep.cv.mse_deg2 <= 0.03)),
        (
            "slope of I_ss vs F (A/N)",
            "-0.0296",
            f"{a['slope_a_per_n']:.4f}",
            chk(a["slope_a_per_n"] < 0 and abs(a["slope_a_per_n"] / -0.0296 - 1) <= 0.5),
        ),
    ]


def _variant_rows(rep: Replication, chk) -> list[tuple[str, str, str, str]]:
    """Issue #10 item 4 on the ``drift-observer`` variant, measured on the comparison noise
    (``seed + 4``, :data:`COMPARISON_REPETITIONS` repetitions): with 3 repetitions the mean of
    a condition has a standard error of ≈ 1.5 N (≈ 3 %, the stop latches on 10 ms cycles, so
    forces come in ≈ 3.7 N steps), too coarse for a 10 % flatness check."""
    if not rep.comparison or DriftObserver.NAME not in rep.comparison:
        return []
    f = rep.comparison[DriftObserver.NAME]
    reps = rep.comparison["repetitions"]
    return [
        (
            f"force across drift, {DriftObserver.NAME} ({reps} reps)",
            "<= 10 %",
            f"spread {100 * f['spread']:.1f} %",
            chk(f["spread"] <= 0.10),
        ),
        (
            f"no-drift force, {DriftObserver.NAME} on / off",
            "within 10 %",
            f"{f['no_drift_ratio']:.3f}",
            chk(abs(f["no_drift_ratio"] - 1.0) <= 0.10),
        ),
    ]


def compensator_table(rep: Replication) -> list[tuple[str, str, str, str, str]]:
    """(compensator, noise, force on 0/30/60/90 mA/s, spread, no-drift ratio) rows."""
    comps = rep.to_json()["compensators"]
    rows = []
    for name in (PAPER_COMPENSATOR, DriftObserver.NAME):
        if name not in comps:
            continue
        runs = [("evaluation, 3 reps", comps[name]["evaluation"])]
        if rep.comparison:
            reps = rep.comparison["repetitions"]
            runs.append((f"comparison, {reps} reps", rep.comparison[name]))
        for label, f in runs:
            rows.append(
                (
                    name,
                    label,
                    " / ".join(f"{v:.1f}" for v in f["force_on_n"]),
                    f"{100 * f['spread']:.1f} %",
                    f"{f['no_drift_ratio']:.3f}",
                )
            )
    return rows


__all__ = ["compensator_table", "paper_table", "replicate", "write_outputs"]
