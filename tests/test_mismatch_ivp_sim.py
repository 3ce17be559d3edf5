"""The independent continuous-time simulator (app/mismatch/ivp_sim.py): independence from the
twin, the null physics, drift, each concealed effect's signature, the case generator."""

from __future__ import annotations

import ast
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from app.bundles import read_case, validate_bundle, write_case
from app.core.units import deg_to_rad
from app.mismatch import ivp_sim
from app.mismatch.ivp_sim import (
    EFFECT_IDS,
    UR10_SIGMOID,
    IvpBaseline,
    draw_ivp_baseline,
    draw_ivp_effect,
    generate_ivp_case,
    simulate_case_ivp,
    simulate_case_runs_ivp,
    simulate_run_ivp,
)

FORBIDDEN = {
    "app.core.twin",
    "app.core.physics",
    "app.core.effects",
    "app.core.control",
    "app.core.params",
    "app.core.geometry",
    "app.mismatch.replay",
    "app.mismatch.fit",
    "app.mismatch.analyse",
    "app.mismatch.simulate",
    "app.mismatch.bench",
}
ALLOWED_APP = {"app.bundles", "app.core.units"}
SPEEDS = [2.0, 4.0, 6.0, 4.0]
DRIFTS = [0.0, 0.0, 30.0, 90.0]
SEED = 7


def _imports(path: Path) -> set[str]:
    """Absolute module names imported by a module of the ``app.mismatch`` package."""
    pkg = ["app", "mismatch"]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = pkg[: len(pkg) - node.level + 1] if node.level else []
            mod = ".".join([*base, *(node.module.split(".") if node.module else [])])
            names.add(mod)
            # ``from .. import x`` may import a submodule x
            names.update(f"{mod}.{a.name}" for a in node.names)
    return names


def test_module_imports_nothing_of_the_twin_or_the_analyser():
    names = _imports(Path(ivp_sim.__file__))
    app_mods = {n for n in names if n == "app" or n.startswith("app.")}
    assert app_mods, "the parser found no app import at all"
    for n in app_mods:
        assert not any(n == f or n.startswith(f + ".") for f in FORBIDDEN), n
        assert any(n == a or n.startswith(a + ".") for a in ALLOWED_APP), n
    third_party = {n.split(".")[0] for n in names} - {"app"}
    assert third_party <= {"__future__", "math", "collections", "dataclasses", "typing"} | {
        "numpy",
        "scipy",
    }


def test_import_parser_sees_a_forbidden_relative_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from ..core.twin import simulate\nfrom . import fit\n")
    names = _imports(f)
    assert "app.core.twin" in names and "app.mismatch.fit" in names


# --------------------------------------------------------------------------------------------
# friction calibration
# --------------------------------------------------------------------------------------------


def test_sigmoid_friction_reproduces_the_identified_currents():
    i = UR10_SIGMOID.current_a(deg_to_rad(np.array([1.0, 4.0, 7.0])))
    np.testing.assert_allclose(i, [0.03, 0.30, 0.55], rtol=0.10)
    assert float(UR10_SIGMOID.current_a(0.0)) == 0.0
    # the published parameters give the same curve within a few mA at 1–7 °/s
    w = deg_to_rad(np.linspace(1.0, 7.0, 13))
    pub = 1.0640 * w - 1.0066 + 2.0506 / (1.0 + np.exp(-7.947 * (w - 0.01848)))
    assert np.max(np.abs(UR10_SIGMOID.current_a(w) - pub)) < 0.01


def test_drawn_baselines_stay_in_range_and_below_the_threshold_in_free_motion():
    rng = np.random.default_rng(3)
    forms = set()
    for _ in range(30):
        b = draw_ivp_baseline(rng)
        forms.add((b.friction_form, b.servo_form))
        assert 0.02 <= b.servo_tau_s <= 0.12 and 0.5 <= b.servo_accel_max_rad_s2 <= 3.0
        assert 0.85 * 6.8 <= b.inertia_kg_m2 <= 1.15 * 6.8
        assert math.radians(18) <= b.contact_angle_rad <= math.radians(22)
        kt = 13.58 if b.friction_form == "ur10_sigmoid" else 22.7
        assert 0.9 * kt <= b.torque_constant_nm_per_a <= 1.1 * kt
        assert abs(b.clock_offset_s) <= 0.005 and 0 <= b.clock_jitter_s <= 3e-4
        peak, steady = ivp_sim._servo_free_peak_a(b, math.radians(6.5))
        assert peak <= 1.40 and steady <= 1.30
    assert {f for f, _ in forms} == {"ur10_sigmoid", "coulomb_viscous"}
    assert {s for _, s in forms} == {"lag1", "lag2"}


