"""Calibrating the twin to a case: robust joint least squares on every channel of every run.

:class:`TwinFit` (estimator contract: hyperparameters in ``__init__``, ``fit`` returns self,
learned state ends in ``_``) fits the baseline twin's free parameters, plus the parameters of
the fitter-form effects it is given, to all runs of a case at once by
``scipy.optimize.least_squares(loss="soft_l1")`` within physical bounds. Residuals are
normalised per channel by the noise level, so the fit is joint over raw current, position,
velocity and sensor counts. Known conditions (speed, stop time, drift, sensor calibration,
pose → lever arm) come from run.json and are not fitted. The sensor gain has a Gaussian prior
at the device calibration's value: without it the force scale is unobservable (scaling a, the
gain, k_t, J and the friction together leaves every channel unchanged).

What a recording does not state is fitted as **nuisance parameters** with physical bounds
(:data:`~app.mismatch.replay.NUISANCE_PARAMETERS`): the velocity servo's lag and acceleration
limit (unless run.json states them), the clock offset of the sensor stream, a per-run encoder
zero offset (with a Gaussian prior at 0: their mean trades off against the contact angle), a
per-run start angle (the first recorded sample is noisy, and discretisations differ), the
position channel's sampling lag (a continuous-time robot's q lags the replay's semi-implicit
Euler by ≈ dt/2 of motion). The
current reading's scale is not a separate parameter: it enters only as k_t / scale, so the
fitted k_t is the effective one (:func:`identifiability` says so).

**Presets** (:data:`PRESETS`) fix the friction form: ``paper-fit`` fits τ_c and b of Coulomb +
viscous friction; ``ur10-identified`` fits the scale s of the identified UR10 sigmoid friction
and an added viscous b (τ_c = 0). Either way two friction parameters.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares

from ..core.effects import LIBRARY, ParamSpec
from ..core.physics import identified_friction_torque_nm
from .replay import (
    BASELINE_PARAMETERS,
    CHANNELS,
    NUISANCE_PARAMETERS,
    EffectTerm,
    RunData,
    replay,
)

#: Noise floors (channel units): encoder / quantisation resolution when the data are cleaner.
NOISE_FLOORS: Mapping[str, float] = {
    "current": 1e-3,
    "position": 2e-5,
    "velocity": 2e-4,
    "sensor": 20.0,
}


#: Baseline presets of the analysis (friction form; see the module docstring).
PRESETS: tuple[str, ...] = ("paper-fit", "ur10-identified")

#: Bounds of the nuisance parameters: servo lag (s), acceleration limit (rad/s²), sensor clock
#: offset (s; a larger constant lag is the ``stream_latency`` effect), per-run encoder offset
#: (rad) and the SD of its prior at 0 (≈ 0.6 mm of arc at the elbow).
SERVO_LAG_BOUNDS_S = (0.005, 0.4)
SERVO_ACCEL_BOUNDS_RAD_S2 = (0.2, 20.0)
#: Upper bound of the servo's second lag on the command (s; 0 = the twin's first-order servo).
SERVO_PREFILTER_MAX_S = 0.3
SERVO_PREFILTER_START_S = 0.01
CLOCK_OFFSET_BOUND_S = 0.012
ENCODER_OFFSET_BOUND_RAD = 0.005
ENCODER_OFFSET_PRIOR_SD_RAD = 1e-3
#: Bound of the per-run start angle relative to the first recorded sample (rad): the first
#: sample's encoder noise and a simulator's or controller's own time discretisation (a
#: continuous-time servo runs ≈ v·dt/2 behind a semi-implicit Euler one) shift q by ≪ 1e-3.
START_ANGLE_BOUND_RAD = 1e-3
#: Bound of the position channel's sampling lag behind the replay's q (s): the twin's
#: semi-implicit Euler leads a continuous-time robot by ≈ dt/2 = 0.5 ms of motion; a
#: controller may also sample position and current at different instants of its cycle.
POSITION_LAG_BOUND_S = 0.002
#: Bounds of the servo's lead over the robot's stamps (s): how far before the first sample the
#: first command took effect (≤ one physics step: a continuous-time robot's reading at the
#: command's own stamp already shows its acceleration, which the twin's shows one 1 ms step
#: later) or, negative, after it (a controller's command latency).
MOTION_LEAD_BOUNDS_S = (-0.005, 0.001)
#: Starting values of the surrogate's elastic law F = a·(e^{b·x} − 1) (the paper's surrogate).
STIFFNESS_A_START_N = 10.6
STIFFNESS_B_START_PER_M = 200.0
#: Evaluations of a held-out run's own nuisance fit (encoder offset, start angle).
HELD_OUT_NUISANCE_NFEV = 10


#: Fitter-side parameters of each candidate (each effect's ``fit_params``: bounds wider than
#: the physical ranges). Starts at a small typical amplitude: from its null (amplitude 0) every
#: candidate can only improve, and on a clean single-relaxation case two extra effects then
#: passed (tried and reverted).
EFFECT_SPECS: Mapping[str, tuple[ParamSpec, ...]] = {k: c.fit_params for k, c in LIBRARY.items()}

#: Each candidate's nested null (the baseline exactly) where its start above is not: the
#: screening also starts there, since a typical amplitude on top of a baseline that absorbed
#: part of the effect needs more iterations to unwind than a screen has (a ``contact_damping``
#: screen from 2 s/m lost ΔBIC 1,700 in 5 evaluations where the null start gained 960).
EFFECT_NULLS: Mapping[str, Mapping[str, float]] = {
    k: c.fit_null for k, c in LIBRARY.items() if c.fit_null
}

#: Second terms the fitter may add to a selected effect when its own form leaves a residual
#: (form refinement; not a new effect).
EXTENSION_SPECS: Mapping[str, tuple[ParamSpec, ...]] = {
    k: c.fit_extension for k, c in LIBRARY.items() if c.fit_extension
}

#: Candidates whose extension is another mechanism rather than a second term: the analysis
#: also screens them in that form before they are selected (a two-mass joint's current rings
#: at the stop; the quasi-static series spring alone gains nothing there).
NEW_IN_EXTENDED_FORM: tuple[str, ...] = tuple(
    k for k, c in LIBRARY.items() if c.new_in_extended_form
)


def effect_specs(effect_id: str, extended: bool = False) -> tuple[ParamSpec, ...]:
    """Fitter parameters of an effect (with its second term when ``extended``)."""
    return EFFECT_SPECS[effect_id] + (EXTENSION_SPECS[effect_id] if extended else ())


def baseline_specs(
    runs: Sequence[RunData], noise: Mapping[str, float], preset: str = "paper-fit"
) -> tuple[list[ParamSpec], dict[str, float]]:
    """Baseline parameters with data-driven starting values and physical bounds, and the
    values the ``preset`` (or run.json) fixes: (free specs, fixed name → value)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown baseline preset {preset!r}; choose one of {', '.join(PRESETS)}")
    r = runs[0].lever_arm_m
    gain = float(np.median([run.sensor_gain_cal_counts_per_n for run in runs]))
    qc = _contact_angle_guess(runs, noise["sensor"], gain)
    j0 = float(np.median([run.inertia_guess_kg_m2 for run in runs]))
    a_stop = _stop_decel_guess(runs)
    # hold: I ≈ r F / k_t (friction is 0 at rest)
    kts = []
    for run in runs:
        if run.stop_time_s is None:
            continue
        tail_i = run.current_a[run.t_s > run.t_s[-1] - 1.0]
        tail_c = run.sensor_counts[run.sensor_t_s > run.sensor_t_s[-1] - 1.0]
        f = np.median(tail_c) / gain
        i = np.median(tail_i)
        if f > 5 and i > 0.05:
            kts.append(r * f / i)
    kt = float(np.clip(np.median(kts), 8, 50)) if kts else 22.7
    fixed: dict[str, float] = {}
    if preset == "paper-fit":
        # free motion: I·k_t ≈ τ_c + b·ω across speeds
        tau_c, b = _friction_guess(runs, kt, qc)
        friction = [
            ParamSpec("coulomb_friction_nm", "N·m", 0.0, 80.0, tau_c),
            ParamSpec("viscous_friction_nm_s_per_rad", "N·m·s/rad", 0.0, 500.0, b),
        ]
        fixed["identified_friction_scale"] = 0.0
    else:
        # free motion: I·k_t ≈ s·τ_id(ω) + b·ω across speeds
        s_id, b = _identified_friction_guess(runs, kt, qc)
        friction = [
            ParamSpec("identified_friction_scale", "1", 0.0, 6.0, s_id),
            ParamSpec("viscous_friction_nm_s_per_rad", "N·m·s/rad", -30.0, 500.0, b),
        ]
        fixed["coulomb_friction_nm"] = 0.0
    specs = [
        ParamSpec("inertia_kg_m2", "kg·m²", 0.5, 40.0, j0),
        *friction,
        ParamSpec("torque_constant_nm_per_a", "N·m/A", 3.0, 80.0, kt),
        ParamSpec("contact_angle_rad", "rad", qc - 0.1, qc + 0.1, qc),
        ParamSpec("stiffness_a_n", "N", 0.2, 200.0, STIFFNESS_A_START_N, log=True),
        ParamSpec("stiffness_b_per_m", "1/m", 10.0, 800.0, STIFFNESS_B_START_PER_M, log=True),
        ParamSpec("sensor_gain_counts_per_n", "counts/N", 0.5 * gain, 2.0 * gain, gain),
        ParamSpec("stop_decel_rad_s2", "rad/s²", 0.1, 30.0, a_stop, log=True),
        ParamSpec("current_offset_a", "A", -1.0, 1.0, 0.0),
    ]
    specs += _nuisance_specs(runs, fixed)
    return specs, fixed


