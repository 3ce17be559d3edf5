"""Benchmark (run by hand): the run executor's loop against the fake UR controller at 500 Hz.

    .venv/bin/python benchmarks/bench_executor.py [--duration 600] [--model e-series]

One long run through RunExecutor → URRobot over loopback TCP → the fake controller (twin plant,
its own process) with the FDC2214 reader on the fake bridge's pty, at 0.5 °/s with the contact
moved out of reach so the run lasts ``--duration`` s: it ends with the ``max_duration`` stop,
or earlier with the fail-safe's ``state_timeout`` when the fake's stream pauses for more than
``--state-timeout-cycles`` cycles.
Target (issue 3): 10 minutes at 500 Hz, jitter p99 ≤ 0.5 ms, 0 missed deadlines. Jitter is the
deviation of the state inter-arrival time from the 2 ms cycle (host clock); a missed deadline is
a cycle whose processing overran the cycle or a state that never reached the loop. Figures are
printed and written to benchmarks/results/executor.json.

By default both loops run real-time (``--no-realtime`` to compare): the fake's clock and the
executor's loop with SCHED_FIFO where permitted, a short GIL switch interval, a frozen heap and,
while the benchmark runs, a 0 µs CPU wake-up latency request (``/dev/cpu_dma_latency``, as
cyclictest holds it). Before the run, ``--floor`` s of ``machine_floor.loopback_floor`` measure
what this machine gives a bare two-process 2 ms loopback stream with no work at all: the
executor cannot be steadier than that.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import platform
import time
from pathlib import Path

from app.campaigns import RunSpec
from app.core.params import PlantParams
from app.devices.cell import fake_cell
from app.devices.config import FakeURRobotConfig
from app.devices.executor import ExecutorSettings, RunExecutor
from app.devices.realtime import cpu_latency_qos

try:  # run as a script: benchmarks/ is on sys.path
    from machine_floor import loopback_floor
except ImportError:  # pragma: no cover - imported as benchmarks.bench_executor
    from benchmarks.machine_floor import loopback_floor

log = logging.getLogger("bench_executor")


def bench(
    duration_s: float, model: str, state_timeout_cycles: float = 3.0, realtime: bool = True
) -> dict:
    plant = PlantParams(contact_angle_rad=1e3)  # never reached: the loop runs free
    cfg = FakeURRobotConfig(model=model, twin_params=plant, realtime=realtime)  # type: ignore[arg-type]
    settings = ExecutorSettings(
        max_duration_s=duration_s,
        after_fault_record_s=0.1,
        state_timeout_cycles=state_timeout_cycles,
        realtime=realtime,
    )
    t0 = time.perf_counter()
    with fake_cell(cfg) as (robot, sensor):
        res = RunExecutor(robot, sensor, RunSpec(0.5, 0.0, False, 0), settings=settings).run()
        skipped = robot.skipped_states
    wall = time.perf_counter() - t0
    timing = res.timing()
    return {
        "model": model,
        "duration_s": duration_s,
        "wall_s": round(wall, 2),
        "state_timeout_cycles": state_timeout_cycles,
        "stop_reason": res.stop_reason,
        "run_s": round(float(res.recording.t_s[-1]), 3),
        "skipped_states": int(skipped),
        "sensor_samples": int(res.recording.sensor_raw.size),
        "sensor_gaps": int(res.sensor_stats.get("n_gaps", -1)),
        "realtime": res.realtime,
        **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in timing.items()},
        "targets": {"jitter_p99_ms": 0.5, "deadline_misses": 0},
    }


#: Issue 13 item 4: the executor's jitter p99 may exceed the machine floor's by at most this (ms).
JITTER_OVER_FLOOR_TARGET_MS = 0.1


def against_floor(floor: dict | None, executor: dict) -> dict | None:
    """The executor's figures as differences and ratios to the machine floor measured in the
    same run (issue 13 item 4): jitter p99 − the floor's (target ≤ 0.1 ms), and misses per
    minute beside the floor's stalls > 3 cycles per minute (a stall costs the executor every
    state it holds back, so one floor stall can be several misses: both rates are given, and
    ``misses_without_floor_stalls`` is true only when the executor missed while the floor
    showed no stall at all)."""
    if not floor:
        return None
    run_min = max(float(executor.get("run_s") or 0.0), 1e-9) / 60.0
    floor_min = max(float(floor["duration_s"]), 1e-9) / 60.0
    over = float(executor["jitter_p99_ms"]) - float(floor["jitter_p99_ms"])
    misses = int(executor.get("deadline_misses", 0))
    stalls = int(floor["gaps_over_3_periods"])
    return {
        "jitter_p99_executor_ms": executor["jitter_p99_ms"],
        "jitter_p99_floor_ms": floor["jitter_p99_ms"],
        "jitter_p99_over_floor_ms": round(over, 4),
        "jitter_p99_ratio": round(
            float(executor["jitter_p99_ms"]) / float(floor["jitter_p99_ms"]), 3
        )
        if float(floor["jitter_p99_ms"]) > 0
        else None,
        "jitter_target_met": over <= JITTER_OVER_FLOOR_TARGET_MS,
        "misses_per_min": round(misses / run_min, 3),
        "floor_stalls_over_3_cycles_per_min": round(stalls / floor_min, 3),
        "misses_without_floor_stalls": bool(misses > 0 and stalls == 0),
        "target": f"jitter p99 ≤ floor + {JITTER_OVER_FLOOR_TARGET_MS} ms; no miss the floor "
        "does not also show",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--duration", type=float, default=600.0, help="run length, s")
    ap.add_argument("--model", choices=["cb3", "e-series"], default="e-series")
    ap.add_argument(
        "--state-timeout-cycles",
        type=float,
        default=3.0,
        help="fail-safe: no state for this many cycles stops the run (the issue's 3)",
    )
    ap.add_argument(
        "--realtime", action=argparse.BooleanOptionalAction, default=True,
        help="SCHED_FIFO loops, short GIL switch interval, frozen heap, CPU latency request",
    )  # fmt: skip
    ap.add_argument("--floor", type=float, default=30.0, help="machine floor probe, s (0: off)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results/executor.json")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    cycle_s = 0.002 if args.model == "e-series" else 0.008  # 500 Hz; CB3 125 Hz
    with contextlib.ExitStack() as stack:
        qos = stack.enter_context(cpu_latency_qos()) if args.realtime else False
        floor = loopback_floor(args.floor, cycle_s) if args.floor > 0 else None
        executor = bench(args.duration, args.model, args.state_timeout_cycles, args.realtime)
    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "cpu_latency_request_held": qos,
        "machine_floor": floor,
        "executor": executor,
        "executor_vs_floor": against_floor(floor, executor),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    log.info("%s", json.dumps(result, indent=2))
    log.info("written to %s", args.out)


if __name__ == "__main__":
    main()