# --------------------------------------------------------------------------------------------
# the null case
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def baseline() -> IvpBaseline:
    return draw_ivp_baseline(np.random.default_rng(2026))


@pytest.fixture(scope="module")
def null_runs(baseline):
    return simulate_case_runs_ivp(baseline, SPEEDS, DRIFTS, seed=SEED)


def test_null_case_contact_then_stop_on_the_measured_reading(baseline, null_runs):
    for r, drift in zip(null_runs, DRIFTS, strict=True):
        b = r.bundle
        assert r.contact_time_s < r.stop_time_s < r.brake_time_s + 1e-12 <= r.rest_time_s
        assert b.meta.stop_time_s == r.stop_time_s
        assert b.meta.source == "ivp-sim" and b.meta.stop_signal == "measured"
        k = round(r.stop_time_s / 0.01)
        assert b.t_s[k] == r.stop_time_s
        meas = b.current_a() - drift * 1e-3 * b.t_s
        assert meas[k] > 1.75 and np.all(meas[:k] <= 1.75)
        # the stop fired with the surrogate loaded (not in the start transient)
        assert r.force_n[k] > 3.0


def test_null_hold_current_is_the_contact_torque_only(baseline, null_runs):
    b = baseline
    for r in null_runs:
        hold = r.t_s > r.rest_time_s + 0.2
        # noise-free: no friction at rest, no acceleration: I = r·F/k_t exactly
        expect = b.lever_arm_m * r.force_n[hold] / b.torque_constant_nm_per_a
        np.testing.assert_allclose(r.current_a[hold], expect, rtol=1e-9)
        np.testing.assert_allclose(r.force_n[hold], r.force_n[hold][0], rtol=1e-9)
        # recorded: the mean hold reading matches the sensor's force within the noise
        cur = r.bundle.current_a()[hold]
        sens_hold = r.bundle.sensor_t_s > r.rest_time_s + 0.2
        f_sensor = float(np.mean(r.bundle.force_n()[sens_hold]))
        tol = 4 * b.current_noise_a / math.sqrt(cur.size) + 0.02
        assert abs(cur.mean() - b.lever_arm_m * f_sensor / b.torque_constant_nm_per_a) < tol


