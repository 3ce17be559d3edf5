"""The paper's campaigns as data, and running a campaign on the batched twin.

A campaign is a list of run specifications; the twin runs those sharing a duration in one batch.
:func:`simulate_specs` is the one way specs become twin recordings: the CLI's ``replicate``
(through :func:`run_campaign`) and the job system's simulated executor both call it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .analysis.metrics import MetricSettings, RunMetrics, run_metrics
from .core.calibration import DeviceCalibration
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


def simulate_specs(
    specs: Sequence[RunSpec],
    plant: PlantParams,
    *,
    seed: int | Sequence[int],
    stream_ids: Sequence[int] | None = None,
    hold_s: float | Sequence[float] = HOLD_S,
    predictor: VelocityPredictor | None = None,
    gains: PIDGains | None = None,
    observer: DriftObserver | None = None,
    calibration: DeviceCalibration | None = None,
) -> list[RunRecording]:
    """Twin recordings of ``specs``, in spec order.

    Specs sharing a duration (speed and ``hold_s``, s), a stop rule and a noise ``seed`` run in
    one batch; spec ``i`` draws its noise from stream ``[seed_i, stream_ids[i]]`` (default
    ``i``), so a recording does not depend on which specs share its batch. ``seed`` and
    ``hold_s`` are one value for all specs or one per spec. Compensated specs need a
    ``predictor`` (NN + PID) or an ``observer`` (the ``drift-observer`` variant).
    """
    n = len(specs)
    seeds = [int(x) for x in np.broadcast_to(np.asarray(seed, int), (n,))]
    holds = [float(x) for x in np.broadcast_to(np.asarray(hold_s, float), (n,))]
    streams = list(range(n)) if stream_ids is None else [int(x) for x in stream_ids]
    if len(streams) != n:
        raise ValueError(f"stream_ids has {len(streams)} entries for {n} specs")
    recordings: list[RunRecording | None] = [None] * n
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(specs):
        key = (
            run_duration_s(s.speed_deg_s, plant, holds[i]),
            s.stop_signal,
            s.median_window,
            seeds[i],
        )
        groups.setdefault(key, []).append(i)
    for (duration, signal, window, group_seed), idx in groups.items():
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
            seed=group_seed,
            predictor=predictor,
            gains=gains,
            observer=observer,
            calibration=calibration,
            stream_ids=[streams[i] for i in idx],
        )
        for j, i in enumerate(idx):
            recordings[i] = batch.run(j)
    return [r for r in recordings if r is not None]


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
    """Run every spec on the twin (:func:`simulate_specs`) and score it; keep spec order.

    Run ``i`` of the campaign uses noise stream ``[seed, i]`` whatever its batch. With
    ``observer`` the compensated runs use the ``drift-observer`` variant (no predictor needed).
    """
    recs = simulate_specs(
        specs,
        plant,
        seed=seed,
        hold_s=hold_s,
        predictor=predictor,
        gains=gains,
        observer=observer,
    )
    lever = float(np.asarray(plant.lever_arm_m))
    metrics = [run_metrics(r, settings, lever_arm_m=lever) for r in recs]
    return CampaignResult(specs=list(specs), recordings=recs, metrics=metrics)
