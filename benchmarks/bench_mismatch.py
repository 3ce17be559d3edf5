"""Benchmark (run by hand): the concealed-effect mismatch benchmark.

    .venv/bin/python benchmarks/bench_mismatch.py [--cases 200] [--seed 0] [--out DIR]
        [--simulators twin,ivp] [--no-sindy]

Same as ``driftguard bench mismatch --cases N --seed S --out DIR``; copies ``scores.json`` and
``confusion.png`` to ``benchmarks/results/mismatch_scores.json`` / ``mismatch_confusion.png``.
Targets (issue #9, on a fresh seed, both simulators): single ≥ 95 %, pairs ≥ 80 %, null FDR
≤ 5 %, RMS after ≤ 1.3 × noise in ≥ 95 % of explained cases, ≤ 10 s per case; ``scores.json``
gives each simulator's half (``by_simulator``) and the PySINDy row (``pysindy``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
from pathlib import Path

from app.mismatch.bench import run_benchmark

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("out/bench_mismatch"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--simulators", default="twin,ivp")
    ap.add_argument("--no-sindy", action="store_true")
    args = ap.parse_args()
    scores = run_benchmark(
        args.cases,
        args.seed,
        args.out,
        workers=args.workers,
        simulators=tuple(args.simulators.split(",")),
        sindy=not args.no_sindy,
    )
    scores["machine"] = {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "mismatch_scores.json").write_text(json.dumps(scores, indent=1))
    shutil.copy(args.out / "confusion.png", RESULTS / "mismatch_confusion.png")
    for k in (
        "single_accuracy",
        "pair_both_found",
        "null_false_discovery",
        "median_param_rel_error",
        "rms_after_over_noise_p90",
        "rms_after_within_1_3_fraction",
        "seconds_per_case",
    ):
        print(f"{k}: {scores[k]}")


if __name__ == "__main__":
    main()
