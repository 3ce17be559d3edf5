"""Run executors: one per device backend, looked up in a registry (no if/elif factory).

An executor turns a batch of queued runs into :class:`RunRecording` objects. The runner
(:mod:`app.jobs.runner`) owns statuses, storage, locks and errors; an executor only executes.
Physical backends (the devices issue) register an executor with ``physical = True``; the runner
then gives it one run at a time under the robot cell's lock and a ``should_stop`` callback.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from app.campaigns import run_duration_s
from app.core.calibration import DeviceCalibration
from app.core.conditions import RunConditions
from app.core.control import PIDGains, VelocityPredictor
from app.core.params import PlantParams
from app.core.recording import RunRecording
from app.core.twin import Conditions, simulate
from app.storage.records import Device, Run

CONTROLLER_STOP = "current_threshold"
"""A real-time executor's stop reason for the controller's own (current-threshold) stop."""


class RunInterrupted(Exception):
    """Raised by an executor when a run was cut short (e-stop, lost connection, shutdown):
    the runner marks the run ``interrupted`` rather than ``failed``."""


@dataclass(frozen=True)
class BatchRequest:
    """What an executor gets: the runs (same campaign) and what they need."""

    runs: Sequence[Run]
    calibration: DeviceCalibration
    predictor: VelocityPredictor | None
    gains: PIDGains
    should_stop: Callable[[int], bool]
    robot_device: Device | None = None
    sensor_device: Device | None = None


@dataclass(frozen=True)
class ExecutedRun:
    """A run executed in real time on a cell: the recording and the executor's account of it
    (``stop_reason``: ``current_threshold`` or a fail-safe's name, None without a stop;
    ``stop_time_s``: its first stop command, s from run start; ``message``;
    ``deadline_misses``; ``timing``: jitter/processing figures, ms)."""

    recording: RunRecording
    stop_reason: str | None
    stop_time_s: float | None = None
    message: str = ""
    deadline_misses: int = 0
    timing: dict[str, Any] = field(default_factory=dict)

    @property
    def safety_stop(self) -> bool:
        """Whether a fail-safe (not the controller's threshold) ended the run."""
        return self.stop_reason not in (None, CONTROLLER_STOP)


class Executor(Protocol):
    """One backend. ``physical``: runs move a real robot (serialised per cell, never retried)."""

    physical: bool

    def execute(self, request: BatchRequest) -> Sequence[RunRecording | ExecutedRun]:
        """Execute every run of ``request`` (same order) or raise."""
        ...


@dataclass(frozen=True)
class SimulatedExecutor:
    """The twin: runs sharing a duration and stop rule go in one batch; run ``r`` uses noise
    stream ``[conditions.seed, conditions.stream_id]``, so results do not depend on batching."""

    plant: PlantParams = field(default_factory=PlantParams)
    physical: bool = False

    def execute(self, request: BatchRequest) -> list[RunRecording]:
        runs = list(request.runs)
        out: list[RunRecording | None] = [None] * len(runs)
        groups: dict[tuple[float, str, int, int], list[int]] = {}
        conds = [RunConditions.from_json(run.conditions) for run in runs]
        for i, (run, c) in enumerate(zip(runs, conds, strict=True)):
            key = (
                run_duration_s(run.speed_deg_s, self.plant, c.hold_s),
                c.stop_signal,
                c.median_window,
                0 if c.seed is None else c.seed,
            )
            groups.setdefault(key, []).append(i)
        for (duration, signal, window, seed), idx in groups.items():
            comp = [runs[i].compensation for i in idx]
            if any(comp) and request.predictor is None:
                raise ValueError("compensated runs need a velocity model (campaign model_id)")
            cond = Conditions.paper_units(
                [runs[i].speed_deg_s for i in idx],
                [runs[i].drift_ma_s for i in idx],
                compensation=comp,
                stop_signal=signal,
                median_window=window,
                stop_threshold_a=np.array([conds[i].stop_current_a for i in idx]),
                duration_s=duration,
            )
            batch = simulate(
                self.plant,
                cond,
                seed=seed,
                predictor=request.predictor if any(comp) else None,
                gains=request.gains,
                calibration=request.calibration,
                stream_ids=[int(runs[i].conditions.get("stream_id", runs[i].id)) for i in idx],
            )
            for j, i in enumerate(idx):
                out[i] = batch.run(j)
        return [r for r in out if r is not None]


ExecutorRegistry = Mapping[str, Executor]