def _nuisance_specs(runs: Sequence[RunData], fixed: dict[str, float]) -> list[ParamSpec]:
    """Specs of the nuisance parameters; what every run's run.json states goes to ``fixed``."""
    out = []
    stated = [r.meta.get("servo") or {} for r in runs]
    for name, bounds, start in (
        ("servo_time_constant_s", SERVO_LAG_BOUNDS_S, 0.05),
        ("servo_accel_limit_rad_s2", SERVO_ACCEL_BOUNDS_RAD_S2, _servo_accel_guess(runs)),
    ):
        values = [st.get(name) for st in stated]
        if all(v is not None for v in values):
            fixed[name] = float(np.median(values))
        else:
            unit = "s" if name.endswith("_s") else "rad/s²"
            out.append(ParamSpec(name, unit, *bounds, float(np.clip(start, *bounds)), log=True))
    if "servo_time_constant_s" in fixed:
        fixed["servo_prefilter_s"] = float(
            np.median([st.get("servo_prefilter_s", 0.0) for st in stated])
        )
    else:
        # started inside its bounds: from exactly 0 (a bound) the optimiser leaves it there
        out.append(
            ParamSpec("servo_prefilter_s", "s", 0.0, SERVO_PREFILTER_MAX_S, SERVO_PREFILTER_START_S)
        )
    out.append(ParamSpec("clock_offset_s", "s", -CLOCK_OFFSET_BOUND_S, CLOCK_OFFSET_BOUND_S, 0.0))
    if len(runs) > 1:
        out.append(
            ParamSpec(
                "encoder_offset_rad",
                "rad",
                -ENCODER_OFFSET_BOUND_RAD,
                ENCODER_OFFSET_BOUND_RAD,
                0.0,
                per_run=True,
                prior=(0.0, ENCODER_OFFSET_PRIOR_SD_RAD),
            )
        )
    else:
        fixed["encoder_offset_rad"] = 0.0
    out.append(
        ParamSpec(
            "start_angle_offset_rad",
            "rad",
            -START_ANGLE_BOUND_RAD,
            START_ANGLE_BOUND_RAD,
            0.0,
            per_run=True,
        )
    )
    out.append(ParamSpec("position_lag_s", "s", -POSITION_LAG_BOUND_S, POSITION_LAG_BOUND_S, 0.0))
    out.append(ParamSpec("motion_lead_s", "s", *MOTION_LEAD_BOUNDS_S, 0.0))
    return out


