"""Is D* conservative on campaigns it was not tuned on? (issue #10, item 3; run by hand)

For each held-out noise seed: a no-compensation campaign of the baseline twin (4 °/s × 0 / 30 /
60 / 90 mA/s × 3 runs, the paper's design), D* from it (:func:`headline_drift`, 2000 runs), and
the *true* exceedance at D*: the fraction of 2000 fresh runs of the plant the campaign came
from (noise it never saw) above the 160 N limit. D* promises P ≤ 1 % at 95 % confidence over
the calibration, so on ≥ 95 % of campaigns the true exceedance at D* should be ≤ 1 %.

    python benchmarks/headline_drift.py --seeds 100-111 --out benchmarks/results/headline_drift.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from app.analysis.drift_probability import ObservedRun, headline_drift
from app.campaigns import RunSpec, run_campaign
from app.core.params import PlantParams
from app.core.twin import Conditions, simulate

LIMIT_N = 160.0


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = (int(v) for v in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(v) for v in text.split(",")]


def true_exceedance(drift_ma_s: float, n: int = 2000, seed: int = 987_654) -> float:
    cond = Conditions.paper_units(4.0, np.full(n, drift_ma_s), duration_s=12.0)
    res = simulate(PlantParams(), cond, seed=seed, record=False)
    return float(np.mean(res.final_force_true_n > LIMIT_N))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="100-111")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/headline_drift.json"))
    args = ap.parse_args()
    rows = []
    for seed in _seeds(args.seeds):
        specs = [RunSpec(4.0, d, False, r) for d in (0.0, 30.0, 60.0, 90.0) for r in range(3)]
        res = run_campaign(specs, PlantParams(), seed=seed)
        runs = [
            ObservedRun(
                s.speed_deg_s,
                s.drift_ma_s,
                m.steady_state_force_n,
                m.stop_time_s,
                float(rec.t_s[-1]),
            )
            for s, m, rec in zip(res.specs, res.metrics, res.recordings, strict=True)
        ]
        t0 = time.process_time()
        h = headline_drift(
            runs, plant=PlantParams(), limit_n=LIMIT_N, compensation=False, seed=seed
        )
        cpu = time.process_time() - t0
        d = h["d_star_ma_s"]
        row = {
            "seed": seed,
            "d_star_ma_s": d,
            "true_exceedance_at_d_star": true_exceedance(d),
            "torque_constant_fit": h["calibration"]["parameters"]["torque_constant_nm_per_a"],
            "torque_constant_u": h["calibration"]["standard_uncertainty"][
                "torque_constant_nm_per_a"
            ],
            "cpu_s": cpu,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    # the true 1 % point of the plant (bisection on fresh noise)
    lo, hi = 0.0, 1000.0
    while hi - lo > 2.0:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if true_exceedance(mid) <= 0.01 else (lo, mid)
    held = [r for r in rows if r["true_exceedance_at_d_star"] <= 0.01]
    out = {
        "seeds": [r["seed"] for r in rows],
        "rows": rows,
        "true_d_1pct_ma_s": lo,
        "conservative_share": len(held) / len(rows),
        "target": ">= 0.95 of campaigns with a true exceedance <= 1 % at D*",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"true 1 % point {lo:.0f} mA/s; D* conservative on {len(held)}/{len(rows)} campaigns")


if __name__ == "__main__":
    main()
