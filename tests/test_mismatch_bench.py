"""A small fixed-seed subset of the concealed-effect benchmark, scored end to end."""

from __future__ import annotations

import json

import pytest

from app.mismatch.bench import run_benchmark, score


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return out, run_benchmark(3, 5, out, workers=1, simulators=("twin",))


def test_benchmark_writes_scores_labels_and_confusion(bench):
    out, _ = bench
    on_disk = json.loads((out / "scores.json").read_text())
    for k in (
        "single_accuracy",
        "pair_both_found",
        "null_false_discovery",
        "median_param_rel_error",
        "rms_after_over_noise_p90",
        "seconds_per_case",
        "confusion",
    ):
        assert k in on_disk
    assert (out / "confusion.png").stat().st_size > 1000
    labels = json.loads((out / "labels" / "labels.json").read_text())
    assert [lab["kind"] for lab in labels] == ["null", "single", "pair"]
    assert {lab["simulator"] for lab in labels} == {"twin"}
    # what a recording does not state is drawn per case and kept in the labels only
    for lab in labels:
        assert {"servo_time_constant_s", "sensor_clock_offset_s", "friction_form"} <= set(
            lab["baseline"]
        )
    # the bundles the analyser reads carry no trace of the concealed effects
    for run_json in (out / "cases").rglob("run.json"):
        text = run_json.read_text()
        assert not any(e["id"] in text for lab in labels for e in lab["effects"])


def test_benchmark_subset_scores(bench):
    _, s = bench
    assert s["n_null"] == 1 and s["n_single"] == 1 and s["n_pair"] == 1
    assert set(s["by_simulator"]) == {"twin"}
    assert s["null_false_discovery"] == 0.0
    assert s["single_accuracy"] == 1.0
    # the confusion matrix counts the null and single-effect cases once each (the pair rate of
    # one pair case is no score: the benchmark's is in README / benchmarks/results)
    assert sum(map(sum, s["confusion"]["counts"])) == 2
    assert s["median_param_rel_error"] <= 0.25
    # every miss gets its truth check after its blind result
    m = s["miss_diagnosis"]
    assert m["unchecked"] == [] and m["n_misses"] == m["truth_better"] + m["indistinguishable"]


def test_benchmark_labels_each_effect_with_its_signature(bench):
    out, s = bench
    labels = json.loads((out / "labels" / "labels.json").read_text())
    effects = [e for lab in labels for e in lab["effects"]]
    assert len(effects) == 3  # the single and the pair
    for e in effects:
        by_ch = e["signature_snr_by_channel"]
        assert set(by_ch) == {"current", "position", "velocity", "sensor"}
        assert e["signature_snr"] == pytest.approx(sum(v * v for v in by_ch.values()) ** 0.5)
        assert e["signature_snr"] > 0
    det = s["detectable"]
    assert det["threshold_snr"] == 10.0 and det["effects_total"] == 3
    n_det = sum(all(e["signature_snr"] >= 10.0 for e in lab["effects"]) for lab in labels)
    assert det["n_cases"] == n_det >= 1  # the null case is always detectable
    # what the fitted baseline leaves of each effect: its own subset, its own count
    ide = s["identifiable"]
    assert ide["measure"] == "unabsorbed_snr" and ide["effects_total"] == 3
    assert all(e["unabsorbed_snr"] >= 0.0 for e in effects)
    n_id = sum(all(e["unabsorbed_snr"] >= 10.0 for e in lab["effects"]) for lab in labels)
    assert ide["n_cases"] == n_id >= 1
    assert sum(ide["effects_below_threshold_by_id"].values()) == ide["effects_below_threshold"]


def test_scores_are_recomputed_from_the_stored_results(bench, tmp_path):
    import shutil

    from app.mismatch.bench import score_dir

    out, s = bench
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    again = score_dir(copy)
    for k in ("single_accuracy", "pair_both_found", "null_false_discovery", "seed", "command"):
        assert again[k] == s[k]
    assert again["effect_cases_within_noise_gate"] >= 0
    on_disk = json.loads((copy / "scores.json").read_text())
    for name in ("detectable", "identifiable"):
        assert on_disk[name] == again[name]
    (copy / "results" / "case_0001.json").unlink()
    with pytest.raises(FileNotFoundError, match="case_0001"):
        score_dir(copy)


def test_extra_effects_beside_the_true_ones_are_counted():
    def lab(case, kind, ids):
        effects = [{"id": i, "magnitude": 1.0, "alternative": False} for i in ids]
        return {"case": case, "kind": kind, "effects": effects}

    def res(ids):
        effects = [{"id": i, "magnitude": 1.0} for i in ids]
        rms = {"current": 1.0, "sensor": 1.0}
        verdict = "explained" if ids else "none"
        return {"verdict": verdict, "effects": effects, "rms_after_over_noise": rms, "seconds": 1}

    labels = [
        lab("a", "single", ["foam_toe"]),
        lab("b", "pair", ["foam_toe", "sensor_creep"]),
        lab("c", "null", []),
    ]
    results = {
        "a": res(["foam_toe", "contact_damping"]),  # right first, one extra
        "b": res(["sensor_creep", "foam_toe"]),  # exactly the truth
        "c": res([]),
    }
    s = score(labels, results)
    assert s["single_accuracy"] == 1.0 and s["pair_both_found"] == 1.0
    assert s["effect_cases_with_extra_effects"] == 0.5
