"""Device faults through the fakes' switches, repeated: ``python benchmarks/device_faults.py
[--repeats 10]`` → ``benchmarks/results/device_faults.json``.

Each fault runs ``--repeats`` times: a 4 °/s run of the real :class:`RunExecutor` against the
fake UR controller (its own process, RTDE over loopback TCP) and the FDC2214 reader on a fake
bridge (a pty); once joint 1 is at speed the fault is switched on, and the fake's own clock
says when the joint came to rest. Per fault: how often the stop reason was the expected one,
the cycles from fault to rest against the stated budget (detection + braking at 4 rad/s² +
2 cycles of alignment, as ``tests/test_executor_failsafe.py``), and whether the run kept its
data: a valid ``driftguard-run/1`` bundle with the stop reason in run.json, strictly
increasing robot stamps, ≥ 10 robot states and ≥ 20 sensor samples.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from app.devices.base import make_robot, make_sensor  # noqa: E402
from app.devices.config import FakeURRobotConfig, FDC2214SerialConfig  # noqa: E402
from app.devices.fdc2214 import FakeBridge  # noqa: E402
from tests.test_executor_failsafe import (  # noqa: E402
    BRAKE_CYCLES,
    CYCLE_S,
    SETTINGS,
    SLACK_CYCLES,
    TOLERANT,
    FaultInjector,
    _cell,
    _run,
)

STALL_S = 0.1
#: fault → (stop reason expected, detection budget in cycles)
ROBOT_FAULTS = {
    "connection drop": ("fault drop", "connection_lost", 1),
    "stalled stream": ("fault stop_sending", "state_timeout", 3),
    "protective stop": ("fault protective_stop", "protective_stop", 1),
    "corrupted package": ("fault corrupt size", "connection_lost", 1),
    "clock jump +1 s": ("fault clock_jump 1.0", "clock_jump", 1),
    "clock jump −0.5 s": ("fault clock_jump -0.5", "clock_jump", 1),
}
SENSOR_FAULTS = {
    "sensor stalled": ("stall", "sensor_stalled", math.ceil(STALL_S / CYCLE_S) + 1),
    "sensor unplugged": ("unplug", "sensor_stalled", math.ceil(STALL_S / CYCLE_S) + 1),
}


def _kept(res) -> bool:
    try:
        bundle = res.to_bundle()
    except Exception:  # a bundle that does not validate is data lost
        return False
    return bool(
        res.timestamp_s.size > 10
        and res.recording.sensor_raw.size > 20
        and np.all(np.diff(res.timestamp_s) > 0)
        and bundle.meta.extra.get("stop_reason") == res.stop_reason
    )


def _robot_fault(line: str, reason: str):
    with _cell() as (robot, sensor):
        injector = FaultInjector(robot, lambda: robot.fake.control(line))
        injector.start()
        res = _run(robot, sensor, settings=SETTINGS if reason == "state_timeout" else TOLERANT)
        return res, injector.cycles_to_rest()


def _sensor_fault(kind: str):
    with contextlib.ExitStack() as stack:
        bridge = stack.enter_context(FakeBridge())
        robot = stack.enter_context(make_robot(FakeURRobotConfig(fake_bridge=False)))
        sensor = stack.enter_context(
            make_sensor(FDC2214SerialConfig(bridge.port_path, stall_timeout_s=STALL_S))
        )
        if kind == "stall":
            inject = lambda: bridge.set_stalled(True)  # noqa: E731
        else:
            inject = lambda: bridge.unplug(down_s=1.0)  # noqa: E731
        injector = FaultInjector(robot, inject)
        injector.start()
        res = _run(robot, sensor)
        return res, injector.cycles_to_rest()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "device_faults.json"
    )
    args = ap.parse_args()
    t_start = time.monotonic()
    rows = {}
    cases = [(n, "robot", *v) for n, v in ROBOT_FAULTS.items()]
    cases += [(n, "sensor", *v) for n, v in SENSOR_FAULTS.items()]
    for name, side, what, reason, detect in cases:
        budget = detect + BRAKE_CYCLES + SLACK_CYCLES
        reasons, cycles, kept = [], [], 0
        for _ in range(args.repeats):
            res, c = _robot_fault(what, reason) if side == "robot" else _sensor_fault(what)
            reasons.append(res.stop_reason)
            cycles.append(c)
            kept += _kept(res)
        rows[name] = {
            "switch": what,
            "expected_stop_reason": reason,
            "runs": args.repeats,
            "right_reason": sum(r == reason for r in reasons),
            "reasons": sorted(set(map(str, reasons))),
            "cycles_to_rest_max": round(max(cycles), 2),
            "cycles_to_rest_median": round(float(np.median(cycles)), 2),
            "budget_cycles": budget,
            "within_budget": sum(c <= budget for c in cycles),
            "data_kept": kept,
        }
        print(name, json.dumps(rows[name]), flush=True)
    out = {
        "command": f"python benchmarks/device_faults.py --repeats {args.repeats}",
        "machine": f"{platform.processor() or platform.machine()}, CB3 fake ({CYCLE_S * 1e3:g} ms)",
        "seconds": time.monotonic() - t_start,
        "faults": rows,
    }
    args.out.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
