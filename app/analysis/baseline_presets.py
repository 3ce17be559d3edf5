"""The two baseline presets side by side, in numbers: what each says about the paper's test.

``paper-fit`` is calibrated to the paper's summary numbers; ``ur10-identified`` takes friction,
inertia and current gain from a real UR10's joint 1 identified at current level (Petrone,
Ferrentino, Chiacchio, IEEE TII 2025). They cannot both hold: under the identified model the
paper's 1.21 A hold current means ≈ 28 N at r = 0.584 m, and its ≈ 47 N needs ≈ 2.0 A — above
the paper's own 1.75 A stop threshold. :func:`preset_comparison` gives those figures from each
preset's parameters, and the twin's no-drift run at the paper's 4 °/s under each preset.
"""

from __future__ import annotations

import numpy as np

from ..campaigns import RunSpec, run_campaign
from ..core.params import BASELINE_PRESETS, PlantParams
from ..core.physics import friction_torque_nm
from ..core.units import deg_to_rad

#: The paper's numbers the presets are compared on.
PAPER_HOLD_CURRENT_A = 1.21
PAPER_HOLD_FORCE_N = 47.0
PAPER_STOP_THRESHOLD_A = 1.75
FRICTION_SPEEDS_DEG_S = (1.0, 4.0, 7.0)


def preset_figures(name: str) -> dict:
    """Static figures of one preset (no simulation): gain, inertia, friction current at
    1 / 4 / 7 °/s, the force the paper's hold current means and the current its force needs."""
    p = PlantParams.preset(name)
    kt = float(p.torque_constant_nm_per_a)
    r = float(p.lever_arm_m)
    friction_a = {
        f"{v:g}": float(
            friction_torque_nm(
                deg_to_rad(v),
                p.coulomb_friction_nm,
                p.viscous_friction_nm_s_per_rad,
                p.identified_friction_scale,
            )
            / kt
        )
        for v in FRICTION_SPEEDS_DEG_S
    }
    current_for_force = PAPER_HOLD_FORCE_N * r / kt
    return {
        "preset": name,
        "torque_constant_nm_per_a": kt,
        "inertia_kg_m2": float(p.inertia_kg_m2),
        "inertia_over_kt_a_s2_per_rad": float(p.inertia_kg_m2) / kt,
        "lever_arm_m": r,
        "friction_current_a_at_deg_s": friction_a,
        "force_at_paper_hold_current_n": PAPER_HOLD_CURRENT_A * kt / r,
        "current_for_paper_force_a": current_for_force,
        "paper_force_current_below_stop_threshold": bool(
            current_for_force < PAPER_STOP_THRESHOLD_A
        ),
    }


def preset_comparison(*, seed: int = 0, repetitions: int = 3) -> dict:
    """Both presets: :func:`preset_figures` plus the twin's no-drift, uncompensated runs at
    4 °/s (mean steady-state force N, hold current A, force at the stop command N)."""
    out = {}
    for name in BASELINE_PRESETS:
        d = preset_figures(name)
        specs = [RunSpec(4.0, 0.0, False, i) for i in range(repetitions)]
        res = run_campaign(specs, PlantParams.preset(name), seed=seed)
        m = res.metrics
        d["twin_4deg_s_no_drift"] = {
            "steady_state_force_n": float(np.mean([x.steady_state_force_n for x in m])),
            "steady_state_current_a": float(np.mean([x.steady_state_current_a for x in m])),
            "runs": repetitions,
            "seed": seed,
        }
        out[name] = d
    out["paper"] = {
        "hold_current_a": PAPER_HOLD_CURRENT_A,
        "hold_force_n": PAPER_HOLD_FORCE_N,
        "stop_threshold_a": PAPER_STOP_THRESHOLD_A,
    }
    return out
