"""PySINDy side by side with the mismatch analyser (issue #9, item 5).

:func:`sindy_analyse` explains the residual of the same baseline twin the analyser calibrates
with sparse regression on a library of named candidate functions (PySINDy), maps the selected
terms to the library's effect ids by a fixed rule and returns a dict that
:func:`app.mismatch.bench.score` scores unchanged, so both methods are scored the same way on
the same cases.

**Baseline and gate (shared).** ``MismatchAnalyser(max_effects=0).fit(runs)`` gives the
calibrated baseline (``baseline_fit_``: residuals = data − model per run and channel, the model
prediction), the noise floors and the significance table. When no cell is above the analyser's
``cell_threshold``, or every channel's RMS is within ``null_rms_ratio`` × its noise floor (the
analyser's two rules, :func:`shared_gate`), the verdict is ``none`` exactly as for DriftGuard,
so the two methods are compared on *identification*, not on detection. (DriftGuard can still
end at ``none`` after the gate when a polished baseline removes the significant cells; SINDy
then says ``explained`` or ``unexplained``, and the benchmark counts either as a false
discovery on a null case.)

**What is regressed.** The residual is a discrepancy of the measurement equations
(current = torque / k_t, counts = gain·F), not of a state equation: the recorded states are
noise-dominated, and differentiating residuals whose signal is ≈ the noise (d r/dt) would bury
it. A competent PySINDy user therefore fits the discrepancy model r = Θ(u)·ξ (algebraic
SINDy / discrepancy modelling, Kaheman et al. 2019): ``ps.SINDy`` is given the residuals as the
target (``x_dot``, no differentiation), the model's states and inputs as control ``u``, and a
``ps.GeneralizedLibrary`` whose sub-libraries see only ``u`` (never the residual). Two models,
one per stream: robot stream (targets: current, position, velocity at the robot cycle) and
sensor stream (target: counts at the sensor rate). Targets are divided by their noise floors;
``ps.STLSQ(normalize_columns=True, unbias=True)`` thresholds each coefficient at
``threshold·√N`` in column-normalised units (a term is kept when its RMS contribution is at
least ``threshold`` noise σ). The *baseline absorber* terms (1, sgn q̇, q̇, q̈, F: a
linearised recalibration of the baseline, which the analyser's refit also gets) are thresholded
like the others but never mapped to an effect (STLSQ's ``sparse_ind``, which would exempt them
from the threshold, fails in ``_unbias`` in pysindy 2.1 as soon as a term is dropped).

Signals (per run, from the baseline model's prediction and fitted parameters): q, q̇ (model
position / velocity), q̈ = dq̇/dt, indentation x = max(0, r·(q − q_c)), model force
F = a·(e^{b·x} − 1), ẋ = r·q̇ while in contact, t (from the run's start), t_s (stop command).
The model current is spanned by the absorbers (J q̈ + τ_c sgn q̇ + b q̇ + r F)/k_t + offset; its
known injected drift is not a free term.

**Candidate library → effect id** (the rule: each term maps to one effect; the only
channel-dependent rule is the low-pass family):

============================================ ============ ==============================
term (name in ``library``)                    stream       effect id
============================================ ============ ==============================
sgn(q̇)·exp(−|q̇|/v_s), v_s ∈ {0.01, 0.02,      robot        stribeck_friction
0.04, 0.08} rad/s
sin(n·q), cos(n·q), n = 100, 110, …, 800       robot        cogging_ripple
1/rad
t, 1 − e^{−t/2 s}, 1 − e^{−t/5 s}              robot        current_offset_drift
F·ẋ (Hunt–Crossley), ẋ·[x > 0] (Kelvin–Voigt)  both         contact_damping
LP_τ(F), first-order low-pass, τ ∈ {0.3, 1,    both         tissue_relaxation on the robot
3, 8} s                                                     stream; on the sensor stream
                                                            tissue_relaxation if the
                                                            current's LP terms carry ≥ ½ the
                                                            sensor's force change at 5 s
                                                            (same sign), else sensor_creep
F(t − Δ) − F(t), Δ ∈ {0.02, 0.05, 0.1} s       sensor       stream_latency
stop shift by δ ∈ {0.03, 0.06, 0.12} s of q,   robot: q,    stop_latency
q̇ and F (braking starts δ later: the model's   q̇, F;
post-stop trajectory replayed δ later, at the  sensor: F
stop speed meanwhile) minus the model
e^{−x/ℓ}·F, ℓ ∈ {0.5, 1, 2, 3} mm              both         foam_toe
F², F³                                         both         joint_compliance
1, sgn q̇, q̇, q̈, F (robot); 1, F (sensor)      both         baseline absorber (no effect)
============================================ ============ ==============================

**Ranking and verdict.** An effect's share is the residual variance only its selected terms
explain: Σ over channels (noise units) of the increase of the residual sum of squares when its
terms are dropped and the channel's other selected terms refitted by least squares (collinear
terms of different effects, e.g. F², e^{−x/ℓ}·F and a low-pass of F during loading, cancel in
a joint fit, so a per-effect "explained variance" is ill-defined otherwise); effects are
listed by share, up to 3,
dropping those below ``min_share`` of the total effect energy; verdict ``explained`` when any
effect term is selected, else ``unexplained``. ``magnitude`` converts the coefficients to the
library's comparable magnitude (``CandidateInfo.magnitude``) by a first-order reading of each
term (e.g. the fraction relaxed 5 s after a step = −Σ ξ_τ (1 − e^{−5/τ}) / gain; the ripple
amplitude = k_t·|(ξ_cos, ξ_sin)| of the strongest n); ``rms_after`` is the RMS of the residual
minus SINDy's fitted residual model (absorbers included). ``seconds`` is the wall time of the
whole call (baseline calibration included), ``cpu_seconds`` its CPU time; ``sindy_seconds``
the SINDy part alone.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from ._blas import single_threaded_blas
from .analyse import MismatchAnalyser, _rms
from .replay import CHANNELS, RunData

STRIBECK_SPEEDS = (0.01, 0.02, 0.04, 0.08)
COGGING_N = tuple(float(n) for n in np.arange(100.0, 801.0, 10.0))
DRIFT_TAUS = (2.0, 5.0)
LOWPASS_TAUS = (0.3, 1.0, 3.0, 8.0)
LATENCY_DELAYS = (0.02, 0.05, 0.1)
STOP_DELAYS = (0.03, 0.06, 0.12)
TOE_LENGTHS = (5e-4, 1e-3, 2e-3, 3e-3)

#: STLSQ threshold (noise σ of RMS contribution), ridge α (column-normalised; STLSQ's own
#: default) and the smallest share an effect needs to be listed. Chosen on the benchmark's seed
#: 5 (18 cases; grid α 0.01/0.05/0.2 × threshold 0.05/0.1 × share 0/0.05/0.15), then run once
#: on seed 6. At α = 0.001 collinear contact terms (F², e^{−x/ℓ}·F, low-passes of F) blow up
#: in opposite directions.
THRESHOLD = 0.1
ALPHA = 0.05
MIN_SHARE = 0.0

ROBOT_TARGETS = ("current", "position", "velocity")
SENSOR_TARGETS = ("sensor",)


@dataclass(frozen=True)
class Term:
    """A library term: its name, effect id (None: baseline absorber) and parameter."""

    name: str
    effect: str | None
    family: str
    value: float = 0.0


# ----------------------------------------------------------------------------------------------
# signals
# ----------------------------------------------------------------------------------------------


def _lowpass(y: np.ndarray, dt: float, tau: float) -> np.ndarray:
    alpha = -np.expm1(-dt / tau)
    return lfilter([alpha], [1.0, alpha - 1.0], y)


def _stop_clock(t: np.ndarray, t_stop: float | None, delay: float) -> np.ndarray:
    """τ(t): t before the stop, held at the stop for ``delay``, then t − delay."""
    if t_stop is None:
        return t.copy()
    return np.where(t < t_stop, t, np.maximum(t - delay, t_stop))


def _force(x: np.ndarray, base) -> np.ndarray:
    return base["stiffness_a_n"] * np.expm1(base["stiffness_b_per_m"] * x)


def _per_run(value, i: int) -> float:
    a = np.asarray(value, float)
    return float(a) if a.ndim == 0 else float(a[i])


def stream_signals(
    run: RunData, pred: dict, base: dict, stream: str, index: int = 0
) -> dict[str, np.ndarray]:
    """The raw signals the library is built from, on the stream's time base (run ``index``
    of the case: its encoder offset)."""
    t_r = run.t_s
    q_r, qd_r = np.asarray(pred["position"], float), np.asarray(pred["velocity"], float)
    r = run.lever_arm_m
    qc = base["contact_angle_rad"] + _per_run(base.get("encoder_offset_rad", 0.0), index)
    t = t_r if stream == "robot" else run.sensor_t_s
    # a sensor sample stamped t was taken at robot time t − clock offset
    t_q = t if stream == "robot" else t - float(base.get("clock_offset_s", 0.0))
    q = q_r if stream == "robot" else np.interp(t_q, t_r, q_r)
    qd = qd_r if stream == "robot" else np.interp(t_q, t_r, qd_r)
    x = np.maximum(0.0, r * (q - qc))
    if stream == "robot":
        f = _force(x, base)
    else:  # the baseline's force as its sensor reports it (clock offset included)
        f = np.asarray(pred["sensor"], float) / base["sensor_gain_counts_per_n"]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-2
    s = {
        "q": q,
        "qd": qd,
        "x": x,
        "F": f,
        "xd": r * qd * (x > 0),
        "t": t,
        "one": np.ones_like(t),
    }
    if stream == "robot":
        s["sgn_qd"] = np.sign(qd)
        s["qdd"] = np.gradient(qd, t) if t.size > 1 else np.zeros_like(t)
    for tau in LOWPASS_TAUS:
        s[f"LP_{tau:g}s(F)"] = _lowpass(f, dt, tau)
    if stream == "sensor":
        for d in LATENCY_DELAYS:
            s[f"F(t-{d:g}s)-F"] = np.interp(t - d, t, f, left=0.0) - f
    t_stop = run.stop_time_s
    v_stop = 0.0 if t_stop is None else float(np.interp(t_stop, t_r, qd_r))
    for d in STOP_DELAYS:
        tau_t = _stop_clock(t_q, t_stop, d)
        q_sh = np.interp(tau_t, t_r, q_r) + v_stop * (t_q - tau_t)
        f_sh = _force(np.maximum(0.0, r * (q_sh - qc)), base)
        if stream == "robot":
            s[f"stop{d:g}s(q)"] = q_sh - q
            s[f"stop{d:g}s(qd)"] = np.where(t - tau_t > 0, v_stop, np.interp(tau_t, t_r, qd_r)) - qd
            s[f"stop{d:g}s(F)"] = f_sh - _force(x, base)
        else:
            s[f"stop{d:g}s(F)"] = f_sh - _force(x, base)
    return s


# ----------------------------------------------------------------------------------------------
# the PySINDy library
# ----------------------------------------------------------------------------------------------


def _f_stribeck(vs):
    return lambda v: np.sign(v) * np.exp(-np.abs(v) / vs)


def _f_sin(n):
    return lambda q: np.sin(n * q)


def _f_cos(n):
    return lambda q: np.cos(n * q)


def _f_relax(tau):
    return lambda t: -np.expm1(-t / tau)


def _f_toe(length):
    return lambda x, f: np.exp(-x / length) * f


def _named(name):
    return lambda *args: name


def build_library(stream: str, input_names: Sequence[str]):
    """(GeneralizedLibrary, terms in feature order) for one stream.

    ``input_names``: the SINDy input features (residual targets first, then the signals ``u``);
    each sub-library sees only the signals it is built on.
    """
    import pysindy as ps

    idx = {n: i for i, n in enumerate(input_names)}
    libs, inputs, terms = [], [], []

    def custom(funcs, names, args, effect, family, values):
        libs.append(ps.CustomLibrary(library_functions=funcs, function_names=names))
        inputs.append([idx[a] for a in args])
        terms.extend(Term(n(*args), effect, family, v) for n, v in zip(names, values, strict=True))

    def identity(cols, effect, family, values=None):
        cols = list(cols)
        libs.append(ps.IdentityLibrary())
        inputs.append([idx[c] for c in cols])
        vals = values if values is not None else [0.0] * len(cols)
        terms.extend(Term(c, effect, family, v) for c, v in zip(cols, vals, strict=True))

    if stream == "robot":
        identity(["one", "sgn_qd", "qd", "qdd", "F"], None, "baseline")
        custom(
            [_f_stribeck(v) for v in STRIBECK_SPEEDS],
            [_named(f"sgn(qd)*exp(-|qd|/{v:g})") for v in STRIBECK_SPEEDS],
            ["qd"],
            "stribeck_friction",
            "stribeck",
            STRIBECK_SPEEDS,
        )
        custom(
            [f(n) for n in COGGING_N for f in (_f_sin, _f_cos)],
            [_named(f"{k}({n:g}q)") for n in COGGING_N for k in ("sin", "cos")],
            ["q"],
            "cogging_ripple",
            "cogging",
            [n for n in COGGING_N for _ in (0, 1)],
        )
        custom(
            [lambda t: t, *[_f_relax(tau) for tau in DRIFT_TAUS]],
            [_named("t"), *[_named(f"1-exp(-t/{tau:g})") for tau in DRIFT_TAUS]],
            ["t"],
            "current_offset_drift",
            "drift",
            [0.0, *DRIFT_TAUS],
        )
    else:
        identity(["one", "F"], None, "baseline")
    custom(
        [lambda f, xd: f * xd],
        [_named("F*xd")],
        ["F", "xd"],
        "contact_damping",
        "hunt_crossley",
        [0.0],
    )
    identity(["xd"], "contact_damping", "kelvin_voigt")
    lp = [f"LP_{tau:g}s(F)" for tau in LOWPASS_TAUS]
    identity(lp, "tissue_relaxation", "lowpass", LOWPASS_TAUS)
    if stream == "sensor":
        lat = [f"F(t-{d:g}s)-F" for d in LATENCY_DELAYS]
        identity(lat, "stream_latency", "latency", LATENCY_DELAYS)
    stop = [f"stop{d:g}s({v})" for d in STOP_DELAYS for v in ("q", "qd", "F")]
    stop = [c for c in stop if c in idx]
    identity(stop, "stop_latency", "stop", [float(c[4 : c.index("s(")]) for c in stop])
    custom(
        [_f_toe(ell) for ell in TOE_LENGTHS],
        [_named(f"exp(-x/{ell * 1e3:g}mm)*F") for ell in TOE_LENGTHS],
        ["x", "F"],
        "foam_toe",
        "toe",
        TOE_LENGTHS,
    )
    custom(
        [lambda f: f**2, lambda f: f**3],
        [_named("F^2"), _named("F^3")],
        ["F"],
        "joint_compliance",
        "compliance",
        [2.0, 3.0],
    )
    return ps.GeneralizedLibrary(libs, inputs_per_library=inputs), terms


def fit_stream(
    runs: Sequence[RunData],
    residuals: Sequence[dict],
    predictions: Sequence[dict],
    base: dict,
    noise: dict,
    stream: str,
    *,
    threshold: float,
    alpha: float,
) -> dict:
    """One PySINDy discrepancy model for a stream: coefficients (channel units per term unit),
    fitted residual per run and channel, the terms and the model."""
    import pysindy as ps

    targets = ROBOT_TARGETS if stream == "robot" else SENSOR_TARGETS
    sig = [
        stream_signals(r, p, base, stream, i)
        for i, (r, p) in enumerate(zip(runs, predictions, strict=True))
    ]
    u_names = list(sig[0])
    x = [np.column_stack([res[ch] / noise[ch] for ch in targets]) for res in residuals]
    u = [np.column_stack([s[n] for n in u_names]) for s in sig]
    t = [s["t"] for s in sig]
    names = [f"r_{ch}" for ch in targets] + u_names
    lib, terms = build_library(stream, names)
    n = sum(xi.shape[0] for xi in x)
    opt = ps.STLSQ(
        threshold=threshold * np.sqrt(n), alpha=alpha, normalize_columns=True, max_iter=30
    )
    model = ps.SINDy(optimizer=opt, feature_library=lib)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(x, t=t, x_dot=x, u=u, feature_names=names)
    got = model.get_feature_names()
    if len(got) != len(terms):
        raise RuntimeError("library terms and PySINDy features disagree")
    terms = [Term(g, tm.effect, tm.family, tm.value) for g, tm in zip(got, terms, strict=True)]
    coef = np.asarray(model.coefficients())  # (targets, features), noise units
    scale = np.array([noise[ch] for ch in targets])
    # Θ per run once more (as model.predict would), for the fitted residual and the shares
    lib = model.feature_library
    feats = [
        np.asarray(f) for f in lib.transform([np.column_stack(p) for p in zip(x, u, strict=True)])
    ]
    fitted = [f @ coef.T for f in feats]
    return {
        "targets": targets,
        "terms": terms,
        "coef": coef * scale[:, None],
        "coef_noise_units": coef,
        "targets_noise_units": x,
        "features": feats,
        "fitted": [
            {ch: np.asarray(f)[:, j] * noise[ch] for j, ch in enumerate(targets)} for f in fitted
        ],
        "model": model,
        "n_samples": n,
    }


# ----------------------------------------------------------------------------------------------
# mapping and magnitudes
# ----------------------------------------------------------------------------------------------


def _lowpass_fraction(fit: dict, channel: str, to_newton: float) -> float:
    """Σ ξ_τ (1 − e^{−5 s/τ}) of a channel's low-pass terms, in N per N of force."""
    j = fit["targets"].index(channel)
    return to_newton * sum(
        fit["coef"][j, k] * -np.expm1(-5.0 / tm.value)
        for k, tm in enumerate(fit["terms"])
        if tm.family == "lowpass"
    )


