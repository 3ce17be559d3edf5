"""Benchmark (run by hand): CPU time of one fake-UR controller tick (twin step + outputs).

    .venv/bin/python benchmarks/bench_fake_tick.py [--ticks 3000]

With and without the forward kinematics (TCP pose/speed, elbow), which the fake computes only
while a connected client's output recipe asks for them. Printed and written to
benchmarks/results/fake_tick.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from app.core.params import PlantParams
from app.devices.fake_ur.server import FakeURController
from app.devices.fake_ur.twin_plant import plant_factory


def bench(ticks: int) -> dict:
    ctrl = FakeURController(
        model="e-series",
        plant_factory=plant_factory("twin", params=PlantParams(contact_angle_rad=1e3)),
        rtde_port=0,
        script_port=0,
    )
    ctrl.start()
    ctrl.stop()  # the clock thread is gone; the ticks below are stepped by hand
    out = {}
    for need in (True, False):
        ctrl._need_kinematics = need
        t0 = time.perf_counter()
        for _ in range(ticks):
            with ctrl._lock:
                ctrl._step_locked()
                ctrl._build_outputs()
        key = "with_kinematics_us" if need else "without_kinematics_us"
        out[key] = round((time.perf_counter() - t0) / ticks * 1e6, 1)
    return {"ticks": ticks, **out, "budget_us_at_500_hz": 2000.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results/fake_tick.json")
    args = ap.parse_args()
    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "fake_tick": bench(args.ticks),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
