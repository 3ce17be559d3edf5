"""The concealed-effect benchmark: generate cases with the twin, analyse them blind, score.

Layout of ``DIR``: ``cases/case_NNNN/`` (recording bundles, one folder per run: all the
analyser reads), ``labels/labels.json`` (the truth: never read by the analyser),
``results/case_NNNN.json`` (the analyser's JSON), ``scores.json``, ``confusion.png``.

Each case: random baseline parameters in realistic ranges and noise levels, 4 runs (≈ 2, 4, 6
and 4 °/s; drift 0, 0, and two drifted runs), and zero, one or two concealed effects from the
library (cases cycle null → single → pair). Each concealed effect is generated in its fitter
form or, with probability ``alt_fraction``, in an alternative form the fitter does not use.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..bundles import write_case
from ..core.effects import (
    CANDIDATE_IDS,
    Effect,
    SampleContext,
    effect_magnitude,
    library_effect,
    stack_order,
)
from ..core.geometry import PAPER_POSE_DEG, contact_lever_arm_m, joint1_inertia_kg_m2
from ..core.params import PlantParams
from ..core.units import deg_to_rad
from ._blas import single_threaded_blas
from .signature import (
    DETECTABLE_SNR,
    baseline_fit,
    case_detectable,
    noise_sigmas,
    signature_snr,
    unabsorbed_snr,
)

KINDS = ("null", "single", "pair")


def draw_plant(rng: np.random.Generator, *, vary_all: bool = True) -> PlantParams:
    """Random baseline parameters around the twin's calibrated defaults.

    ``vary_all`` (the benchmark's default) also draws what a recording does not state: the
    velocity servo's lag (0.02–0.12 s) and acceleration limit (0.5–2 rad/s²), the friction form
    (Coulomb + viscous, or the identified UR10 sigmoid with its own k_t and inertia, 50/50) and
    current noise 0.01–0.03 A. Without it, the twin's own servo and friction form (the draws of
    earlier rounds).
    """
    u = rng.uniform
    common = dict(
        lever_arm_m=contact_lever_arm_m(PAPER_POSE_DEG),
        stop_decel_rad_s2=u(1.5, 3.0),
        contact_angle_rad=float(deg_to_rad(u(18.0, 22.0))),
        stiffness_a_n=10.6 * u(0.7, 1.4),
        stiffness_b_per_m=200.0 * u(0.85, 1.15),
        sensor_gain_counts_per_n=1900.0 * u(0.8, 1.2),
        sensor_noise_counts=u(300.0, 700.0),
    )
    if not vary_all:
        return PlantParams(
            inertia_kg_m2=joint1_inertia_kg_m2(PAPER_POSE_DEG) * u(0.85, 1.15),
            torque_constant_nm_per_a=22.7 * u(0.9, 1.1),
            coulomb_friction_nm=15.0 * u(0.7, 1.3),
            viscous_friction_nm_s_per_rad=30.0 * u(0.5, 1.5),
            current_noise_a=u(0.02, 0.04),
            **common,
        )
    servo = dict(
        servo_time_constant_s=u(0.02, 0.12),
        servo_accel_limit_rad_s2=u(0.5, 2.0),
        current_noise_a=u(0.01, 0.03),
    )
    if rng.random() < 0.5:
        friction = dict(
            inertia_kg_m2=joint1_inertia_kg_m2(PAPER_POSE_DEG) * u(0.85, 1.15),
            torque_constant_nm_per_a=22.7 * u(0.9, 1.1),
            coulomb_friction_nm=15.0 * u(0.7, 1.3),
            viscous_friction_nm_s_per_rad=30.0 * u(0.5, 1.5),
        )
    else:
        identified = PlantParams.preset("ur10-identified")
        friction = dict(
            inertia_kg_m2=float(identified.inertia_kg_m2) * u(0.85, 1.15),
            torque_constant_nm_per_a=float(identified.torque_constant_nm_per_a) * u(0.9, 1.1),
            coulomb_friction_nm=0.0,
            viscous_friction_nm_s_per_rad=u(0.0, 5.0),
            identified_friction_scale=u(0.8, 1.2),
        )
    return PlantParams(**common, **servo, **friction)


def draw_recording(rng: np.random.Generator) -> dict[str, float]:
    """What the recording chain adds: sensor clock offset (±5 ms) and stamp jitter (0–0.3 ms,
    1 σ), encoder-level position noise (≈ 2e-6 rad)."""
    u = rng.uniform
    return {
        "sensor_clock_offset_s": u(-0.005, 0.005),
        "sensor_jitter_s": u(0.0, 3e-4),
        "position_noise_rad": 2e-6 * u(0.5, 1.5),
    }


def draw_effect(
    effect_id: str, rng: np.random.Generator, plant: PlantParams, speeds_rad_s, alt: bool
) -> Effect:
    """One concealed effect with random parameters (``alt``: in an alternative form): the
    effect's own :meth:`~app.core.effects.LibraryEffect.sample`, after the random sign every
    draw takes (so a case's draws do not depend on which effects it conceals)."""
    sign = float(rng.choice([-1.0, 1.0]))
    ctx = SampleContext(
        sign=sign,
        stiffness_a_n=float(plant.stiffness_a_n),
        stiffness_b_per_m=float(plant.stiffness_b_per_m),
        lever_arm_m=float(plant.lever_arm_m),
        speeds_rad_s=speeds_rad_s,
    )
    return library_effect(effect_id).sample(rng, ctx, alt)


SIMULATORS = ("twin", "ivp")


def case_simulator(i: int, simulators: Sequence[str] = SIMULATORS) -> str:
    """Which simulator makes case ``i``: blocks of 6 cases alternate, so that each simulator
    sees every kind (null/single/pair cycle with period 3) and every single effect id."""
    return simulators[(i // 6) % len(simulators)]


def case_ids(i: int, kind: str, rng: np.random.Generator) -> list[str]:
    """The concealed effect ids of case ``i`` (singles cycle through the library)."""
    if kind == "null":
        return []
    if kind == "single":
        return [CANDIDATE_IDS[(i // 3) % len(CANDIDATE_IDS)]]
    return [str(x) for x in rng.choice(CANDIDATE_IDS, 2, replace=False)]


#: Redraws of a case whose runs stop before contact (a start transient above the threshold).
MAX_REDRAWS = 20


def generate(
    n_cases: int,
    seed: int,
    out: Path,
    *,
    alt_fraction: float = 0.5,
    simulators: Sequence[str] = SIMULATORS,
    vary_all: bool = True,
    signatures: bool = True,
    identifiability: bool = False,
    workers: int = 1,
) -> list[dict]:
    """Write ``n_cases`` cases under ``out/cases`` and their labels to ``out/labels``.

    ``simulators``: the twin (``twin``) and/or the independent continuous-time simulator
    (``ivp``, :mod:`app.mismatch.ivp_sim`), alternating in blocks (:func:`case_simulator`).
    A draw whose runs stop before touching the surrogate is drawn again (a lab repeats it).
    ``signatures``: label each concealed effect with its signature SNR
    (:mod:`app.mismatch.signature`; one more simulation of the case per effect);
    ``identifiability``: also its ``unabsorbed_snr`` (baseline fits: ≈ 10–25 s of CPU per
    case). ``workers`` > 1 generates cases in that many processes; each case depends on
    ``seed`` and its index alone, so the cases and labels are the same for any ``workers``.
    """
    jobs = [
        (i, seed, str(out), alt_fraction, tuple(simulators), vary_all, signatures, identifiability)
        for i in range(n_cases)
    ]
    if workers > 1 and n_cases > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            labels = list(pool.map(_generate_one, jobs))
    else:
        labels = [_generate_one(j) for j in jobs]
    (out / "labels").mkdir(parents=True, exist_ok=True)
    (out / "labels" / "labels.json").write_text(json.dumps(labels, indent=1, default=float))
    return labels


def _generate_one(job: tuple) -> dict:
    """Case ``i`` of the benchmark of ``seed``: written under ``out/cases``; its label."""
    i, seed, out, alt_fraction, simulators, vary_all, signatures, identifiability = job
    kind = KINDS[i % 3]
    sim = case_simulator(i, simulators)
    for attempt in range(MAX_REDRAWS):
        rng = np.random.default_rng([seed, i] if attempt == 0 else [seed, i, attempt])
        if sim == "ivp":
            bundles, label, resim, sigma = _ivp_case(rng, i, kind, seed * 100_003 + i)
        else:
            bundles, label, resim, sigma = _twin_case(
                rng, i, kind, seed * 100_003 + i, alt_fraction, vary_all
            )
        if all(_touched_before_stop(b) for b in bundles):
            break
    if signatures:
        with single_threaded_blas():
            _label_signatures(label, bundles, resim, sigma, identifiability=identifiability)
    name = f"case_{i:04d}"
    write_case(bundles, Path(out) / "cases" / name, overwrite=True)
    return {"case": name, "simulator": sim, "redraws": attempt, **label}


def _touched_before_stop(bundle) -> bool:
    """Whether the sensor saw contact (≥ 5 N by the device calibration) before the stop."""
    m = bundle.meta
    if m.stop_time_s is None:
        return True
    dc = bundle.delta_counts()
    st = bundle.sensor_t_s
    force = dc * float(m.force_fit[0])
    base = float(np.median(force[st <= st[0] + 0.5]))
    before = st <= float(m.stop_time_s)
    return bool(np.any(force[before] - base > 5.0))


def _label_signatures(
    label: dict, bundles, resim, sigma: dict, *, identifiability: bool = False
) -> None:
    """Add ``signature_snr`` and ``signature_snr_by_channel`` to each concealed effect of
    ``label``: the case with all its effects against the case without this one; with
    ``identifiability`` also ``unabsorbed_snr``, what the *fitted* baseline leaves of it
    (:func:`~app.mismatch.signature.unabsorbed_snr`: the baseline fitted to the case, every
    preset, and to the case without the effect from that fit)."""
    n = len(label["effects"])
    full = baseline_fit(bundles, sigma) if identifiability and n else None
    for j, e in enumerate(label["effects"]):
        without = resim([k for k in range(n) if k != j])
        sig = signature_snr(bundles, without, sigma)
        e["signature_snr"] = sig["snr"]
        e["signature_snr_by_channel"] = sig["by_channel"]
        if full is not None:
            e["unabsorbed_snr"] = unabsorbed_snr(
                full.chi2_, baseline_fit(without, sigma, start=full).chi2_
            )


def _ivp_case(rng, i: int, kind: str, seed: int):
    from .ivp_sim import generate_ivp_case_with_resimulation

    bundles, label, resim = generate_ivp_case_with_resimulation(
        rng, kind, case_ids(i, kind, rng), seed=seed
    )
    b = label["baseline"]
    sigma = noise_sigmas(
        {
            "current": b["current_noise_a"],
            "position": b["q_noise_rad"],
            "velocity": b["qd_noise_rad_s"],
            "sensor": b["sensor_noise_counts"],
        }
    )
    label = {k: v for k, v in label.items() if k not in ("case", "simulator")}
    return bundles, label, resim, sigma


def _twin_case(rng, i: int, kind: str, seed: int, alt_fraction: float, vary_all: bool):
    from .simulate import simulate_case

    plant = draw_plant(rng, vary_all=vary_all)
    recording = draw_recording(rng) if vary_all else {}
    speeds = [2.0 + rng.uniform(-0.3, 0.3), 4.0, 6.0 + rng.uniform(-0.5, 0.5), 4.0]
    drift_scale = float(rng.choice([30.0, 60.0, 90.0]))
    drifts = [0.0, 0.0, drift_scale / 3.0, drift_scale]
    ids = case_ids(i, kind, rng)
    speeds_rad = deg_to_rad(np.asarray(speeds))
    alts = [bool(rng.random() < alt_fraction) for _ in ids]
    effects = [
        draw_effect(eid, rng, plant, speeds_rad, alt) for eid, alt in zip(ids, alts, strict=True)
    ]
    bundles = simulate_case(
        plant, speeds, drifts, seed=seed, effects=stack_order(effects), **recording
    )

    def resim(keep: Sequence[int]):
        kept = stack_order([effects[j] for j in keep])
        return simulate_case(plant, speeds, drifts, seed=seed, effects=kept, **recording)

    sigma = noise_sigmas(
        {
            "current": float(np.asarray(plant.current_noise_a)),
            "position": float(recording.get("position_noise_rad", 0.0)),
            "sensor": float(np.asarray(plant.sensor_noise_counts)),
        }
    )
    label = {
        "kind": kind,
        "baseline": {
            **{k: float(np.asarray(v)) for k, v in vars(plant).items()},
            **recording,
            "friction_form": "sigmoid"
            if float(np.asarray(plant.identified_friction_scale))
            else "coulomb_viscous",
        },
        "effects": [
            {
                "id": e.effect_id,
                "form": type(e).__name__,
                "alternative": alt,
                "magnitude": effect_magnitude(e),
                "parameters": {
                    k: (v.tolist() if isinstance(v, np.ndarray) else v)
                    for k, v in vars(e).items()
                    if not k.startswith("_")
                },
            }
            for e, alt in zip(effects, alts, strict=True)
        ],
    }
    return bundles, label, resim, sigma


def _analyse_one(args: tuple) -> tuple[dict, dict | None]:
    """DriftGuard's analysis of one case and, when ``sindy_path`` is given, PySINDy's on the
    same baseline calibration (its time = the shared baseline's time + its own). With
    ``truth`` (the label's effect ids) and ``oracle_path``, a miss then gets its
    :func:`~app.mismatch.oracle.truth_check`, written only after the blind result is."""
    case_dir, result_path, sindy_path, *rest = args
    truth, oracle_path = rest if rest else (None, None)
    from .analyse import analyse_case

    t0, c0 = time.perf_counter(), time.process_time()
    a = analyse_case(case_dir)
    d = a.to_dict()
    d["wall_seconds"] = time.perf_counter() - t0
    d["cpu_seconds"] = time.process_time() - c0
    Path(result_path).write_text(json.dumps(d, default=float))
    if oracle_path is not None and truth is not None:
        _write_truth_check(a, truth, d, oracle_path)
    s = None
    if sindy_path is not None:
        try:
            s = sindy_on_baseline(a)
        except Exception as exc:  # scored as a miss, with the reason kept
            s = {"method": "pysindy", "verdict": "error", "effects": [], "error": repr(exc)}
            s.update(rms_after_over_noise=d["rms_before"], seconds=a.baseline_seconds_)
        Path(sindy_path).write_text(json.dumps(s, default=float))
    return d, s


def _write_truth_check(a, truth: Sequence[str], d: dict, path: str) -> None:
    """The miss diagnosis of one case (nothing for a hit or a null case)."""
    from .oracle import is_miss, truth_check

    given = [e["id"] for e in d["effects"]]
    if not truth or not is_miss(truth, given):
        return
    c0 = time.process_time()
    with single_threaded_blas():
        t = truth_check(a, truth)
    t["cpu_seconds"] = time.process_time() - c0
    Path(path).write_text(json.dumps(t, default=float))


def _truth_check_one(args: tuple[str, str, list[str], str]) -> str | None:
    """Re-analyse one stored case (for a folder scored before the diagnosis existed) and write
    its truth check; returns the case's name when the re-analysis gave another answer than the
    stored result (then nothing is written)."""
    case_dir, result_path, truth, oracle_path = args
    from .analyse import analyse_case

    a = analyse_case(case_dir)
    d = a.to_dict()
    stored = json.loads(Path(result_path).read_text())
    if [e["id"] for e in stored["effects"]] != [e["id"] for e in d["effects"]]:
        return Path(case_dir).name
    _write_truth_check(a, truth, stored, oracle_path)
    return None


def truth_check_dir(out: str | Path, workers: int = 2) -> dict:
    """Write ``out/results_oracle`` for the misses of a scored folder (re-analysing each, since
    the fitted models are not stored) and score it again (:func:`score_dir`)."""
    from .oracle import is_miss

    out = Path(out)
    labels = json.loads((out / "labels" / "labels.json").read_text())
    (out / "results_oracle").mkdir(exist_ok=True)
    jobs = []
    for lab in labels:
        res = json.loads((out / "results" / f"{lab['case']}.json").read_text())
        truth = [e["id"] for e in lab["effects"]]
        if truth and is_miss(truth, [e["id"] for e in res["effects"]]):
            jobs.append(
                (
                    str(out / "cases" / lab["case"]),
                    str(out / "results" / f"{lab['case']}.json"),
                    truth,
                    str(out / "results_oracle" / f"{lab['case']}.json"),
                )
            )
    if workers <= 1:
        differ = [_truth_check_one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(workers) as pool:
            differ = list(pool.map(_truth_check_one, jobs))
    scores = score_dir(out)
    scores["miss_diagnosis"]["reanalysis_differed"] = [c for c in differ if c]
    (out / "scores.json").write_text(json.dumps(scores, indent=1))
    return scores


def sindy_on_baseline(a) -> dict:
    """PySINDy (:mod:`app.mismatch.sindy_compare`) on the baseline calibration of analyser
    ``a``, behind the same gate (no significant cell, or every channel within the noise →
    ``none``). Its seconds = the shared baseline's plus its own."""
    from .analyse import _rms
    from .replay import CHANNELS
    from .sindy_compare import sindy_explain

    c0 = time.perf_counter()
    fit = a.baseline_fit_
    rms_b = _rms(fit.residuals_)
    out = {"method": "pysindy", "rms_before": rms_b, "noise_floor": dict(a.noise_)}
    if a.within_noise_ or not a.location_before_.significant_cells(a.cell_threshold):
        out.update(verdict="none", effects=[], rms_after=rms_b)
    else:
        got = sindy_explain(
            a.runs_, fit.residuals_, fit.prediction_, dict(fit.base_), dict(a.noise_)
        )
        got.pop("fits", None)
        out.update(got)
    out["rms_after_over_noise"] = {ch: out["rms_after"][ch] / a.noise_[ch] for ch in CHANNELS}
    own = time.perf_counter() - c0
    out["seconds"] = a.baseline_seconds_ + own
    out["sindy_own_seconds"] = own
    return out


def run_blind(
    out: Path,
    names: Sequence[str],
    workers: int = 2,
    *,
    sindy: bool = False,
    truths: Mapping[str, Sequence[str]] | None = None,
) -> tuple[dict[str, dict], dict[str, dict]]:
    """Analyse every case (the analysis reads only ``out/cases``), writing ``out/results``
    (and ``out/results_sindy`` with ``sindy``): (DriftGuard results, PySINDy results). With
    ``truths`` (case → true effect ids) each miss's truth check goes to ``out/results_oracle``
    once its blind result is written."""
    (out / "results").mkdir(parents=True, exist_ok=True)
    if sindy:
        (out / "results_sindy").mkdir(parents=True, exist_ok=True)
    if truths is not None:
        (out / "results_oracle").mkdir(parents=True, exist_ok=True)
    jobs = [
        (
            str(out / "cases" / n),
            str(out / "results" / f"{n}.json"),
            str(out / "results_sindy" / f"{n}.json") if sindy else None,
            list(truths[n]) if truths is not None else None,
            str(out / "results_oracle" / f"{n}.json") if truths is not None else None,
        )
        for n in names
    ]
    if workers <= 1:
        pairs = [_analyse_one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(workers) as pool:
            pairs = list(pool.map(_analyse_one, jobs))
    results = {n: d for n, (d, _) in zip(names, pairs, strict=True)}
    sindy_results = {n: s for n, (_, s) in zip(names, pairs, strict=True) if s is not None}
    return results, sindy_results


def score(labels: Sequence[dict], results: dict[str, dict]) -> dict:
    """The benchmark's scores (see the module docstring of the issue)."""
    classes = ["none", *CANDIDATE_IDS, "unexplained"]
    conf = np.zeros((len(classes) - 1, len(classes)), int)
    single_ok, pair_ok, null_fd, errs, ratios, extra = [], [], [], [], [], []
    gated = 0  # effect cases called none inside the 1.1×-noise gate (the baseline absorbed them)
    per_effect: dict[str, list[bool]] = {}
    per_form: dict[str, list[bool]] = {"fitter": [], "alternative": []}
    for lab in labels:
        res = results[lab["case"]]
        found = [e["id"] for e in res["effects"]]
        pred0 = (
            found[0] if found else ("unexplained" if res["verdict"] == "unexplained" else "none")
        )
        true_ids = [e["id"] for e in lab["effects"]]
        if lab["kind"] == "null":
            null_fd.append(res["verdict"] != "none")
            conf[0, classes.index(pred0)] += 1
        elif lab["kind"] == "single":
            ok = pred0 == true_ids[0]
            single_ok.append(ok)
            per_effect.setdefault(true_ids[0], []).append(ok)
            per_form["alternative" if lab["effects"][0]["alternative"] else "fitter"].append(ok)
            conf[classes.index(true_ids[0]), classes.index(pred0)] += 1
        else:
            pair_ok.append(all(t in found for t in true_ids))
        if lab["kind"] != "null":
            extra.append(any(f not in true_ids for f in found))
        if lab["kind"] != "null" and res["verdict"] == "none" and res.get("within_noise"):
            gated += 1
        for e in lab["effects"]:
            hit = next((f for f in res["effects"] if f["id"] == e["id"]), None)
            if hit is not None and e["magnitude"] != 0:
                errs.append(abs(hit["magnitude"] - e["magnitude"]) / abs(e["magnitude"]))
        if res["verdict"] == "explained":
            r = res["rms_after_over_noise"]
            ratios.append(max(r["current"], r["sensor"]))
    mine = [results[lab["case"]] for lab in labels]
    secs = [r.get("wall_seconds", r["seconds"]) for r in mine]
    cpu = [r["cpu_seconds"] for r in mine if "cpu_seconds" in r]

    def frac(x):
        return float(np.mean(x)) if x else None

    return {
        "n_cases": len(labels),
        "single_accuracy": frac(single_ok),
        "pair_both_found": frac(pair_ok),
        "null_false_discovery": frac(null_fd),
        "effect_cases_with_extra_effects": frac(extra),
        "median_param_rel_error": float(np.median(errs)) if errs else None,
        "rms_after_over_noise_p90": float(np.percentile(ratios, 90)) if ratios else None,
        "rms_after_within_1_3_fraction": frac([x <= 1.3 for x in ratios]),
        "seconds_per_case": float(np.mean(secs)) if secs else None,
        "seconds_per_case_max": float(np.max(secs)) if secs else None,
        "cpu_seconds_per_case": float(np.mean(cpu)) if cpu else None,
        "cpu_seconds_per_case_median": float(np.median(cpu)) if cpu else None,
        "n_single": len(single_ok),
        "n_pair": len(pair_ok),
        "n_null": len(null_fd),
        "effect_cases_within_noise_gate": gated,
        "single_accuracy_by_effect": {k: frac(v) for k, v in sorted(per_effect.items())},
        "single_accuracy_by_form": {k: frac(v) for k, v in per_form.items()},
        "confusion": {
            "rows_true": classes[:-1],
            "columns_predicted_first": classes,
            "counts": conf.tolist(),
        },
        "definitions": {
            "single_accuracy": "single-effect cases whose first selected effect is the truth",
            "pair_both_found": "two-effect cases with both true ids among the selected",
            "null_false_discovery": "null cases with a verdict other than 'none'",
            "effect_cases_with_extra_effects": "single and pair cases whose selected effects "
            "include an id that was not concealed (a false discovery beside the true ones)",
            "median_param_rel_error": "|fitted − true| / |true| of each found effect's "
            "magnitude (CandidateInfo.magnitude: one comparable number across forms)",
            "rms_after_over_noise_p90": "90th percentile over explained cases of "
            "max(current, sensor) RMS after / noise floor",
            "seconds_per_case": "wall time of one analysis (one core)",
            "effect_cases_within_noise_gate": "single and pair cases called none with "
            "every channel's RMS after the baseline fit within 1.1× its noise: the baseline's "
            "refit absorbed the concealed effects (with screen_within_noise, the default, a "
            "case inside the gate is still explained where its located residual and the "
            "held-out test support an effect)",
        },
    }


def plot_confusion(scores: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = scores["confusion"]
    m = np.asarray(c["counts"])
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(m, cmap="Blues")
    ax.set_xticks(
        range(len(c["columns_predicted_first"])),
        c["columns_predicted_first"],
        rotation=60,
        ha="right",
        fontsize=8,
    )
    ax.set_yticks(range(len(c["rows_true"])), c["rows_true"], fontsize=8)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j]:
                ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=8)
    ax.set_xlabel("predicted (first selected effect / verdict)")
    ax.set_ylabel("true (null and single-effect cases)")
    ax.set_title(
        f"single {scores['single_accuracy']:.0%} · null FDR {scores['null_false_discovery']:.0%}"
    )
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def _by_simulator(labels: Sequence[dict], results: dict[str, dict]) -> dict[str, dict]:
    return {
        sim: score(subset, results)
        for sim in SIMULATORS
        if (subset := [lab for lab in labels if lab.get("simulator", "twin") == sim])
    }


def _detectable_scores(
    labels: Sequence[dict], results: dict[str, dict], key: str = "signature_snr"
) -> dict | None:
    """The scores over the cases whose every concealed effect is detectable (``key`` ≥
    :data:`DETECTABLE_SNR`; null cases always are), each simulator's half, and the count of
    concealed effects below it; None for labels without that measure. ``key``:
    ``signature_snr`` (against the true baseline: ``detectable``) or ``unabsorbed_snr``
    (what the fitted baseline leaves: ``identifiable``)."""
    flags = [case_detectable(lab, key=key) for lab in labels]
    if any(f is None for f in flags):
        return None
    subset = [lab for lab, f in zip(labels, flags, strict=True) if f]
    out = score(subset, results) if subset else {"n_cases": 0}
    out["by_simulator"] = _by_simulator(subset, results)
    out["threshold_snr"] = DETECTABLE_SNR
    out["measure"] = key
    below = [e for lab in labels for e in lab["effects"] if e[key] < DETECTABLE_SNR]
    out["effects_below_threshold"] = len(below)
    out["effects_below_threshold_by_id"] = {
        eid: sum(e["id"] == eid for e in below) for eid in sorted({e["id"] for e in below})
    }
    out["effects_total"] = sum(len(lab["effects"]) for lab in labels)
    return out


#: The subsets scored beside all cases: name → label field (see :mod:`app.mismatch.signature`).
SUBSETS: dict[str, str] = {"detectable": "signature_snr", "identifiable": "unabsorbed_snr"}


def miss_diagnosis(
    labels: Sequence[dict], results: dict[str, dict], checks: Mapping[str, dict]
) -> dict:
    """How the misses split (:mod:`app.mismatch.oracle`): ``truth_better`` (the data favour
    the true effects: a search or selection failure) and ``indistinguishable`` (the answer
    given explains the case as well as the truth), overall, per simulator and per missed
    effect id, and the scores over the cases left when the indistinguishable misses are set
    aside (``scores_without_indistinguishable``). ``unchecked``: misses without a check."""
    from .oracle import INDISTINGUISHABLE, TRUTH_BETTER, is_miss

    out: dict = {"n_misses": 0, TRUTH_BETTER: 0, INDISTINGUISHABLE: 0, "unchecked": []}
    by_sim: dict[str, dict[str, int]] = {}
    by_effect: dict[str, dict[str, int]] = {}
    cases: dict[str, dict] = {}
    drop = set()
    for lab in labels:
        truth = [e["id"] for e in lab["effects"]]
        given = [e["id"] for e in results[lab["case"]]["effects"]]
        if not truth or not is_miss(truth, given):
            continue
        out["n_misses"] += 1
        chk = checks.get(lab["case"])
        if chk is None:
            out["unchecked"].append(lab["case"])
            continue
        dx = chk["diagnosis"]
        out[dx] += 1
        zero = {TRUTH_BETTER: 0, INDISTINGUISHABLE: 0}
        by_sim.setdefault(lab.get("simulator", "twin"), dict(zero))[dx] += 1
        missed = [t for t in truth if t not in given] or truth
        for t in missed:
            by_effect.setdefault(t, dict(zero))[dx] += 1
        cases[lab["case"]] = {
            "kind": lab["kind"],
            "truth": truth,
            "given": given,
            "delta_bic": chk["delta_bic"],
            "diagnosis": dx,
        }
        if dx == INDISTINGUISHABLE:
            drop.add(lab["case"])
    out["by_simulator"] = by_sim
    out["by_missed_effect"] = dict(sorted(by_effect.items()))
    out["cases"] = cases
    kept = [lab for lab in labels if lab["case"] not in drop]
    out["scores_without_indistinguishable"] = {
        k: v
        for k, v in score(kept, results).items()
        if k in ("n_cases", "n_single", "n_pair", "n_null", "single_accuracy", "pair_both_found")
    }
    out["definition"] = (
        "each miss's true effect set fitted from the analysis's final model with its own "
        "starts and budget (app/mismatch/oracle.py); delta_bic = BIC(answer given) − "
        "BIC(truth); truth_better when above the analysis's delta_bic_threshold"
    )
    return out


def add_scores(
    scores: dict,
    labels: Sequence[dict],
    results: dict,
    sindy_results: dict,
    checks: Mapping[str, dict] | None = None,
) -> dict:
    """``by_simulator``, ``detectable``, ``identifiable`` (where the labels carry the
    measure), with ``checks`` (case → truth check) ``miss_diagnosis`` and (with PySINDy
    results) ``pysindy`` with its own."""
    scores["by_simulator"] = _by_simulator(labels, results)
    for name, key in SUBSETS.items():
        if (det := _detectable_scores(labels, results, key)) is not None:
            scores[name] = det
    if checks is not None:
        scores["miss_diagnosis"] = miss_diagnosis(labels, results, checks)
    if sindy_results:
        scores["pysindy"] = score(labels, sindy_results)
        scores["pysindy"]["by_simulator"] = _by_simulator(labels, sindy_results)
        for name, key in SUBSETS.items():
            if (det := _detectable_scores(labels, sindy_results, key)) is not None:
                scores["pysindy"][name] = det
    return scores


def _read_checks(out: Path) -> dict[str, dict] | None:
    """The truth checks in ``out/results_oracle`` (None without that folder)."""
    odir = out / "results_oracle"
    if not odir.is_dir():
        return None
    return {f.stem: json.loads(f.read_text()) for f in sorted(odir.glob("*.json"))}


def score_dir(out: str | Path) -> dict:
    """Score the results already in ``out`` (``labels/``, ``results/``, ``results_sindy/``)
    again — after a change to the scoring, never to the analyser — and rewrite
    ``scores.json`` and ``confusion.png``; the run's own keys (seed, timing) are kept."""
    out = Path(out)
    labels = json.loads((out / "labels" / "labels.json").read_text())
    missing = [
        lab["case"] for lab in labels if not (out / "results" / f"{lab['case']}.json").is_file()
    ]
    if missing:
        raise FileNotFoundError(f"{out / 'results'}: no result for {', '.join(missing[:5])}")
    results = {
        lab["case"]: json.loads((out / "results" / f"{lab['case']}.json").read_text())
        for lab in labels
    }
    sdir = out / "results_sindy"
    sindy_results = {
        lab["case"]: json.loads((sdir / f"{lab['case']}.json").read_text())
        for lab in labels
        if (sdir / f"{lab['case']}.json").is_file()
    }
    if sindy_results and len(sindy_results) != len(labels):
        raise FileNotFoundError(f"{sdir}: {len(sindy_results)} of {len(labels)} results")
    old = json.loads((out / "scores.json").read_text()) if (out / "scores.json").is_file() else {}
    scores = add_scores(score(labels, results), labels, results, sindy_results, _read_checks(out))
    for k in ("seed", "workers", "generation_seconds", "total_seconds", "simulators", "command"):
        if k in old:
            scores[k] = old[k]
    (out / "scores.json").write_text(json.dumps(scores, indent=1))
    plot_confusion(scores, out / "confusion.png")
    return scores


def run_benchmark(
    n_cases: int,
    seed: int,
    out: str | Path,
    *,
    workers: int = 2,
    simulators: Sequence[str] = SIMULATORS,
    sindy: bool = False,
    identifiability: bool = True,
) -> dict:
    """Generate, analyse blind, score; writes ``scores.json`` and ``confusion.png``.

    ``scores.json`` holds the scores over all cases, ``by_simulator`` (each simulator's half),
    ``detectable`` (the same over the cases whose concealed effects all have a signature SNR ≥
    :data:`DETECTABLE_SNR`, :mod:`app.mismatch.signature`), with ``identifiability``
    ``identifiable`` (every concealed effect leaves an SNR ≥ :data:`DETECTABLE_SNR` after the
    baseline is fitted to it, :func:`~app.mismatch.signature.unabsorbed_snr`) and, with
    ``sindy``, ``pysindy``: the same scores for PySINDy on the same cases (with its own
    ``by_simulator``, ``detectable`` and ``identifiable``). Generation uses ``workers`` too.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    labels = generate(
        n_cases,
        seed,
        out,
        simulators=simulators,
        identifiability=identifiability,
        workers=workers,
    )
    t_gen = time.perf_counter() - t0
    truths = {lab["case"]: [e["id"] for e in lab["effects"]] for lab in labels}
    results, sindy_results = run_blind(
        out, list(truths), workers=workers, sindy=sindy, truths=truths
    )
    scores = add_scores(score(labels, results), labels, results, sindy_results, _read_checks(out))
    sims = ",".join(simulators)
    scores.update(
        {
            "seed": seed,
            "workers": workers,
            "generation_seconds": t_gen,
            "total_seconds": time.perf_counter() - t0,
            "simulators": list(simulators),
            "command": f"driftguard bench mismatch --cases {n_cases} --seed {seed} --out {out} "
            f"--simulators {sims}"
            + ("" if sindy else " --no-sindy")
            + ("" if identifiability else " --no-identifiability"),
        }
    )
    (out / "scores.json").write_text(json.dumps(scores, indent=1))
    plot_confusion(scores, out / "confusion.png")
    return scores