def _servo_accel_guess(runs: Sequence[RunData]) -> float:
    """The start ramp's steepest velocity slope (rad/s²), median over runs."""
    vals = []
    for run in runs:
        sel = run.t_s < 1.0
        if sel.sum() < 5:
            continue
        dv = np.diff(run.qd_rad_s[sel]) / np.diff(run.t_s[sel])
        vals.append(float(np.percentile(dv, 90)))
    return float(np.median(vals)) if vals else 1.0


def _contact_angle_guess(runs, sigma_counts: float, gain: float) -> float:
    qs = []
    for run in runs:
        c = run.sensor_counts
        above = np.flatnonzero(c > max(6 * sigma_counts, 2.0 * gain))
        if above.size:
            t_on = run.sensor_t_s[above[0]]
            qs.append(np.interp(t_on, run.t_s, run.q_rad) - 1.0e-3 / run.lever_arm_m)
    return float(np.median(qs)) if qs else float(np.median([r.q_rad[-1] for r in runs]))


def _stop_decel_guess(runs) -> float:
    vals = []
    for run in runs:
        if run.stop_time_s is None:
            continue
        after = run.t_s >= run.stop_time_s
        v0 = np.interp(run.stop_time_s, run.t_s, run.qd_rad_s)
        rest = np.flatnonzero(after & (np.abs(run.qd_rad_s) < 1e-9))
        if rest.size and v0 > 0:
            dur = run.t_s[rest[0]] - run.stop_time_s
            if dur > 0:
                vals.append(v0 / dur)
    return float(np.clip(np.median(vals), 0.2, 25.0)) if vals else 2.0


def _free_motion_levels(runs, kt: float, qc: float) -> tuple[list[float], list[float]]:
    """(set speed rad/s, median free-motion current × k_t N·m) per run."""
    w, y = [], []
    for run in runs:
        sel = (run.t_s > 0.3) & (run.q_rad < qc - 0.002)
        if run.stop_time_s is not None:
            sel &= run.t_s < run.stop_time_s
        if sel.sum() > 5:
            w.append(run.speed_rad_s)
            y.append(np.median(run.current_a[sel]) * kt)
    return w, y


def _friction_guess(runs, kt: float, qc: float) -> tuple[float, float]:
    w, y = _free_motion_levels(runs, kt, qc)
    if len(set(np.round(w, 6))) >= 2:
        b, tau_c = np.polyfit(w, y, 1)
        if b >= 0 and tau_c >= 0:
            return float(tau_c), float(b)
    if y:
        return float(max(np.mean(y) - 30.0 * np.mean(w), 0.0)), 30.0
    return 15.0, 30.0