def relaxation_seen_by_current(fits: dict[str, dict], base: dict, r: float) -> bool:
    """The low-pass rule: the sensor's low-pass terms are tissue relaxation when the current
    carries at least half the same force change (same sign), else sensor creep."""
    m_c = _lowpass_fraction(fits["robot"], "current", base["torque_constant_nm_per_a"] / r)
    m_s = _lowpass_fraction(fits["sensor"], "sensor", 1.0 / base["sensor_gain_counts_per_n"])
    if m_s == 0.0:
        return True
    return bool(m_c * m_s > 0 and abs(m_c) >= 0.5 * abs(m_s))


def map_effects(
    fits: dict[str, dict], base: dict, r: float, *, min_share: float = 0.0, max_effects: int = 3
):
    """Selected terms → effects, by the share of residual variance explained (module
    docstring)."""
    robot_lp = relaxation_seen_by_current(fits, base, r)
    energy: dict[str, float] = {}
    sel: dict[str, list] = {}
    for stream, fit in fits.items():
        ids = []
        for tm in fit["terms"]:
            eid = tm.effect
            if tm.family == "lowpass" and stream == "sensor" and not robot_lp:
                eid = "sensor_creep"
            ids.append(eid)
        for j, ch in enumerate(fit["targets"]):
            cj = fit["coef_noise_units"][j]
            for k, eid in enumerate(ids):
                if eid is not None and cj[k] != 0:
                    tm = fit["terms"][k]
                    sel.setdefault(eid, []).append((stream, ch, tm, float(fit["coef"][j, k])))
            chosen = np.flatnonzero(cj != 0)
            if chosen.size == 0:
                continue
            theta = np.concatenate([f[:, chosen] for f in fit["features"]])
            y = np.concatenate([t[:, j] for t in fit["targets_noise_units"]])
            rss = float(np.sum((y - theta @ cj[chosen]) ** 2))
            for eid in {ids[k] for k in chosen if ids[k] is not None}:
                keep = np.array([ids[k] != eid for k in chosen])
                if keep.any():
                    xi, *_ = np.linalg.lstsq(theta[:, keep], y, rcond=None)
                    rss_without = float(np.sum((y - theta[:, keep] @ xi) ** 2))
                else:
                    rss_without = float(np.sum(y**2))
                energy[eid] = energy.get(eid, 0.0) + rss_without - rss
    total = sum(max(v, 0.0) for v in energy.values())
    ranked = sorted(energy, key=lambda e: -energy[e])
    ranked = [e for e in ranked if total > 0 and energy[e] >= min_share * total][:max_effects]
    return ranked, sel, energy


