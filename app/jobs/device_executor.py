"""The worker's executor for real (and fake) robot cells: each run through
:class:`~app.devices.executor.RunExecutor` against the campaign's robot and sensor devices.

The runner hands a physical backend one run at a time under the cell's lock. For each run this
executor builds the devices from their stored configs (:mod:`app.devices.stored_config`),
connects, executes in real time and disconnects — whatever happens, the devices are closed
(the driver stops the arm first). An operator STOP (``/runs/{id}/cancel`` or the campaign's
cancel, seen through ``should_stop``) is polled by a helper thread every robot cycle, but not
more often than every ``MIN_STOP_POLL_S`` (one check is a database read of ≈ 0.4 ms that holds
the GIL; at 500 Hz every cycle would load the real-time loop), and reaches the loop as an Event:
it takes effect at the first cycle after it is seen — within 8 ms + one cycle on a CB3, 4 ms +
one cycle on an e-Series, after the STOP is stored.

The result is an :class:`ExecutedRun`: the recording plus what the executor knows and the
recording does not — the stop reason (``current_threshold`` or a fail-safe), its message, the
deadline misses and the timing figures. The runner stores a fail-safe-stopped run with all its
data and its reason, without a verdict.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from app.core.conditions import RunConditions
from app.devices.base import ForceSensor, Robot, make_robot, make_sensor
from app.devices.cell import fake_cell
from app.devices.config import FakeURRobotConfig
from app.devices.executor import ExecutorResult, ExecutorSettings, RunExecutor
from app.devices.stored_config import RobotDevice, check_pairing, robot_device, sensor_config
from app.jobs.executors import BatchRequest, ExecutedRun, run_spec
from app.storage.records import Device, Run

log = logging.getLogger(__name__)


def executed_run(res: ExecutorResult) -> ExecutedRun:
    """The job system's account of an executor result."""
    timing: dict[str, Any] = dict(res.timing())
    timing["sensor_clock_offset_s"] = res.sensor_clock_offset_s
    timing["commands_clamped"] = res.n_clamped
    if res.realtime is not None:
        timing["realtime"] = res.realtime
    return ExecutedRun(
        res.recording,
        res.stop_reason,
        res.stop_time_s,
        res.message,
        int(res.deadline_misses),
        timing,
    )


MIN_STOP_POLL_S = 0.004
"""Shortest operator-stop poll period, s."""

CellOpener = Callable[[RobotDevice, Device | None], contextlib.AbstractContextManager]


@contextlib.contextmanager
def open_device_cell(
    robot: RobotDevice, sensor: Device | None
) -> Iterator[tuple[Robot, ForceSensor]]:
    """Connect the robot and open the sensor of a stored cell; close both afterwards.

    A ``fake-ur`` robot brings its own fake FDC2214 bridge (a sensor device, if the campaign
    names one, must stand for it: ``fake-bridge`` or the twin's ``sim``); a ``ur`` robot needs
    an ``fdc2214`` sensor device (:func:`~app.devices.stored_config.check_pairing`); any other
    driven robot opens with its sensor device, both through the driver registry.
    """
    check_pairing(robot.backend, None if sensor is None else sensor.backend)
    if isinstance(robot.config, FakeURRobotConfig):
        with fake_cell(robot.config) as cell:
            yield cell
        return
    assert sensor is not None  # check_pairing: a 'ur' robot has a hardware sensor
    scfg = sensor_config(sensor.backend, sensor.config)
    with make_robot(robot.config) as r, make_sensor(scfg) as s:
        yield r, s


@contextlib.contextmanager
def _stop_poller(
    should_stop: Callable[[int], bool], run_id: int, period_s: float
) -> Iterator[threading.Event]:
    """An Event set once ``should_stop(run_id)`` is true, polled every ``period_s`` s."""
    stop = threading.Event()
    done = threading.Event()

    def poll() -> None:
        while not done.wait(period_s):
            try:
                if should_stop(run_id):
                    stop.set()
                    return
            except Exception:  # a failing check is a reason to stop, not to go on blind
                log.exception("run %d: operator-stop check failed; stopping", run_id)
                stop.set()
                return

    thread = threading.Thread(target=poll, name=f"stop-poll-{run_id}", daemon=True)
    thread.start()
    try:
        yield stop
    finally:
        done.set()
        thread.join(1.0)


@dataclass
class DeviceExecutor:
    """Physical backend of the job system (``"ur"``, ``"fake-ur"``): one run at a time."""

    physical: bool = True
    open_cell: CellOpener = open_device_cell
    stop_poll_s: float | None = None
    """Operator-stop poll period, s (None: one robot cycle, at least ``MIN_STOP_POLL_S``)."""

    def execute(self, request: BatchRequest) -> list[ExecutedRun]:
        if request.robot_device is None:
            raise ValueError("a physical run needs the campaign's robot device")
        robot_dev = robot_device(request.robot_device.backend, request.robot_device.config)
        return [self._one(request, robot_dev, run) for run in request.runs]

    def _one(self, request: BatchRequest, robot_dev: RobotDevice, run: Run) -> ExecutedRun:
        settings = ExecutorSettings(
            hold_s=RunConditions.from_json(run.conditions).hold_s,
            calibration=request.calibration,
            **robot_dev.executor,
        )
        with self.open_cell(robot_dev, request.sensor_device) as (robot, sensor):
            period = self.stop_poll_s or max(robot.cycle_s, MIN_STOP_POLL_S)
            with _stop_poller(request.should_stop, run.id, period) as stop:
                executor = RunExecutor(
                    robot,
                    sensor,
                    run_spec(run),
                    predictor=request.predictor if run.compensation else None,
                    gains=request.gains,
                    stop_event=stop,
                    settings=settings,
                )
                result = executor.run()
        log.info("run %d on %s: stop %s, %d deadline misses", run.id, robot_dev.backend,
                 result.stop_reason, result.deadline_misses)  # fmt: skip
        return executed_run(result)