def _identified_friction_guess(runs, kt: float, qc: float) -> tuple[float, float]:
    """Scale s of the identified sigmoid and added viscous b from the free-motion levels."""
    w, y = _free_motion_levels(runs, kt, qc)
    if not y:
        return 1.0, 0.0
    tid = identified_friction_torque_nm(np.asarray(w))
    if len(set(np.round(w, 6))) >= 2:
        (s_id, b), *_ = np.linalg.lstsq(np.column_stack([tid, w]), np.asarray(y), rcond=None)
        if s_id >= 0:
            return float(min(s_id, 6.0)), float(np.clip(b, -30.0, 500.0))
    return float(np.clip(np.mean(y) / max(np.mean(tid), 1e-6), 0.0, 6.0)), 0.0


class _Problem:
    """Parameter vector ↔ baseline + effects, and the normalised residual vector."""

    def __init__(
        self,
        runs: Sequence[RunData],
        specs: Sequence[ParamSpec],
        effects: Sequence[str],
        noise: Mapping[str, float],
        gain_prior: tuple[float, float],
        extended: Sequence[str] = (),
        fixed: Mapping[str, float] | None = None,
    ):
        self.runs = list(runs)
        self.fixed = dict(fixed or {})
        self.effects = tuple(effects)
        self.extended = tuple(extended)
        self.noise = dict(noise)
        self.gain_prior = gain_prior
        self.entries: list[tuple[str | None, ParamSpec, int | None]] = []
        for s in specs:
            if s.per_run:
                for i in range(len(self.runs)):
                    self.entries.append((None, s, i))
            else:
                self.entries.append((None, s, None))
        for eid in self.effects:
            for s in effect_specs(eid, eid in self.extended):
                if s.per_run:
                    for i in range(len(self.runs)):
                        self.entries.append((eid, s, i))
                else:
                    self.entries.append((eid, s, None))
        #: effect terms held at given values (not fitted): a held-out run's replay
        self.terms_fixed: list[EffectTerm] = []
        self.cache: dict = {}

    # names of the flat vector, e.g. "stop_latency.delay_s[2]"
    def names(self) -> list[str]:
        out = []
        for eid, s, i in self.entries:
            n = s.name if eid is None else f"{eid}.{s.name}"
            out.append(n if i is None else f"{n}[{i}]")
        return out

    def to_internal(self, values: Sequence[float]) -> np.ndarray:
        return np.array(
            [np.log(v) if s.log else v for (_, s, _), v in zip(self.entries, values, strict=True)]
        )

    def to_values(self, z: np.ndarray) -> np.ndarray:
        return np.array(
            [np.exp(v) if s.log else v for (_, s, _), v in zip(self.entries, z, strict=True)]
        )

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = [np.log(s.low) if s.log else s.low for _, s, _ in self.entries]
        hi = [np.log(s.high) if s.log else s.high for _, s, _ in self.entries]
        return np.array(lo), np.array(hi)

    def unpack(self, values: np.ndarray) -> tuple[dict[str, float], list[EffectTerm]]:
        base: dict = dict(self.fixed)
        eff: dict[str, dict] = {eid: {} for eid in self.effects}
        per_run: dict[tuple[str | None, str], np.ndarray] = {}
        for (eid, s, i), v in zip(self.entries, values, strict=True):
            if i is not None:
                arr = per_run.setdefault((eid, s.name), np.zeros(len(self.runs)))
                arr[i] = v
            elif eid is None:
                base[s.name] = float(v)
            else:
                eff[eid][s.name] = float(v)
        for (eid, name), arr in per_run.items():
            (base if eid is None else eff[eid])[name] = arr
        return base, [*(EffectTerm(eid, eff[eid]) for eid in self.effects), *self.terms_fixed]

    def predict(self, values: np.ndarray, only: Sequence[int] | None = None):
        base, terms = self.unpack(values)
        return replay(self.runs, base, terms, cache=self.cache, only=only)

    def residual_blocks(
        self, values: np.ndarray, only: Sequence[int] | None = None
    ) -> list[dict[str, np.ndarray]]:
        """Per run (or the runs ``only`` lists), per channel: (data − model) in channel units.

        The sensor's unloaded baseline of each run is profiled out (its least-squares value
        is the mean sensor residual): the early-sample estimate alone leaves offsets of
        ~0.1 σ that the hold's thousands of samples would flag.
        """
        idx = range(len(self.runs)) if only is None else only
        pred = self.predict(values, only)
        out = []
        for i, p in zip(idx, pred, strict=True):
            obs = self.runs[i].observed()
            res = {ch: obs[ch] - p[ch] for ch in CHANNELS}
            res["sensor"] = res["sensor"] - np.mean(res["sensor"])
            out.append(res)
        return out

    def _run_vectors(self, values: np.ndarray, only: Sequence[int] | None = None):
        """Normalised residual vector of each run (or of the runs ``only`` lists)."""
        return [
            np.concatenate([res[ch] / self.noise[ch] for ch in CHANNELS])
            for res in self.residual_blocks(values, only)
        ]

    def _tail(self, values: np.ndarray) -> np.ndarray:
        """The prior rows: the sensor-gain prior, then each parameter prior."""
        base, _ = self.unpack(values)
        g0, sd = self.gain_prior
        gain = np.array([(base["sensor_gain_counts_per_n"] - g0) / sd])
        return np.concatenate([gain, self.prior_residuals(values)])

    def residuals(self, z: np.ndarray) -> np.ndarray:
        values = self.to_values(z)
        return np.concatenate([*self._run_vectors(values), self._tail(values)])

    def jacobian(self, z: np.ndarray, held: Mapping[int, np.ndarray] | None = None) -> np.ndarray:
        """Forward-difference Jacobian of :meth:`residuals` (scipy's 2-point steps) that uses
        the problem's structure: a per-run parameter's column replays only its own run, and
        the replay cache keeps every stage the parameter does not change.

        ``held``: column index → that column's run rows, taken as given instead of replayed
        (a chord step, see :class:`ChordJacobian`); the prior rows are always recomputed."""
        values = self.to_values(z)
        r0 = self._run_vectors(values)
        tail0 = self._tail(values)
        offsets = np.concatenate(([0], np.cumsum([r.size for r in r0])))
        _, hi = self.bounds()
        jac = np.zeros((int(offsets[-1]) + tail0.size, z.size), order="F")
        step0 = np.sqrt(np.finfo(float).eps)
        for j, (_, _, i) in enumerate(self.entries):
            if held is not None and j in held:
                jac[: offsets[-1], j] = held[j]
                zp = z.copy()
                h = step0 * max(1.0, abs(float(z[j])))
                h = -h if z[j] + h > hi[j] else h
                zp[j] += h
                jac[offsets[-1] :, j] = (self._tail(self.to_values(zp)) - tail0) / h
                continue
            h = step0 * max(1.0, abs(float(z[j])))
            if z[j] + h > hi[j]:
                h = -h
            zp = z.copy()
            zp[j] += h
            vp = self.to_values(zp)
            idx = list(range(len(self.runs))) if i is None else [i]
            for k, rk in zip(idx, self._run_vectors(vp, idx), strict=True):
                jac[offsets[k] : offsets[k + 1], j] = (rk - r0[k]) / h
            jac[offsets[-1] :, j] = (self._tail(vp) - tail0) / h
        return jac

    def prior_residuals(self, values: np.ndarray) -> np.ndarray:
        """(value − mean)/SD of every parameter that has a Gaussian prior."""
        return np.array(
            [
                (v - s.prior[0]) / s.prior[1]
                for (_, s, _), v in zip(self.entries, values, strict=True)
                if s.prior is not None
            ],
            float,
        )