def _coefs(sel, family, stream=None, channel=None):
    return [
        (tm, c)
        for s, ch, tm, c in sel
        if tm.family == family
        and (stream is None or s == stream)
        and (channel is None or ch == channel)
    ]


def _force_terms(sel, family, base, r):
    """(term, coefficient in N per term unit) from the sensor stream, else the current."""
    got = _coefs(sel, family, "sensor", "sensor")
    if got:
        return [(tm, c / base["sensor_gain_counts_per_n"]) for tm, c in got]
    got = _coefs(sel, family, "robot", "current")
    return [(tm, c * base["torque_constant_nm_per_a"] / r) for tm, c in got]


def magnitude(
    eid: str, sel: list, base: dict, r: float, q_motion: np.ndarray | None = None
) -> float | None:
    """The library's comparable magnitude from the selected coefficients (first order);
    ``q_motion``: the model's joint angles while moving (for the ripple)."""
    kt = base["torque_constant_nm_per_a"]
    hold = 5.0
    if eid == "stribeck_friction":
        cs = _coefs(sel, "stribeck", "robot", "current")

        def curve(s):
            return kt * sum(c * np.exp(-s / tm.value) for tm, c in cs)

        return float(0.5 * (curve(0.035) + curve(0.105)) - curve(0.070))
    if eid == "cogging_ripple":
        # neighbouring wavenumbers are nearly collinear over the travelled range: read the
        # amplitude off the fitted ripple as a whole, at its strongest selected wavenumber
        cs = _coefs(sel, "cogging", "robot", "current")
        if not cs or q_motion is None or q_motion.size < 4:
            return None
        g = sum(
            c * (np.sin if tm.name.startswith("sin") else np.cos)(tm.value * q_motion)
            for tm, c in cs
        )
        amps = []
        for n in sorted({tm.value for tm, _ in cs}):
            a = np.column_stack([np.sin(n * q_motion), np.cos(n * q_motion)])
            (u, v), *_ = np.linalg.lstsq(a, g, rcond=None)
            amps.append(np.hypot(u, v))
        return float(kt * max(amps))
    if eid == "current_offset_drift":
        cs = _coefs(sel, "drift", "robot", "current")
        tot = 0.0
        for tm, c in cs:
            tot += c * (8.0 if tm.value == 0.0 else -np.expm1(-8.0 / tm.value))
        return float(tot)
    if eid == "contact_damping":
        hc = _force_terms(sel, "hunt_crossley", base, r)
        kv = _force_terms(sel, "kelvin_voigt", base, r)
        return float(sum(c for _, c in hc) * 40.0 * 0.04 + sum(c for _, c in kv) * 0.04)
    if eid in ("tissue_relaxation", "sensor_creep"):
        fs = _force_terms(sel, "lowpass", base, r)
        if eid == "sensor_creep":
            fs = [(tm, c) for tm, c in _coefs(sel, "lowpass", "sensor", "sensor")]
            fs = [(tm, c / base["sensor_gain_counts_per_n"]) for tm, c in fs]
        m = sum(c * -np.expm1(-hold / tm.value) for tm, c in fs)
        return float(-m if eid == "tissue_relaxation" else m)
    if eid == "stream_latency":
        cs = _coefs(sel, "latency", "sensor", "sensor")
        return float(sum(c * tm.value for tm, c in cs) / base["sensor_gain_counts_per_n"])
    if eid == "stop_latency":
        for ch, own in (("position", "(q)"), ("velocity", "(qd)")):
            cs = [(tm, c) for tm, c in _coefs(sel, "stop", "robot", ch) if tm.name.endswith(own)]
            if cs:
                return float(sum(c * tm.value for tm, c in cs))
        fs = _force_terms(sel, "stop", base, r)
        return float(sum(c * tm.value for tm, c in fs)) if fs else None
    if eid == "foam_toe":
        fs = _force_terms(sel, "toe", base, r)
        xg = np.linspace(0.0, 3e-3, 601)
        return float(np.mean(-sum(c * np.exp(-xg / tm.value) for tm, c in fs)))
    if eid == "joint_compliance":
        fs = [(tm, c) for tm, c in _force_terms(sel, "compliance", base, r) if tm.value == 2.0]
        b = base["stiffness_b_per_m"]
        return float(-sum(c for _, c in fs) / (b * r * r) * 24.0) if fs else None
    return None


