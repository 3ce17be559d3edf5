"""The candidate library's contract: an effect is one file under ``app/core/effects/``.

Every registered effect is checked against the contract, and a toy effect dropped into a copy
of the package as one new file is picked up by the replay, the fitter, the report text and the
benchmark without any other edit, and replays what the twin simulates with it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import app
from app.core.effects import (
    CONTACT_ORDER,
    LIBRARY,
    REPLAY_STAGES,
    CandidateInfo,
    LibraryEffect,
    ParameterRange,
    ParamSpec,
    SampleContext,
    check_library_effect,
)
from app.mismatch.analyse import explanation


@pytest.mark.parametrize("eid", list(LIBRARY))
def test_every_library_effect_meets_the_contract(eid):
    cls = LIBRARY[eid]
    check_library_effect(cls)  # raises on a missing hook
    assert cls.replay_stage in REPLAY_STAGES
    assert [s.name for s in cls.fit_params] == list(cls.example)
    for spec in (*cls.fit_params, *cls.fit_extension):
        assert spec.low < spec.high and spec.low <= spec.init <= spec.high, spec
        assert spec.unit, spec
    # the fitter's bounds hold the physical range of each parameter the library describes
    ranges = {r.name: r for r in cls.info.parameters}
    for spec in cls.fit_params:
        if spec.name in ranges:
            assert spec.low <= ranges[spec.name].low and ranges[spec.name].high <= spec.high
    for form in cls.alternatives:
        assert form.effect_id == eid
    # the benchmark draws both forms, each with a finite magnitude
    ctx = SampleContext(1.0, 10.6, 200.0, 0.584, (0.035, 0.07, 0.105, 0.07))
    rng = np.random.default_rng(5)
    for alt in (False, True):
        e = cls.sample(rng, ctx, alt)
        assert e.effect_id == eid
        assert np.isfinite(e.magnitude())
        if alt:
            assert isinstance(e, cls.alternatives)
        else:
            assert type(e) is cls
    # report text with the example's values
    p = {k: float(np.mean(v)) for k, v in cls.example.items()}
    u = {k: 0.1 * abs(v) for k, v in p.items()}
    text = explanation(eid, p, u)
    assert text.startswith(cls.info.title[0].upper()) and "±" in text


def test_the_contact_order_puts_the_elastic_law_first():
    assert LIBRARY[CONTACT_ORDER[0]].replay_stage == "elastic"
    assert all(LIBRARY[k].replay_stage == "contact" for k in CONTACT_ORDER[1:])
    assert CONTACT_ORDER[-1] == "tissue_relaxation"  # relaxation acts on the whole force


def test_an_effect_missing_a_hook_is_refused_naming_what_is_missing():
    class Half(LibraryEffect):
        effect_id: ClassVar[str] = "half"
        library_rank: ClassVar[int] = 99
        info: ClassVar[CandidateInfo] = CandidateInfo(
            "half", "t", "d", "f", ("a",), (ParameterRange("k", "1", 0, 1, "k"),), (), "m", "1"
        )
        fit_params: ClassVar = (ParamSpec("k", "1", 0.0, 1.0, 0.5),)
        replay_stage: ClassVar[str] = "torque"

    with pytest.raises(TypeError) as err:
        check_library_effect(Half)
    msg = str(err.value)
    for missing in ("replay_torque", "alternative forms", "describe", "sample", "magnitude"):
        assert missing in msg


TOY_EFFECT = '''
"""``contact_preload``: a toy library effect (a constant extra force in contact)."""

from typing import ClassVar

import numpy as np

from .base import (
    CandidateInfo, Effect, LibraryEffect, ParameterRange, ParamSpec, register_library_effect,
)


class ContactPreloadRamp(Effect):
    effect_id: ClassVar[str] = "contact_preload"

    def __init__(self, force_n):
        self.force_n = float(force_n)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        w = np.minimum(np.asarray(x_m) / 1e-3, 1.0)
        return np.where(x_m > 0, force_n + self.force_n * w, 0.0)

    def magnitude(self):
        return self.force_n


@register_library_effect
class ContactPreload(LibraryEffect):
    effect_id: ClassVar[str] = "contact_preload"
    library_rank: ClassVar[int] = 10
    info: ClassVar = CandidateInfo(
        "contact_preload", "a constant extra force in contact", "A toy.", "F + c for x > 0",
        ("ramped over 1 mm",), (ParameterRange("force_n", "N", 0.0, 5.0, "preload"),),
        (("sensor", "P3"),), "preload force", "N",
    )
    alternatives: ClassVar = (ContactPreloadRamp,)
    fit_params: ClassVar = (ParamSpec("force_n", "N", 0.0, 20.0, 1.0),)
    replay_stage: ClassVar[str] = "contact"
    contact_rank: ClassVar[int] = 4
    example: ClassVar = {"force_n": 2.0}

    def __init__(self, force_n=2.0):
        self.force_n = float(force_n)

    def contact_force_n(self, force_n, x_m, xd_m_s, dt_s):
        return np.where(x_m > 0, force_n + self.force_n, 0.0)

    def magnitude(self):
        return self.force_n

    @staticmethod
    def replay_contact(force_n, x_m, p, dt_s):
        return np.where(x_m > 0, force_n + p["force_n"], 0.0)

    @classmethod
    def describe(cls, p, u):
        return f"A preload of {p['force_n']:.2f} ± {u['force_n']:.2f} N in contact."

    @classmethod
    def sample(cls, rng, ctx, alternative):
        f = rng.uniform(1.0, 3.0)
        return ContactPreloadRamp(f) if alternative else cls(f)
'''

PROBE = """
import json
import numpy as np
from app.core.effects import CANDIDATE_IDS, CONTACT_ORDER, LIBRARY
from app.core.params import PlantParams
from app.mismatch.analyse import explanation
from app.mismatch.bench import draw_effect
from app.mismatch.fit import EFFECT_SPECS
from app.mismatch.replay import REPLAYED_EFFECTS, EffectTerm, replay, run_data_from_bundle
from app.mismatch.simulate import simulate_case