#: ``least_squares``' relative cost tolerance of every fit (scipy's default). Looser values
#: were tried for speed and dropped: a baseline fit that crawls to its 150 evaluations gains
#: only ≈ 3 in cost after its 6th, yet at 1e-6 or 1e-5 three of nine development analyses
#: each changed their selection (a pair lost its second effect, a single turned
#: ``unexplained``, an extra effect came in) — the selection rules sit close to their
#: thresholds on some cases, and the optimiser's stopping point moves them across.
FIT_FTOL = 1e-8


class ChordJacobian:
    """Jacobian callable for ``least_squares`` that replays only the added effect's columns.

    A candidate screen is a few trust-region steps from the current model with one effect
    added; the baseline's ≈ 30 columns cost ≈ 90 % of each forward-difference Jacobian and
    barely change over those steps. Every ``refresh``-th call (the first included) is the full
    Jacobian; in between, the baseline's columns (entries without an effect id) are held at
    the last full one and only the effect columns are replayed (a chord, or Shamanskii,
    method). The residuals stay exact, so a step that a stale column makes worse is refused
    by the trust region like any other; only the direction of the steps is approximate.
    """

    def __init__(self, prob: _Problem, refresh: int, seed: Mapping[str, np.ndarray] | None = None):
        self.prob = prob
        self.refresh = max(int(refresh), 1)
        self.calls = 0
        self.held: dict[int, np.ndarray] | None = None
        self.base_cols = [j for j, (eid, _, _) in enumerate(prob.entries) if eid is None]
        if seed is not None:
            names = prob.names()
            cols = {j: seed.get(names[j]) for j in self.base_cols}
            if all(c is not None for c in cols.values()):
                self.held = cols  # type: ignore[assignment]
                self.calls = 1  # the seed stands for the first full Jacobian

    def __call__(self, z: np.ndarray) -> np.ndarray:
        full = self.held is None or self.calls % self.refresh == 0
        self.calls += 1
        if not full:
            return self.prob.jacobian(z, self.held)
        jac = self.prob.jacobian(z)
        n_rows = jac.shape[0] - self.prob._tail(self.prob.to_values(z)).size
        self.held = {j: jac[:n_rows, j].copy() for j in self.base_cols}
        return jac