# ----------------------------------------------------------------------------------------------
# the analysis
# ----------------------------------------------------------------------------------------------


def sindy_explain(
    runs: Sequence[RunData],
    residuals: Sequence[dict],
    predictions: Sequence[dict],
    base: dict,
    noise: dict,
    *,
    threshold: float = THRESHOLD,
    alpha: float = ALPHA,
    min_share: float = MIN_SHARE,
    max_effects: int = 3,
) -> dict:
    """The SINDy part on given baseline residuals (no gate): effects, verdict, fitted residual."""
    t0 = time.perf_counter()
    with single_threaded_blas():
        fits = {
            s: fit_stream(
                runs, residuals, predictions, base, noise, s, threshold=threshold, alpha=alpha
            )
            for s in ("robot", "sensor")
        }
    r = float(runs[0].lever_arm_m)
    ranked, sel, energy = map_effects(fits, base, r, min_share=min_share, max_effects=max_effects)
    q_motion = np.concatenate(
        [np.asarray(p["position"])[np.asarray(p["velocity"]) != 0] for p in predictions]
    )
    effects = []
    for eid in ranked:
        m = magnitude(eid, sel[eid], base, r, q_motion)
        effects.append(
            {
                "id": eid,
                "terms": [f"{s}:{ch}:{tm.name}" for s, ch, tm, _ in sel[eid]],
                "coefficients": [c for *_, c in sel[eid]],
                "energy_share": energy[eid] / sum(max(v, 0.0) for v in energy.values()),
                "magnitude": None if m is None or not np.isfinite(m) else m,
            }
        )
    after = []
    for i, res in enumerate(residuals):
        d = {}
        for ch in CHANNELS:
            stream = "sensor" if ch == "sensor" else "robot"
            d[ch] = res[ch] - fits[stream]["fitted"][i][ch]
        after.append(d)
    return {
        "verdict": "explained" if effects else "unexplained",
        "effects": effects,
        "rms_after": _rms(after),
        "fits": fits,
        "all_selected": {e: [f"{s}:{ch}:{tm.name}" for s, ch, tm, _ in v] for e, v in sel.items()},
        "sindy_seconds": time.perf_counter() - t0,
    }


