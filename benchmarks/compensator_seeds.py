"""The compensators over many seeds, without the slow parts of ``driftguard replicate``.

Per seed it runs exactly what ``replicate`` runs for the compensators (calibration campaign,
final velocity net, evaluation on ``seed + 2``, the comparison on ``seed + 4``) but skips the
5-fold CV and the breach search, and caches the trained nets (``--cache``), so a seed costs one
net fit the first time and a few seconds after that.

    .venv/bin/python benchmarks/compensator_seeds.py --seeds 0-9      # → results/compensators.json
    .venv/bin/python benchmarks/compensator_seeds.py --design  # re-derive DESIGN_FIXED_GAINS

``--design`` runs :func:`app.replication.tune_gains_over_nets` over the design seeds
(:data:`app.replication.GAIN_DESIGN_SEEDS`, noise seed ``seed + 1``) and prints the gain set.
Each seed's row also has the paper's structure with those fixed gains (``nn-pid-fixed``).
"""

from __future__ import annotations

import argparse
import json
import pickle
import time
from pathlib import Path

from app.campaigns import calibration_campaign, evaluation_campaign, run_campaign
from app.compensator import NET_KWARGS, compensator_gains, fit_drift_observer, training_data
from app.core.params import PlantParams
from app.nn.velocity_net import VelocityNet
from app.replication import (
    COMPARISON_REPETITIONS,
    DESIGN_FIXED_GAINS,
    GAIN_DESIGN_SEEDS,
    PAPER_COMPENSATOR,
    compare_compensators,
    flatness,
    summarise_conditions,
    tune_gains_over_nets,
)

RESULTS = Path(__file__).resolve().parent / "results"


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def net_and_calibration(seed: int, plant: PlantParams, cache: Path):
    """The replication's final net for ``seed`` (cached) and its calibration campaign."""
    calib = run_campaign(calibration_campaign(), plant, seed=seed)
    path = cache / f"net_{seed}.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes()), calib
    X, y, _ = training_data(calib)
    mlp = VelocityNet(seed=seed, **NET_KWARGS).fit(X, y).to_numpy()
    cache.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(mlp))
    return mlp, calib


def seed_row(seed: int, plant: PlantParams, cache: Path) -> dict:
    mlp, calib = net_and_calibration(seed, plant, cache)
    gains, _table = compensator_gains(mlp, plant, seed=seed)
    observer = fit_drift_observer(calib)
    paper = run_campaign(evaluation_campaign(), plant, seed=seed + 2, predictor=mlp, gains=gains)
    variant = run_campaign(evaluation_campaign(), plant, seed=seed + 2, observer=observer)
    fixed = run_campaign(
        evaluation_campaign(), plant, seed=seed + 2, predictor=mlp, gains=DESIGN_FIXED_GAINS
    )
    comparison = compare_compensators(plant, mlp, gains, observer, seed=seed + 4)
    fixed_cmp = run_campaign(
        evaluation_campaign(COMPARISON_REPETITIONS),
        plant,
        seed=seed + 4,
        predictor=mlp,
        gains=DESIGN_FIXED_GAINS,
    )
    comparison["nn-pid-fixed"] = flatness(summarise_conditions(fixed_cmp))
    return {
        "seed": seed,
        "gains": {"kp": float(gains.kp), "ki": float(gains.ki)},
        "evaluation": {
            PAPER_COMPENSATOR: flatness(summarise_conditions(paper)),
            "nn-pid-fixed": flatness(summarise_conditions(fixed)),
            observer.NAME: flatness(summarise_conditions(variant)),
        },
        "comparison": comparison,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9", help="e.g. 0-4,7")
    ap.add_argument("--design", action="store_true", help="re-derive DESIGN_FIXED_GAINS")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/driftguard-nets"))
    ap.add_argument("--out", type=Path, default=RESULTS / "compensators.json")
    args = ap.parse_args()
    plant = PlantParams()
    if args.design:
        nets = [(net_and_calibration(s, plant, args.cache)[0], s + 1) for s in GAIN_DESIGN_SEEDS]
        gains, table = tune_gains_over_nets(nets, plant)
        best = min((t for t in table if t["feasible"]), key=lambda t: t["worst_score"])
        print(json.dumps({"kp": gains.kp, "ki": gains.ki, "best": best}, indent=1))
        return
    rows = []
    for s in _seeds(args.seeds):
        t0 = time.perf_counter()
        rows.append(seed_row(s, plant, args.cache))
        r = rows[-1]
        line = [f"seed {s}"]
        for kind in ("evaluation",):
            for name, f in r[kind].items():
                line.append(f"{name} {100 * f['spread']:.1f} % / {f['no_drift_ratio']:.3f}")
        for name in (PAPER_COMPENSATOR, "nn-pid-fixed", "drift-observer"):
            f = r["comparison"][name]
            line.append(f"cmp {name} {100 * f['spread']:.1f} % / {f['no_drift_ratio']:.3f}")
        print(" | ".join(line), f"({time.perf_counter() - t0:.0f} s)", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows}, indent=1))
    print(args.out)


if __name__ == "__main__":
    main()
