"""Real-time helpers: pacing, scheduling requests that degrade gracefully, restoring state."""

from __future__ import annotations

import gc
import os
import sys
import time

import numpy as np
import pytest

from app.devices import realtime as rt
from app.devices.realtime import CycleClock, enter_realtime, quiet_gc, realtime_loop

pytestmark = pytest.mark.timeout(30)


def test_cycle_clock_paces_to_absolute_deadlines() -> None:
    clock = CycleClock(0.005, spin_s=0.001)
    start = clock.next_s - 0.005
    periods = 0
    for _ in range(20):
        due = clock.wait()
        assert due >= 1
        periods += due
    # absolute deadlines: never early, and the schedule does not drift with the wake-up delays
    assert time.monotonic() >= start + 0.005 * periods
    assert clock.next_s == pytest.approx(start + 0.005 * (periods + 1), abs=1e-9)


def test_cycle_clock_reports_the_periods_a_stall_made_due_and_resynchronises() -> None:
    clock = CycleClock(0.002)
    time.sleep(0.0105)  # ≥ 5 periods late (more if the host stalls us)
    assert clock.wait() >= 5
    clock2 = CycleClock(0.002)
    slept_from = time.monotonic()
    time.sleep(0.05)  # ≥ 25 periods late, more than max_due
    assert clock2.wait(max_due=3) == 3
    # resynchronised: the next deadline is one period after the late wake-up, not 3 periods
    # after the missed one
    assert clock2.next_s > slept_from + 0.05
    assert clock2.next_s <= time.monotonic() + 0.002


@pytest.mark.parametrize(("period", "spin"), [(0.0, 0.0), (-1.0, 0.0), (0.002, 0.002)])
def test_cycle_clock_rejects_bad_settings(period: float, spin: float) -> None:
    with pytest.raises(ValueError, match=r"period|spin"):
        CycleClock(period, spin)


def test_enter_realtime_reports_a_refusal_instead_of_failing(monkeypatch) -> None:
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    status = enter_realtime(50)
    assert status.fifo is False
    assert "SCHED_FIFO refused" in status.message
    assert "Operation not permitted" in status.message


def test_enter_realtime_rejects_a_priority_out_of_range() -> None:
    with pytest.raises(ValueError, match=r"1\.\.99"):
        enter_realtime(0)


def test_quiet_gc_freezes_the_existing_heap_for_the_block() -> None:
    assert gc.get_freeze_count() == 0
    keep = [object() for _ in range(100)]
    with quiet_gc():
        assert gc.get_freeze_count() >= len(keep)
    assert gc.get_freeze_count() == 0


def test_realtime_loop_restores_switch_interval_and_scheduling() -> None:
    before_switch = sys.getswitchinterval()
    before_policy = os.sched_getscheduler(0)
    with realtime_loop(True) as status:
        assert status is not None
        assert sys.getswitchinterval() <= rt.REALTIME_SWITCH_INTERVAL_S
        if status.fifo:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert gc.get_freeze_count() > 0
    assert sys.getswitchinterval() == pytest.approx(before_switch)
    assert os.sched_getscheduler(0) == before_policy
    assert gc.get_freeze_count() == 0
    with realtime_loop(False) as none:
        assert none is None
        assert sys.getswitchinterval() == pytest.approx(before_switch)


def test_realtime_loop_restores_after_an_exception() -> None:
    before_switch = sys.getswitchinterval()
    with pytest.raises(RuntimeError, match="boom"), realtime_loop(True):
        raise RuntimeError("boom")
    assert sys.getswitchinterval() == pytest.approx(before_switch)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    assert gc.get_freeze_count() == 0


def test_cpu_latency_qos_yields_whether_it_holds_the_request() -> None:
    with rt.cpu_latency_qos() as held:
        assert held is os.access("/dev/cpu_dma_latency", os.W_OK)


def test_executor_realtime_mode_runs_the_same_loop() -> None:
    """Real-time scheduling changes when the loop runs, not what it computes."""
    from app.campaigns import RunSpec
    from app.core.params import PlantParams
    from app.devices.base import make_robot, make_sensor
    from app.devices.config import SimRobotConfig, SimSensorConfig
    from app.devices.executor import ExecutorSettings, RunExecutor

    quiet = PlantParams(current_noise_a=0.0, sensor_noise_counts=0.0)
    q0 = float(quiet.contact_angle_rad) - float(np.deg2rad(4.0))
    results = []
    for realtime in (False, True):
        robot = make_robot(SimRobotConfig(cycle_s=0.01, plant=quiet, q0_joint1_rad=q0))
        with robot, make_sensor(SimSensorConfig(robot)) as sensor:
            settings = ExecutorSettings(hold_s=0.5, settle_cycles=0, realtime=realtime)
            spec = RunSpec(4.0, 30.0, False, 0)
            results.append(RunExecutor(robot, sensor, spec, settings=settings).run())
    plain, fast = results
    assert plain.realtime is None
    assert fast.realtime is not None and set(fast.realtime) >= {"fifo", "priority"}
    assert fast.stop_reason == plain.stop_reason == "current_threshold"
    np.testing.assert_array_equal(fast.recording.current_filt_a, plain.recording.current_filt_a)
    np.testing.assert_array_equal(fast.recording.q_rad, plain.recording.q_rad)