plant = PlantParams(current_noise_a=0.0, sensor_noise_counts=0.0)
eff = LIBRARY["contact_preload"](1.5)
runs = [run_data_from_bundle(b) for b in simulate_case(plant, [4.0], [0.0], seed=1, effects=[eff])]
base = {
    "inertia_kg_m2": float(plant.inertia_kg_m2),
    "coulomb_friction_nm": float(plant.coulomb_friction_nm),
    "viscous_friction_nm_s_per_rad": float(plant.viscous_friction_nm_s_per_rad),
    "torque_constant_nm_per_a": float(plant.torque_constant_nm_per_a),
    "contact_angle_rad": float(plant.contact_angle_rad),
    "stiffness_a_n": float(plant.stiffness_a_n),
    "stiffness_b_per_m": float(plant.stiffness_b_per_m),
    "sensor_gain_counts_per_n": float(plant.sensor_gain_counts_per_n),
    "stop_decel_rad_s2": float(plant.stop_decel_rad_s2),
    "current_offset_a": 0.0,
}
with_it = replay(runs, base, [EffectTerm("contact_preload", {"force_n": 1.5})])[0]
without = replay(runs, base, [])[0]
rng = np.random.default_rng(0)
print(json.dumps({
    "ids": list(CANDIDATE_IDS),
    "contact_order": list(CONTACT_ORDER),
    "replayed": "contact_preload" in REPLAYED_EFFECTS,
    "specs": [s.name for s in EFFECT_SPECS["contact_preload"]],
    "text": explanation("contact_preload", {"force_n": 1.5}, {"force_n": 0.1}),
    "drawn": type(draw_effect("contact_preload", rng, plant, [0.07], True)).__name__,
    "current_err": float(np.max(np.abs(runs[0].current_a - with_it["current"]))),
    "current_change": float(np.max(np.abs(with_it["current"] - without["current"]))),
}))
"""


def test_a_new_effect_is_one_new_file(tmp_path):
    """Copy the package, add ``app/core/effects/contact_preload.py`` and nothing else: the
    library, the replay, the fitter's specs, the report text and the benchmark know it, and the
    replay reproduces the twin with it."""
    root = Path(app.__file__).parent
    shutil.copytree(root, tmp_path / "app", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "app" / "core" / "effects" / "contact_preload.py").write_text(TOY_EFFECT)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["ids"][-1] == "contact_preload" and len(got["ids"]) == len(LIBRARY) + 1
    assert got["contact_order"][-1] == "contact_preload"
    assert got["replayed"] and got["specs"] == ["force_n"]
    assert got["text"].startswith("A constant extra force in contact. A preload of 1.50")
    assert got["drawn"] == "ContactPreloadRamp"
    assert got["current_err"] < 1e-9  # the replay is the twin, sample for sample
    assert got["current_change"] > 1e-3  # and the effect is really in it (≈ r·1.5 N / k_t)


#: Effects the conformance loop shows the analysis does not recover yet, as measured (strict:
#: the day one passes, this test fails until its entry is removed).
KNOWN_RECOVERY_GAPS = {
    "cogging_ripple": "amplitude 33 % low after the 50-evaluation refit (13 % after 150): the "
    "refit stops before it converges",
    "stream_latency": "a 36 ms delay ends at 5 ms with the clock offset at its 12 ms bound, "
    "the elastic law bent (a 5.0 N, b 285 /m) and the current at 4.4x its noise",
    "stop_latency": "per-run delays of 20-100 ms end with the elastic law bent (a 25 N, "
    "b 164 /m), the clock offset at its -12 ms bound and the current at 2.1x its noise",
    "foam_toe": "the example toe (f 0.6, x_t 1.5 mm) is absorbed by the fitted elastic law: "
    "the verdict is none",
}


@pytest.mark.parametrize(
    "eid",
    [
        pytest.param(e, marks=pytest.mark.xfail(reason=KNOWN_RECOVERY_GAPS[e], strict=True))
        if e in KNOWN_RECOVERY_GAPS
        else e
        for e in LIBRARY
    ],
)
def test_the_analysis_recovers_each_library_effect_from_a_noisy_case(eid):
    """Fit recovery, the other half of the conformance loop: every registered effect, drawn in
    its fitter form at its ``example`` parameters into a noisy four-run case of the twin, is
    named by the analysis (offered only that candidate, so the test is of the effect's own
    starts, bounds and replay, not of the selection among candidates) and its parameters come
    back within 25 % (per run where the fit has one value per run), and every channel ends within
    1.3× its noise. A new effect
    file is checked here without editing this test."""
    from app.core.params import PlantParams
    from app.mismatch.analyse import MismatchAnalyser
    from app.mismatch.replay import run_data_from_bundle
    from app.mismatch.simulate import simulate_case

    plant = PlantParams(current_noise_a=0.01, sensor_noise_counts=300.0)
    base = {  # the plant as the replay's baseline parameters
        k: float(np.asarray(v))
        for k, v in vars(plant).items()
        if isinstance(v, int | float | np.ndarray) and np.size(v) == 1
    }
    base.setdefault("current_offset_a", 0.0)
    cls = LIBRARY[eid]
    effect = cls.from_fit(dict(cls.example), base, float(plant.lever_arm_m))
    bundles = simulate_case(plant, [2.0, 4.0, 6.0, 4.0], [0.0, 0.0, 30.0, 60.0], seed=21,
                            effects=[effect])  # fmt: skip
    runs = [run_data_from_bundle(b) for b in bundles]
    d = MismatchAnalyser(candidates=(eid,), max_effects=1).fit(runs).to_dict()
    assert d["verdict"] == "explained" and [e["id"] for e in d["effects"]] == [eid], d["verdict"]
    found = {**d["effects"][0]["parameters"], **d["effects"][0].get("per_run", {})}
    for name, value in cls.example.items():
        truth = np.asarray(value, float)
        got = np.asarray(found[name], float)
        if got.size == 1 and truth.size > 1:
            truth = truth.mean()
        assert got == pytest.approx(truth, rel=0.25), (name, got, truth, found)
    assert max(d["rms_after_over_noise"].values()) < 1.3