def library_names() -> dict[str, list[str]]:
    """The term names of both streams' libraries (with their effect ids)."""
    out = {}
    for stream in ("robot", "sensor"):
        dummy = RunData(
            name="x",
            t_s=np.linspace(0, 1, 11),
            q_rad=np.zeros(11),
            qd_rad_s=np.zeros(11),
            current_a=np.zeros(11),
            sensor_t_s=np.linspace(0, 1, 11),
            sensor_counts=np.zeros(11),
            speed_rad_s=0.05,
            drift_a_per_s=0.0,
            stop_time_s=0.5,
            lever_arm_m=1.0,
            inertia_guess_kg_m2=1.0,
            sensor_gain_cal_counts_per_n=1900.0,
            pose_deg=(0.0,),
        )
        pred = {k: np.zeros(11) for k in ("position", "velocity", "sensor", "force_n")}
        base = {
            "contact_angle_rad": 0.0,
            "stiffness_a_n": 1.0,
            "stiffness_b_per_m": 1.0,
            "sensor_gain_counts_per_n": 1.0,
        }
        sig = stream_signals(dummy, pred, base, stream)
        targets = ROBOT_TARGETS if stream == "robot" else SENSOR_TARGETS
        _, terms = build_library(stream, [f"r_{c}" for c in targets] + list(sig))
        out[stream] = [f"{tm.name} → {tm.effect or 'baseline'}" for tm in terms]
    return out