class TwinFit:
    """Robust joint fit of the baseline twin (+ fitter-form ``effects``) to a case.

    Hyperparameters: ``effects`` (candidate ids added to the baseline), ``extended`` (those of
    them fitted with their second term, see :data:`EXTENSION_SPECS`), ``loss`` and ``f_scale``
    (robust loss of ``least_squares``, f_scale in noise units), ``max_nfev``, and
    ``gain_prior_rel_sd`` (relative SD of the sensor-gain prior at the device calibration),
    ``chord_refresh`` (0: the exact Jacobian every iteration; k: a :class:`ChordJacobian`
    refreshed every k-th call, for screens) with ``chord_seed`` (baseline columns standing for
    its first full Jacobian), ``ftol`` (None: :data:`FIT_FTOL`).
    After :meth:`fit`: ``params_`` (name → value, effect parameters as ``id.name``; per-run
    parameters as lists), ``uncertainty_`` (name → 1 SD from the Jacobian), ``cost_`` (robust
    cost, ½Σρ), ``chi2_`` (Σ r²), ``n_obs_``, ``n_params_``, ``bic_`` (2·cost + k·ln n),
    ``residuals_`` (per run, per channel, channel units), ``prediction_``, ``success_``.
    """

    def __init__(
        self,
        effects: Sequence[str] = (),
        *,
        extended: Sequence[str] = (),
        preset: str = "paper-fit",
        loss: str = "soft_l1",
        f_scale: float = 3.0,
        max_nfev: int = 60,
        gain_prior_rel_sd: float = 0.02,
        frozen: Sequence[str] = (),
        chord_refresh: int = 0,
        chord_seed: Mapping[str, np.ndarray] | None = None,
        ftol: float | None = None,
    ):
        self.ftol = ftol
        self.frozen = frozen
        self.chord_refresh = chord_refresh
        self.chord_seed = chord_seed
        self.effects = effects
        self.preset = preset
        self.extended = extended
        self.loss = loss
        self.f_scale = f_scale
        self.max_nfev = max_nfev
        self.gain_prior_rel_sd = gain_prior_rel_sd

    def fit(
        self,
        runs: Sequence[RunData],
        noise: Mapping[str, float],
        *,
        init: Mapping[str, float | Sequence[float]] | None = None,
        base_specs: Sequence[ParamSpec] | None = None,
    ) -> TwinFit:
        """Fit to ``runs`` with per-channel ``noise`` (channel units). ``init``: starting values
        by name (e.g. a previous fit's ``params_``) overriding the specs' starts."""
        specs, fixed = baseline_specs(runs, noise, self.preset)
        if base_specs is not None:
            specs = list(base_specs)
        specs, n_frozen, frozen_prior = self._freeze(specs, fixed, init or {}, len(runs))
        gain0 = float(np.median([r.sensor_gain_cal_counts_per_n for r in runs]))
        prob = _Problem(
            runs,
            specs,
            self.effects,
            noise,
            (gain0, self.gain_prior_rel_sd * gain0),
            self.extended,
            fixed,
        )
        sol = self._solve(prob, self._start(prob, init or {}), self.max_nfev)
        values = prob.to_values(sol.x)
        self.problem_ = prob
        self.success_ = bool(sol.success)
        self.nfev_ = int(sol.nfev)
        self.cost_ = float(sol.cost) + frozen_prior
        self.chi2_ = float(np.sum(sol.fun**2)) + 2.0 * frozen_prior
        self.n_obs_ = int(sol.fun.size - 1 - prob.prior_residuals(values).size)
        self.n_params_ = int(values.size) + n_frozen
        self.bic_ = 2.0 * self.cost_ + self.n_params_ * np.log(self.n_obs_)
        self.values_ = values
        self.names_ = prob.names()
        self.params_, self.uncertainty_ = self._tables(prob, sol, values)
        for k, v in prob.fixed.items():
            self.params_.setdefault(k, v.tolist() if isinstance(v, np.ndarray) else v)
            self.uncertainty_.setdefault(k, 0.0)
        self.fixed_ = dict(prob.fixed)
        self.base_, self.terms_ = prob.unpack(values)
        self.prediction_ = prob.predict(values)
        self.residuals_ = prob.residual_blocks(values)
        return self

    def baseline_columns(self) -> dict[str, np.ndarray]:
        """The run rows of the Jacobian's baseline columns at this fit's optimum, by flat
        parameter name: the exact first Jacobian of a screen that adds an effect at its
        nested null (:class:`ChordJacobian`'s ``seed``)."""
        prob = self.problem_
        jac = prob.jacobian(prob.to_internal(self.values_))
        n_rows = jac.shape[0] - prob._tail(self.values_).size
        names = prob.names()
        return {
            names[j]: jac[:n_rows, j].copy()
            for j, (eid, _, _) in enumerate(prob.entries)
            if eid is None
        }

    def _solve(self, prob: _Problem, x0: np.ndarray, max_nfev: int):
        """``least_squares`` (TRF, this fit's loss) on ``prob`` from the values ``x0``, nudged
        inside the bounds."""
        lo, hi = prob.bounds()
        z0 = np.clip(prob.to_internal(x0), lo + 1e-12 * (hi - lo), hi - 1e-12 * (hi - lo))
        jac = (
            ChordJacobian(prob, self.chord_refresh, self.chord_seed)
            if self.chord_refresh
            else prob.jacobian
        )
        return least_squares(
            prob.residuals,
            z0,
            jac=jac,
            bounds=(lo, hi),
            loss=self.loss,
            f_scale=self.f_scale,
            x_scale="jac",
            max_nfev=max_nfev,
            method="trf",
            ftol=FIT_FTOL if self.ftol is None else self.ftol,
        )

    def _freeze(self, specs, fixed: dict, init: Mapping, n_runs: int):
        """Move the ``frozen`` baseline parameters to ``fixed`` at their ``init`` values:
        (free specs, number of frozen entries, ½Σ of their prior residuals²). They still
        count in the BIC's parameter number, and their priors in the cost, so a fit with
        them frozen compares with the full fit of the same model."""
        if not self.frozen:
            return list(specs), 0, 0.0
        keep, n_frozen, prior = [], 0, 0.0
        for s in specs:
            if s.name not in self.frozen:
                keep.append(s)
                continue
            v = init.get(s.name, s.init)
            if s.per_run:
                v = np.broadcast_to(np.asarray(v, float), (n_runs,)).copy()
                n_frozen += n_runs
            else:
                v = float(np.asarray(v, float).mean())
                n_frozen += 1
            fixed[s.name] = v
            if s.prior is not None:
                prior += 0.5 * float(np.sum(((np.asarray(v) - s.prior[0]) / s.prior[1]) ** 2))
        return keep, n_frozen, prior

    def _start(self, prob: _Problem, init: Mapping) -> np.ndarray:
        x0 = []
        for (_, s, i), name in zip(prob.entries, prob.names(), strict=True):
            key = name if i is None else name.rsplit("[", 1)[0]
            v = init.get(key, s.init)
            if i is not None and np.ndim(v) > 0:
                v = v[i] if i < len(v) else float(np.mean(v))
            x0.append(float(np.clip(v, s.low, s.high)))
        return np.array(x0)

    def _tables(self, prob: _Problem, sol, values: np.ndarray):
        jac = sol.jac
        # d(value)/d(internal): exp for log parameters
        dvdz = np.array(
            [v if s.log else 1.0 for (_, s, _), v in zip(prob.entries, values, strict=True)]
        )
        dof = max(sol.fun.size - values.size, 1)
        scale = max(2.0 * sol.cost / dof, 1e-12)
        try:
            cov_z = np.linalg.pinv(jac.T @ jac, rcond=1e-12) * scale
            sd = np.sqrt(np.clip(np.diag(cov_z), 0, None)) * np.abs(dvdz)
        except np.linalg.LinAlgError:
            sd = np.full(values.size, np.nan)
        params: dict = {}
        unc: dict = {}
        for (_, _, i), name, v, e in zip(prob.entries, prob.names(), values, sd, strict=True):
            if i is None:
                params[name] = float(v)
                unc[name] = float(e)
            else:
                key = name.rsplit("[", 1)[0]
                params.setdefault(key, []).append(float(v))
                unc.setdefault(key, []).append(float(e))
        return params, unc

    def held_out_cost(
        self,
        runs: Sequence[RunData],
        noise: Mapping[str, float],
        *,
        refit_per_run: bool = False,
    ) -> float:
        """Robust cost (½Σρ, same loss) of this fit's prediction on other ``runs``.

        Per-run parameters (stop delays) of unseen runs take the mean of the fitted ones. With
        ``refit_per_run`` the baseline's per-run nuisance parameters (encoder zero offset,
        start angle) are instead fitted to each unseen run with everything shared held at
        this fit's values, and their prior terms count: they belong to the run, not to the
        model under test (an effect whose gain rests on per-run contact shifts then fails).
        """
        params = {
            k: (float(np.mean(v)) if isinstance(v, list) else v) for k, v in self.params_.items()
        }
        base = {k: params[k] for k in BASELINE_PARAMETERS if k in params}
        terms = []
        for eid in self.effects:
            specs = effect_specs(eid, eid in self.extended)
            terms.append(EffectTerm(eid, {s.name: params[f"{eid}.{s.name}"] for s in specs}))
        prior = 0.0
        if refit_per_run:
            base, prior = self._refit_per_run(runs, noise, base, terms)
        pred = replay(runs, base, terms)
        total = 0.0
        f2 = self.f_scale**2
        for run, p in zip(runs, pred, strict=True):
            for ch in CHANNELS:
                r = run.observed()[ch] - p[ch]
                if ch == "sensor":
                    r = r - np.mean(r)
                z = (r / noise[ch]) ** 2 / f2
                total += 0.5 * f2 * float(np.sum(2.0 * (np.sqrt(1.0 + z) - 1.0)))
        return total + prior

    def _refit_per_run(self, runs, noise, base: dict, terms: list[EffectTerm]):
        """(baseline with the per-run nuisance fitted to ``runs``, ½Σ of their priors²)."""
        specs, fixed = baseline_specs(runs, noise, self.preset)
        per = [s for s in specs if s.per_run]
        if not per:
            return base, 0.0
        held = {k: v for k, v in base.items() if k not in {s.name for s in per}}
        gain = (held["sensor_gain_counts_per_n"], 1.0)
        prob = _Problem(runs, per, (), noise, gain, (), {**fixed, **held})
        prob.terms_fixed = list(terms)
        x0 = np.array([float(np.clip(s.init, s.low, s.high)) for _, s, _ in prob.entries])
        values = prob.to_values(self._solve(prob, x0, HELD_OUT_NUISANCE_NFEV).x)
        fitted, _ = prob.unpack(values)
        prior = 0.5 * float(np.sum(prob.prior_residuals(values) ** 2))
        return fitted, prior


