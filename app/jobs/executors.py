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

from app.campaigns import RunSpec, simulate_specs
from app.core.calibration import DeviceCalibration
from app.core.conditions import RunConditions
from app.core.control import PIDGains, VelocityPredictor
from app.core.params import PlantParams
from app.core.recording import RunRecording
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


def run_spec(run: Run) -> RunSpec:
    """The domain run of a stored one."""
    c = RunConditions.from_json(run.conditions)
    return RunSpec(
        speed_deg_s=run.speed_deg_s,
        drift_ma_s=run.drift_ma_s,
        compensation=run.compensation,
        repetition=run.repetition,
        stop_signal=c.stop_signal,
        stop_current_a=c.stop_current_a,
        median_window=c.median_window,
    )


@dataclass(frozen=True)
class SimulatedExecutor:
    """The twin: runs sharing a duration and stop rule go in one batch; run ``r`` uses noise
    stream ``[conditions.seed, conditions.stream_id]``, so results do not depend on batching."""

    plant: PlantParams = field(default_factory=PlantParams)
    physical: bool = False

    def execute(self, request: BatchRequest) -> list[RunRecording]:
        runs = list(request.runs)
        if any(run.compensation for run in runs) and request.predictor is None:
            raise ValueError("compensated runs need a velocity model (campaign model_id)")
        conds = [RunConditions.from_json(run.conditions) for run in runs]
        return simulate_specs(
            [run_spec(run) for run in runs],
            self.plant,
            seed=[0 if c.seed is None else c.seed for c in conds],
            stream_ids=[int(run.conditions.get("stream_id", run.id)) for run in runs],
            hold_s=[c.hold_s for c in conds],
            predictor=request.predictor,
            gains=request.gains,
            calibration=request.calibration,
        )


ExecutorRegistry = Mapping[str, Executor]