def shared_gate(a: MismatchAnalyser) -> bool:
    """The analyser's own rule for "something to explain": a cell above ``cell_threshold``
    and not every channel within ``null_rms_ratio`` × its noise floor."""
    return bool(a.location_before_.significant_cells(a.cell_threshold)) and not getattr(
        a, "within_noise_", False
    )


def sindy_analyse(
    runs: list[RunData],
    *,
    threshold: float = THRESHOLD,
    alpha: float = ALPHA,
    min_share: float = MIN_SHARE,
    max_effects: int = 3,
    **analyser_kw,
) -> dict:
    """PySINDy on the analyser's baseline residual of ``runs`` (see the module docstring); a
    dict that :func:`app.mismatch.bench.score` scores. ``analyser_kw`` go to the baseline's
    :class:`MismatchAnalyser` (the benchmark uses its defaults)."""
    t0, c0 = time.perf_counter(), time.process_time()
    with single_threaded_blas():
        a = MismatchAnalyser(**{**analyser_kw, "max_effects": 0}).fit(runs)
        base_fit = a.baseline_fit_
        rms_b = _rms(base_fit.residuals_)
        out = {
            "method": "pysindy",
            "rms_before": rms_b,
            "noise_floor": dict(a.noise_),
            "library": library_names(),
            "thresholds": {
                "cell_z": a.cell_threshold,
                "stlsq_threshold_noise_sigma": threshold,
                "ridge_alpha": alpha,
                "min_share": min_share,
            },
        }
        if not shared_gate(a):
            out.update(verdict="none", effects=[], rms_after=rms_b, sindy_seconds=0.0)
        else:
            got = sindy_explain(
                runs,
                base_fit.residuals_,
                base_fit.prediction_,
                dict(base_fit.base_),
                dict(a.noise_),
                threshold=threshold,
                alpha=alpha,
                min_share=min_share,
                max_effects=max_effects,
            )
            got.pop("fits")
            out.update(got)
    out["rms_after_over_noise"] = {ch: out["rms_after"][ch] / a.noise_[ch] for ch in CHANNELS}
    out["baseline_seconds"] = a.seconds_
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    return out
