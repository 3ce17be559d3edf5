"""The paper's campaigns as data, and running a campaign on the batched twin.

A campaign is a list of run specifications; the twin runs those sharing a duration in one batch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .analysis.metrics import MetricSettings, RunMetrics, run_metrics
from .core.conditions import HOLD_S
from .core.control import DriftObserver, PIDGains, VelocityPredictor
from .core.params import PlantParams
from .core.recording import RunRecording
from .core.twin import Conditions, simulate
from .core.units import rad_to_deg

#: Paper §4: calibration campaign (training data for the velocity net).
CALIBRATION_SPEEDS_DEG_S = (1.0, 3.0, 5.0, 7.0)
#: Paper §4: evaluation campaign.
EVALUATION_SPEED_DEG_S = 4.0
EVALUATION_DRIFTS_MA_S = (0.0, 30.0, 60.0, 90.0)
REPETITIONS = 3


@dataclass(frozen=True)
class RunSpec:
    """One test run in the paper's units: speed °/s, drift mA/s."""

    speed_deg_s: float
    drift_ma_s: float
    compensation: bool
    repetition: int
    stop_signal: str = "measured"
    stop_current_a: float = 1.75
    median_window: int = 40


def calibration_campaign(repetitions: int = REPETITIONS) -> list[RunSpec]:
    """1, 3, 5, 7 °/s × repetitions, no drift, no compensation."""
    return [RunSpec(s, 0.0, False, r) for s in CALIBRATION_SPEEDS_DEG_S for r in range(repetitions)]


def evaluation_campaign(repetitions: int = REPETITIONS) -> list[RunSpec]:
    """4 °/s × drift 0, 30, 60, 90 mA/s × compensation off/on × repetitions."""
    return [
        RunSpec(EVALUATION_SPEED_DEG_S, d, c, r)
        for c in (False, True)
        for d in EVALUATION_DRIFTS_MA_S
        for r in range(repetitions)
    ]


def run_duration_s(speed_deg_s: float, plant: PlantParams, hold_s: float = HOLD_S) -> float:
    """Approach time to contact at the set speed, plus margin for loading and a slowed
    (compensated) approach, plus the hold; rounded up to the cycle."""
    approach = float(rad_to_deg(np.asarray(plant.contact_angle_rad)).max()) / speed_deg_s
    return float(np.ceil((1.4 * approach + 1.0 + hold_s) * 100) / 100)


@dataclass
class CampaignResult:
    """Recordings and metrics of a campaign, index-aligned with its specs."""

    specs: list[RunSpec]
    recordings: list[RunRecording]
    metrics: list[RunMetrics]

    def rows(self) -> list[dict]:
        return [asdict(s) | m.to_dict() for s, m in zip(self.specs, self.metrics, strict=True)]


def run_campaign(
    specs: list[RunSpec],
    plant: PlantParams,
    *,
    seed: int,
    predictor: VelocityPredictor | None = None,
    gains: PIDGains | None = None,
    observer: DriftObserver | None = None,
    settings: MetricSettings | None = None,
    hold_s: float = HOLD_S,
) -> CampaignResult:
    """Run every spec on the twin (one batch per distinct duration); keep spec order.

    Run ``i`` of the campaign uses noise stream ``[seed, i]`` whatever its batch. With
    ``observer`` the compensated runs use the ``drift-observer`` variant (no predictor needed).
    """
    recordings: list[RunRecording | None] = [None] * len(specs)
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(specs):
        key = (run_duration_s(s.speed_deg_s, plant, hold_s), s.stop_signal, s.median_window)
        groups.setdefault(key, []).append(i)
    for (duration, signal, window), idx in groups.items():
        cond = Conditions.paper_units(
            [specs[i].speed_deg_s for i in idx],
            [specs[i].drift_ma_s for i in idx],
            compensation=[specs[i].compensation for i in idx],
            stop_signal=signal,
            median_window=window,
            stop_threshold_a=np.array([specs[i].stop_current_a for i in idx]),
            duration_s=duration,
        )
        batch = simulate(
            plant,
            cond,
            seed=seed,
            predictor=predictor,
            gains=gains,
            observer=observer,
            stream_ids=idx,
        )
        for j, i in enumerate(idx):
            recordings[i] = batch.run(j)
    lever = float(np.asarray(plant.lever_arm_m))
    recs = [r for r in recordings if r is not None]
    metrics = [run_metrics(r, settings, lever_arm_m=lever) for r in recs]
    return CampaignResult(specs=list(specs), recordings=recs, metrics=metrics)