def estimate_noise(
    residuals: Sequence[Mapping[str, np.ndarray]], *, white: bool = False, floors: bool = True
) -> tuple[dict[str, float], dict[str, float]]:
    """Per channel (pooled over runs): white-noise SD and AR(1) coefficient of the residuals.

    Uses differences, so a smooth misfit barely contributes: the lag-1 correlation of first
    differences gives φ (= 1 + 2·corr; −0.5 for white noise), and the robust variance of second
    differences gives σ² = var(Δ²r) / (2(1 − φ)(3 − φ)).
    """
    sigma, phi = {}, {}
    for ch in CHANNELS:
        series = [np.asarray(r[ch], float) for r in residuals if np.size(r[ch]) > 3]
        d2 = np.concatenate([np.diff(x, 2) for x in series])
        mad = float(np.median(np.abs(d2 - np.median(d2))))
        var2 = (1.4826 * mad) ** 2
        ph = 0.0 if white else _ar1_from_differences(series, block=50)
        s2 = var2 / (2.0 * (1.0 - ph) * (3.0 - ph))
        sigma[ch] = float(max(np.sqrt(s2), NOISE_FLOORS[ch] if floors else 0.0))
        phi[ch] = ph
    return sigma, phi


def _ar1_from_differences(series: Sequence[np.ndarray], block: int) -> float:
    """AR(1) φ = 1 + 2·corr(Δr_t, Δr_{t−1}), the median over blocks (robust to local misfit)."""
    vals = []
    for x in series:
        d = np.diff(x)
        for i in range(0, d.size - block, block):
            a, b = d[i + 1 : i + block], d[i : i + block - 1]
            if np.std(a) > 0 and np.std(b) > 0:
                vals.append(np.corrcoef(a, b)[0, 1])
    if not vals:
        return 0.0
    return float(np.clip(1.0 + 2.0 * np.median(vals), 0.0, 0.95))