def test_null_deformation_grows_monotonically_until_the_stop(null_runs):
    for r in null_runs:
        load = (r.t_s >= r.contact_time_s) & (r.t_s <= r.stop_time_s)
        assert np.all(np.diff(r.indentation_m[load]) > 0)
        # recorded sensor deformation: 0.1 s means rise from contact to the stop
        b = r.bundle
        d = b.deformation_mm()
        st = b.sensor_t_s
        win = (st > r.contact_time_s) & (st <= r.stop_time_s)
        n = max(1, int(win.sum() // 25))
        means = [m.mean() for m in np.array_split(d[win], n)]
        assert np.all(np.diff(means) > -0.05)
        assert d[st > r.rest_time_s + 0.5].mean() > d[st < r.contact_time_s].mean() + 3.0


def test_null_streams_rates_and_bundle_round_trip(tmp_path, baseline, null_runs):
    bundles = [r.bundle for r in null_runs]
    for b in bundles:
        validate_bundle(b)
        assert np.allclose(np.diff(b.t_s), 0.01)
        dt = np.diff(b.sensor_t_s)
        assert abs(np.median(dt) - 0.004) < 1e-4 and np.all(dt > 0)
        assert b.sensor_raw.dtype == np.int64
        assert b.meta.rate_hz == 250.0 and b.meta.median_window == 40
        np.testing.assert_allclose(b.q_rad(1), math.radians(-162.73))
        assert b.meta.pose_deg[0] == pytest.approx(math.degrees(b.q_rad(0)[0]), abs=0.01)
        slope, intercept = b.meta.force_fit
        assert slope == pytest.approx(1.0 / baseline.sensor_gain_counts_per_n, rel=1e-9)
        assert abs(intercept) < 1e-6
    case = write_case(bundles, tmp_path / "case")
    back = read_case(case)
    assert [b.name for b in back] == ["run00", "run01", "run02", "run03"]
    np.testing.assert_array_equal(back[2].sensor_raw, bundles[2].sensor_raw)


def test_deterministic_for_a_seed(baseline, null_runs):
    again = simulate_case_ivp(baseline, SPEEDS, DRIFTS, seed=SEED)
    for a, r in zip(again, null_runs, strict=True):
        b = r.bundle
        for col in b.robot:
            np.testing.assert_array_equal(a.robot[col], b.robot[col])
        np.testing.assert_array_equal(a.sensor_raw, b.sensor_raw)
        np.testing.assert_array_equal(a.sensor_t_s, b.sensor_t_s)
        assert a.meta.stop_time_s == b.meta.stop_time_s
    other = simulate_case_ivp(baseline, SPEEDS, DRIFTS, seed=SEED + 1)
    assert not np.array_equal(other[0].current_a(), null_runs[0].bundle.current_a())


def test_drift_makes_the_stop_later_and_the_hold_force_larger(baseline):
    runs = simulate_case_runs_ivp(baseline, [4.0, 4.0, 4.0], [0.0, 30.0, 90.0], seed=SEED)
    stops = [r.stop_time_s for r in runs]
    holds = [r.force_n[-1] for r in runs]
    assert stops[0] <= stops[1] < stops[2]
    assert holds[0] < holds[2] and holds[1] < holds[2]
    assert holds[2] - holds[0] > 3.0


# --------------------------------------------------------------------------------------------
# concealed effects
# --------------------------------------------------------------------------------------------

FORMS = {
    "tissue_relaxation": ("power_law", "force_dependent_sls"),
    "contact_damping": ("hunt_crossley_power",),
    "stribeck_friction": ("stribeck_exponent",),
    "cogging_ripple": ("harmonics", "load_modulated_harmonics"),
    "joint_compliance": ("two_mass_linear", "two_mass_hardening"),
    "current_offset_drift": ("thermal_exponential", "thermal_two_node"),
    "stream_latency": ("delay_lowpass1", "delay_lowpass2"),
    "stop_latency": ("dead_time", "speed_dependent_jerk"),
    "foam_toe": ("series_foam_layer",),
    "sensor_creep": ("log_time", "power_law"),
}
CASES = [(eid, form) for eid, forms in FORMS.items() for form in forms]


def test_forms_cover_every_library_id():
    assert tuple(FORMS) == EFFECT_IDS


def _effect(eid: str, form: str, baseline: IvpBaseline):
    for s in range(100):
        e = draw_ivp_effect(eid, np.random.default_rng([11, s]), baseline)
        if e.form == form:
            return e
    raise AssertionError(f"{eid}: form {form} never drawn")


def _pair(baseline, effect, speed=4.0):
    kw = {"seed": SEED, "run_index": 1, "duration_s": 7.0}
    null = simulate_run_ivp(baseline, speed, 0.0, **kw)
    eff = simulate_run_ivp(baseline, speed, 0.0, effects=[effect], **kw)
    return null, eff


def _free(r, margin=0.1):
    return (r.t_s > 0.5) & (r.t_s < r.contact_time_s - margin)


def _hold(r, after=0.2):
    return r.t_s > r.rest_time_s + after


@pytest.mark.parametrize(("eid", "form"), CASES)
def test_effect_changes_its_channel_and_phase(baseline, eid, form):
    b = baseline
    e = _effect(eid, form, b)
    assert e.effect_id == eid and math.isfinite(e.magnitude) and e.magnitude != 0.0
    if eid != "current_offset_drift":  # a signed offset change; all others are positive
        assert e.magnitude > 0.0
    json.dumps(e.params)
    n, x = _pair(b, e, speed=2.0 if eid == "stribeck_friction" else 4.0)
    kt, r_arm = b.torque_constant_nm_per_a, b.lever_arm_m
    same_robot = np.array_equal(n.bundle.current_a(), x.bundle.current_a())
    if eid == "tissue_relaxation":
        h = _hold(x)
        assert x.force_n[h][-1] < 0.95 * x.force_n[h][0]  # the hold force decays
        assert x.current_a[h][-1] < x.current_a[h][0] - 0.02  # and the current follows
        assert np.all(np.diff(x.force_n[h]) <= 1e-9)
        hn = _hold(n)
        assert n.force_n[hn][-1] == pytest.approx(n.force_n[hn][0], rel=1e-9)
    elif eid == "contact_damping":
        load_n = (n.t_s > n.contact_time_s) & (n.t_s < n.stop_time_s)
        load_x = (x.t_s > x.contact_time_s) & (x.t_s < x.stop_time_s)
        xi = 0.8 * n.indentation_m[load_n][-1]
        fn = np.interp(xi, n.indentation_m[load_n], n.force_n[load_n])
        fx = np.interp(xi, x.indentation_m[load_x], x.force_n[load_x])
        assert fx > fn + 0.5  # loading force larger at the same indentation
        before = x.force_n[x.t_s <= x.brake_time_s][-1]
        after = x.force_n[_hold(x, 0.0)][0]
        assert after < before  # steps down when the motion stops
        assert np.array_equal(n.current_a[_free(n)], x.current_a[_free(x)])
    elif eid == "stribeck_friction":
        f = _free(n, 0.2) & (n.t_s > 1.0)
        w = math.radians(2.0)
        added = ivp_sim._stribeck_curve(e.params, w) / kt
        np.testing.assert_allclose(x.current_a[f] - n.current_a[f], added, rtol=1e-3)
        assert added > 0
        h = _hold(n)
        np.testing.assert_allclose(x.current_a[h], r_arm * x.force_n[h] / kt, rtol=1e-9)
    elif eid == "cogging_ripple":
        f = _free(n, 0.05) & (n.t_s > 0.2)
        d = (x.current_a - n.current_a)[f] * kt
        nq = e.params["wavenumber_per_rad"] * n.q_motor_rad[f]
        design = np.column_stack(
            [g(k * nq) for k in (1, 2, 3) for g in (np.sin, np.cos)] + [np.ones_like(nq)]
        )
        coef, res, *_ = np.linalg.lstsq(design, d, rcond=None)
        # a position-periodic torque (frequency ∝ speed) with the fundamental's amplitude
        assert math.hypot(coef[0], coef[1]) == pytest.approx(e.magnitude, rel=1e-3)
        assert np.sqrt(res[0] / d.size) < 1e-3 * e.magnitude
        assert np.ptp(d) > e.magnitude
    elif eid == "joint_compliance":
        h = _hold(x, 1.0)
        defl = (x.q_motor_rad - x.q_link_rad)[h]
        tau = r_arm * x.force_n[h]
        spring = ivp_sim._spring_torque(e.params, defl)
        np.testing.assert_allclose(spring, tau, rtol=0.01)
        assert np.all(defl > 0)
        # at the final encoder angle the surrogate is softer than the rigid law says
        rigid = b.elastic_force_n(r_arm * (x.q_motor_rad[-1] - b.contact_angle_rad))
        assert x.force_n[-1] < rigid - 1.0
    elif eid == "current_offset_drift":
        f = _free(n, 0.05)
        d = (x.current_a - n.current_a)[f]
        np.testing.assert_allclose(d, ivp_sim._offset_a(e.params, n.t_s[f]), atol=1e-9)
        assert abs(d[-1] - d[0]) > 0.005  # the free-motion current changes with time
        t_same = min(n.stop_time_s, x.stop_time_s)
        s = n.bundle.sensor_t_s < t_same
        assert np.array_equal(n.bundle.sensor_raw[s], x.bundle.sensor_raw[s])
    elif eid == "stream_latency":
        assert same_robot  # the robot stream is untouched

        def onset(r):
            return r.sensor_true_t_s[np.argmax(r.sensor_force_n > 5.0)]

        lag = onset(x) - onset(n)
        assert 0.5 * e.magnitude < lag < 1.2 * e.magnitude + 0.005
    elif eid == "stop_latency":
        assert x.stop_time_s == n.stop_time_s
        travel_n = n.q_motor_rad[-1] - n.q_motor_rad[n.t_s == n.stop_time_s][0]
        travel_x = x.q_motor_rad[-1] - x.q_motor_rad[x.t_s == x.stop_time_s][0]
        delay = x.brake_time_s - x.stop_time_s
        assert delay > 0.02
        assert travel_x > travel_n + 0.5 * math.radians(4.0) * delay
        assert x.force_n[-1] > n.force_n[-1]
    elif eid == "foam_toe":
        mm = 1e-3
        load = (x.t_s > x.contact_time_s) & (x.t_s < x.stop_time_s)
        f1 = np.interp(mm, x.indentation_m[load], x.force_n[load])
        assert f1 < 0.9 * float(b.elastic_force_n(mm))  # soft toe

        def onset(r):
            return r.sensor_true_t_s[np.argmax(r.sensor_force_n > 2.0)]

        assert onset(x) > onset(n) + 0.01  # the contact looks late
    elif eid == "sensor_creep":
        assert same_robot  # force (current) unaffected
        h = x.sensor_true_t_s > x.rest_time_s + 0.2
        y = x.sensor_force_n[h]
        f_hold = n.force_n[-1]
        assert y[-1] - y[0] > 0.01 * f_hold  # the reading creeps at constant force
        np.testing.assert_allclose(n.sensor_force_n[h], f_hold, rtol=1e-6)


def test_unknown_or_repeated_effects_are_refused(baseline):
    with pytest.raises(ValueError):
        draw_ivp_effect("lugre_friction", np.random.default_rng(0), baseline)
    e = draw_ivp_effect("foam_toe", np.random.default_rng(0), baseline)
    with pytest.raises(ValueError):
        simulate_run_ivp(baseline, 4.0, 0.0, seed=1, effects=[e, e])


# --------------------------------------------------------------------------------------------
# the case generator
# --------------------------------------------------------------------------------------------


def test_generate_case_layout_label_and_time(tmp_path):
    rng = np.random.default_rng([42, 1])
    t0 = time.perf_counter()
    bundles, label = generate_ivp_case(rng, "pair", ["stop_latency", "sensor_creep"], seed=5)
    elapsed = time.perf_counter() - t0
    assert elapsed < 30.0  # ≈ 1–2 s on an idle core; generous for a loaded CI machine
    assert len(bundles) == 4
    speeds = [b.meta.speed_deg_s for b in bundles]
    assert 1.7 <= speeds[0] <= 2.3 and speeds[1] == speeds[3] == 4.0 and 5.5 <= speeds[2] <= 6.5
    drifts = [b.meta.drift_ma_s for b in bundles]
    assert drifts[:2] == [0.0, 0.0] and drifts[3] in (30.0, 60.0, 90.0)
    assert drifts[2] == pytest.approx(drifts[3] / 3)
    durations = {round(float(b.t_s[-1]), 2) for b in bundles}
    assert len(durations) == 1
    expect = math.ceil(round((5.0 / speeds[0] + 1.5 + 4.0) * 100, 6)) / 100
    assert durations.pop() == pytest.approx(expect - 0.01)
    for b in bundles:
        assert b.meta.compensation is False and b.meta.stop_current_a == 1.75
        assert b.meta.stop_time_s is not None and b.meta.source == "ivp-sim"
    assert label["kind"] == "pair" and label["simulator"] == "ivp"
    assert [e["id"] for e in label["effects"]] == ["stop_latency", "sensor_creep"]
    for e in label["effects"]:
        assert e["alternative"] is True and math.isfinite(e["magnitude"]) and e["form"]
    json.dumps(label)
    assert len(read_case(write_case(bundles, tmp_path / "case"))) == 4
    with pytest.raises(ValueError):
        generate_ivp_case(rng, "single", [], seed=1)
