"""The README's worked example of the mismatch analysis (run by hand).

    .venv/bin/python benchmarks/mismatch_example.py out/mismatch_example
    .venv/bin/driftguard mismatch out/mismatch_example/case \\
        --json out/mismatch_example/analysis.json --html out/mismatch_example/analysis.html

Writes a case of four runs (2, 4, 6 and 4 °/s; 0, 0, 30 and 90 mA/s) simulated with the twin
and a concealed tissue relaxation in a form the fitter does not use (Fung QLV with a box
relaxation spectrum, 0.1–5 s, 25 % relaxing), as driftguard-run/1 bundles. The bundles say only
"twin"; the truth goes to a separate labels.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from app.bundles import write_case
from app.core.effects.tissue_relaxation import TissueRelaxationQLV
from app.core.params import PlantParams
from app.mismatch.simulate import simulate_case

SPEEDS_DEG_S = (2.0, 4.0, 6.0, 4.0)
DRIFTS_MA_S = (0.0, 0.0, 30.0, 90.0)
EFFECT = {"g_total": 0.25, "tau_min_s": 0.1, "tau_max_s": 5.0}


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    bundles = simulate_case(
        PlantParams(), SPEEDS_DEG_S, DRIFTS_MA_S, seed=7, effects=[TissueRelaxationQLV(**EFFECT)]
    )
    print(write_case(bundles, out / "case", overwrite=True))
    labels = {"effects": [{"id": "tissue_relaxation", "form": "qlv_box", **EFFECT}]}
    (out / "labels.json").write_text(json.dumps(labels, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/mismatch_example"))