def data_noise(runs: Sequence[RunData]) -> dict[str, float]:
    """Noise levels from the data alone (second differences, white), before any fit: the
    signal's own slope would bias the correlation of first differences."""
    sigma, _ = estimate_noise([run.observed() for run in runs], white=True)
    return sigma


def identifiability(fit: TwinFit) -> dict[str, dict]:
    """Which nuisance parameters the case pinned down (value, 1 SD, ``pinned`` and why).

    Rule: a parameter is pinned when its 1-SD interval (from the Jacobian) spans less than a
    tenth of its physical bounds (log-scaled ones: in log space) and it does not sit on a
    bound; a per-run encoder offset when the data shrink its prior SD by half or more. The
    current reading's scale is never separately identifiable: it enters only as k_t / scale.
    """
    specs = {s.name: s for eid, s, _ in fit.problem_.entries if eid is None}
    out: dict[str, dict] = {}
    for name in NUISANCE_PARAMETERS:
        if name in fit.fixed_:
            stated = name.startswith("servo_") and name != "servo_prefilter_s"
            out[name] = {
                "value": fit.fixed_[name],
                "sd": 0.0,
                "pinned": stated,
                "note": "stated by run.json" if stated else "fixed (a single run)",
            }
            continue
        s = specs[name]
        v = np.asarray(fit.params_[name], float)
        sd = np.asarray(fit.uncertainty_[name], float)
        if s.prior is not None:
            pinned = bool(np.all(sd <= 0.5 * s.prior[1]))
            note = "data constrain it" if pinned else f"set by its prior (SD {s.prior[1]:.3g})"
        else:
            if s.log:
                spread = float(np.max(sd / np.maximum(v, 1e-300)))
                width = float(np.log(s.high / s.low))
            else:
                spread, width = float(np.max(sd)), s.high - s.low
            at_bound = bool(np.any(np.isclose(v, s.low, rtol=1e-3, atol=1e-9)))
            at_bound |= bool(np.any(np.isclose(v, s.high, rtol=1e-3, atol=1e-9)))
            pinned = bool(np.isfinite(spread) and spread < 0.1 * width and not at_bound)
            note = (
                "at a bound"
                if at_bound
                else ("data constrain it" if pinned else "1 SD spans ≥ 10 % of its bounds")
            )
        out[name] = {
            "value": v.tolist() if v.ndim else float(v),
            "sd": sd.tolist() if sd.ndim else float(sd),
            "pinned": pinned,
            "note": note,
        }
    out["current_scale"] = {
        "value": 1.0,
        "sd": None,
        "pinned": False,
        "note": "not separately identifiable: the current reading's scale enters only as "
        "k_t / scale, so torque_constant_nm_per_a is the effective value",
    }
    return out
