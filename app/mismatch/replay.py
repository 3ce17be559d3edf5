"""Deterministic, vectorised replay of recorded runs with the baseline twin (+ fitter-form effects).

The twin's velocity servo is kinematic (the contact force does not enter q̈), and with the stop
command's time known from run.json (the replay honours it, it never re-triggers) the joint
motion has a closed form at the twin's 1 ms physics step:

- before the stop: servo towards the set speed, acceleration-limited then geometric — or, where
  the recording's ``controller.csv`` shows commands that differ from the set speed (the
  compensator, a driver clamp), towards each recorded command for its robot cycle;
- from the stop command: the last command holds until braking starts (after the stop latency,
  0 in the baseline), then constant deceleration a_stop to rest.

Position, indentation, force, current and sensor counts then follow on whole arrays, so one
replay of a case costs milliseconds. The formulas reproduce :func:`app.core.twin.simulate`
noise-free, sample for sample (tested), including the fitter forms of the library's effects.
A non-integer stop delay blends the two neighbouring 1 ms solutions, which keeps the fit smooth.
Each effect's part of the replay is its own ``replay_*`` hook
(:class:`~app.core.effects.LibraryEffect`), applied at its stage: the stop delay, the elastic
law (and link dynamics), the contact force, the joint torque, the current reading, the sensor
stream.

Channels (per run): ``current`` (raw joint-1 current, A, robot cycle), ``position`` (q, rad),
``velocity`` (q̇, rad/s), ``sensor`` (Δcounts from the unloaded baseline, sensor rate).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from ..bundles import RunBundle
from ..core.effects import CONTACT_ORDER, LIBRARY, REPLAY_STAGES
from ..core.geometry import contact_lever_arm_m, joint1_inertia_kg_m2, unmodelled_arm
from ..core.params import PlantParams
from ..core.physics import friction_torque_nm
from ..core.units import deg_to_rad

CHANNELS: tuple[str, ...] = ("current", "position", "velocity", "sensor")
CHANNEL_UNITS: Mapping[str, str] = {
    "current": "A",
    "position": "rad",
    "velocity": "rad/s",
    "sensor": "counts",
}
PHYSICS_DT_S = 1e-3


@dataclass
class RunData:
    """One recorded run as the replay needs it (SI, times from the run's first robot sample)."""

    name: str
    t_s: np.ndarray
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    current_a: np.ndarray
    sensor_t_s: np.ndarray
    sensor_counts: np.ndarray
    speed_rad_s: float
    drift_a_per_s: float
    stop_time_s: float | None
    lever_arm_m: float
    inertia_guess_kg_m2: float
    sensor_gain_cal_counts_per_n: float
    pose_deg: tuple[float, ...]
    meta: dict = field(default_factory=dict)
    # physics-grid bookkeeping
    n_steps: int = 0
    robot_k: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    sensor_k: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    #: recorded speed commands (rad/s) and the physics step each takes effect at; None when
    #: the commands are the set speed (or unknown)
    cmd_rad_s: np.ndarray | None = None
    cmd_k: np.ndarray | None = None

    @property
    def commands_unknown(self) -> bool:
        """A compensated run without recorded commands (replayed at the set speed)."""
        return bool(self.meta.get("compensation")) and not self.meta.get("has_commands")

    def observed(self) -> dict[str, np.ndarray]:
        return {
            "current": self.current_a,
            "position": self.q_rad,
            "velocity": self.qd_rad_s,
            "sensor": self.sensor_counts,
        }

    def times(self, channel: str) -> np.ndarray:
        return self.sensor_t_s if channel == "sensor" else self.t_s


def run_data_from_bundle(bundle: RunBundle, *, baseline_window_s: float = 0.5) -> RunData:
    """Extract joint 1 and the sensor from a ``driftguard-run/1`` bundle (a 6-joint UR10's:
    raises ValueError for another arm, :func:`unmodelled_arm`).

    The sensor's unloaded baseline is the median of the first ``baseline_window_s`` of Δcounts
    (before any contact; the bundles' approach lasts longer than that).
    """
    m = bundle.meta
    if (why := unmodelled_arm(m.n_joints)) is not None:
        raise ValueError(f"{bundle.name}: {why}")
    t0 = float(bundle.t_s[0])
    t = bundle.t_s - t0
    st = bundle.sensor_t_s - t0
    dc = bundle.delta_counts()
    base = float(np.median(dc[st <= st[0] + baseline_window_s]))
    slope = float(m.force_fit[0])
    gain = 1.0 / slope if slope != 0 else 1900.0
    n_steps = int(np.rint(t[-1] / PHYSICS_DT_S)) + 1
    robot_k = np.clip(np.rint(t / PHYSICS_DT_S).astype(int), 0, n_steps - 1)
    sensor_k = np.clip(np.rint(st / PHYSICS_DT_S).astype(int), 0, n_steps - 1)
    speed = float(deg_to_rad(m.speed_deg_s))
    stop = None if m.stop_time_s is None else float(m.stop_time_s) - t0
    cmd, cmd_k = _recorded_commands(bundle, t0, speed, stop, n_steps)
    return RunData(
        name=bundle.name,
        t_s=t,
        q_rad=bundle.q_rad(0).copy(),
        qd_rad_s=bundle.qd_rad_s(0).copy(),
        current_a=bundle.current_a(0).copy(),
        sensor_t_s=st,
        sensor_counts=dc - base,
        speed_rad_s=speed,
        drift_a_per_s=m.drift_ma_s / 1000.0,
        stop_time_s=stop,
        lever_arm_m=contact_lever_arm_m(tuple(m.pose_deg)),
        inertia_guess_kg_m2=joint1_inertia_kg_m2(tuple(m.pose_deg)),
        sensor_gain_cal_counts_per_n=gain,
        pose_deg=tuple(m.pose_deg),
        meta={
            "compensation": m.compensation,
            "stop_current_a": m.stop_current_a,
            "has_commands": bool(
                bundle.controller is not None and "v_cmd_deg_s" in bundle.controller
            ),
            "servo": _stated_servo(m.extra),
        },
        n_steps=n_steps,
        robot_k=robot_k,
        sensor_k=sensor_k,
        cmd_rad_s=cmd,
        cmd_k=cmd_k,
    )


def _stated_servo(extra: Mapping) -> dict[str, float]:
    """Servo values a run.json states (optional object ``"servo"`` with ``time_constant_s``,
    ``accel_limit_rad_s2`` and/or ``prefilter_s``), keyed as the baseline parameters."""
    servo = extra.get("servo") if isinstance(extra, Mapping) else None
    if not isinstance(servo, Mapping):
        return {}
    out = {}
    for key, name in (
        ("time_constant_s", "servo_time_constant_s"),
        ("accel_limit_rad_s2", "servo_accel_limit_rad_s2"),
        ("prefilter_s", "servo_prefilter_s"),
    ):
        v = servo.get(key)
        if isinstance(v, int | float) and np.isfinite(v) and (v > 0 or key == "prefilter_s"):
            out[name] = float(v)
    return out


def _recorded_commands(
    bundle: RunBundle, t0: float, speed_rad_s: float, stop_s: float | None, n_steps: int
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The controller's recorded speed commands before the stop, when they are not simply the
    set speed (compensation on, or a clamp): (rad/s, physics step of each)."""
    ctrl = bundle.controller
    if ctrl is None or "v_cmd_deg_s" not in ctrl or "timestamp" not in ctrl:
        return None, None
    t = np.asarray(ctrl["timestamp"], float) - t0
    v = np.asarray(deg_to_rad(np.asarray(ctrl["v_cmd_deg_s"], float)), float)
    before = t < (np.inf if stop_s is None else stop_s - 0.5 * PHYSICS_DT_S)
    if not before.any() or np.max(np.abs(v[before] - speed_rad_s)) <= 1e-12:
        return None, None
    k = np.clip(np.rint(t[before] / PHYSICS_DT_S).astype(int), 0, n_steps)
    return v[before], k


# --------------------------------------------------------------------------------------------
# kinematics (closed form of the twin's semi-implicit Euler servo)
# --------------------------------------------------------------------------------------------


def _servo(qd0: float, target: float, n: int, tau: float, accel: float, dt: float) -> np.ndarray:
    """q̇ at steps 0..n of the twin's servo towards ``target`` from ``qd0`` (n + 1 values)."""
    k = np.arange(n + 1, dtype=float)
    sign = 1.0 if target >= qd0 else -1.0
    gap0 = (target - qd0) * sign
    if gap0 >= tau * accel:
        n1 = int(np.floor((gap0 - tau * accel) / (accel * dt) + 1e-9)) + 1
    else:
        n1 = 0
    lin = qd0 + sign * k * accel * dt
    gap1 = gap0 - n1 * accel * dt
    geo = target - sign * gap1 * (1.0 - dt / tau) ** np.maximum(k - n1, 0.0)
    return np.where(k <= n1, lin, geo)


def _servo_track(v1: np.ndarray, qd0: float, tau: float, accel: float, dt: float) -> np.ndarray:
    """q̇ at steps 0..n of the servo q̇[k+1] = q̇[k] + dt·clip((v1[k] − q̇[k])/τ, ±a) for a
    target sequence ``v1`` (n values): linear stretches by ``lfilter``, the stretches where the
    acceleration limit binds step by step."""
    n = v1.size
    qd = np.empty(n + 1)
    qd[0] = qd0
    c = dt / tau
    k = 0
    while k < n:
        # linear (unclipped) solution from step k, valid until the limit would bind
        zi = np.array([(1.0 - c) * qd[k]])
        lin = lfilter([c], [1.0, -(1.0 - c)], v1[k:], zi=zi)[0]
        prev = np.concatenate(([qd[k]], lin[:-1]))
        bad = np.flatnonzero(np.abs(v1[k:] - prev) > tau * accel * (1.0 + 1e-12))
        if bad.size == 0:
            qd[k + 1 :] = lin
            break
        j = int(bad[0])
        qd[k + 1 : k + j + 1] = lin[:j]
        k += j
        # step through while it binds
        while k < n:
            g = (v1[k] - qd[k]) / tau
            if abs(g) <= accel:
                break
            qd[k + 1] = qd[k] + dt * (accel if g > 0 else -accel)
            k += 1
    return qd


def kinematics(
    run: RunData,
    *,
    stop_decel_rad_s2: float,
    stop_delay_s: float = 0.0,
    servo_time_constant_s: float | None = None,
    servo_accel_limit_rad_s2: float | None = None,
    servo_prefilter_s: float = 0.0,
    motion_lead_s: float = 0.0,
    q0_rad: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈ used by the current) at every physics step of ``run``.

    q̈ at step k is the value the twin uses there, i.e. the one computed at step k − 1.
    ``servo_prefilter_s`` (τ₁ ≥ 0): a first lag on the command before the twin's servo (a
    second-order servo; 0 is the twin's).
    """
    qd = velocity_profile(
        run,
        stop_decel_rad_s2=stop_decel_rad_s2,
        stop_delay_s=stop_delay_s,
        servo_time_constant_s=servo_time_constant_s,
        servo_accel_limit_rad_s2=servo_accel_limit_rad_s2,
        servo_prefilter_s=servo_prefilter_s,
        motion_lead_s=motion_lead_s,
    )
    return _integrate(qd, float(run.q_rad[0]) if q0_rad is None else q0_rad)


def velocity_profile(
    run: RunData,
    *,
    stop_decel_rad_s2: float,
    stop_delay_s: float = 0.0,
    servo_time_constant_s: float | None = None,
    servo_accel_limit_rad_s2: float | None = None,
    servo_prefilter_s: float = 0.0,
    motion_lead_s: float = 0.0,
    cache: dict | None = None,
    cache_key=None,
) -> np.ndarray:
    """q̇ at physics steps 0..n of ``run`` (n + 1 values; see :func:`kinematics`). With a
    ``cache``, the servo's part before braking is kept by (``cache_key``, braking step, servo
    parameters): a change of the stop deceleration alone recomputes only the braking ramp.
    ``motion_lead_s``: the servo runs this far ahead of the robot's stamps (s; > 0: the first
    command took effect before the first sample), linear between physics steps."""
    servo_time_constant_s, servo_accel_limit_rad_s2 = _servo_defaults(
        servo_time_constant_s, servo_accel_limit_rad_s2
    )
    servo = (servo_time_constant_s, servo_accel_limit_rad_s2, servo_prefilter_s, motion_lead_s)
    frac = stop_delay_s / PHYSICS_DT_S
    lo = int(np.floor(frac + 1e-9))
    w = frac - lo
    qd = _qd_profile(run, lo, stop_decel_rad_s2, *servo, cache=cache, cache_key=cache_key)
    if w > 1e-9 and run.stop_time_s is not None:
        qd_hi = _qd_profile(
            run, lo + 1, stop_decel_rad_s2, *servo, cache=cache, cache_key=cache_key
        )
        qd = (1.0 - w) * qd + w * qd_hi
    return qd


def _integrate(qd: np.ndarray, q0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈ used) from the q̇ profile at steps 0..n (semi-implicit Euler from q0). The
    joint is at rest before step 0, so q̈ used at step 0 is q̇[0]/dt (0 unless the servo leads
    the stamps, ``motion_lead_s``)."""
    dt = PHYSICS_DT_S
    q = q0 + dt * np.concatenate(([0.0], np.cumsum(qd[1:-1])))
    qdd_next = np.diff(qd) / dt
    qdd_used = np.concatenate(([qd[0] / dt], qdd_next[:-1]))
    return q, qd[:-1], qdd_used


def _servo_defaults(tau: float | None, accel: float | None) -> tuple[float, float]:
    """Servo lag and acceleration limit where neither ``base`` nor the caller gives them: the
    twin's (PlantParams) values. The analysis fits them (nuisance parameters, fit.py)."""
    d = PlantParams()
    return (
        float(d.servo_time_constant_s) if tau is None else tau,
        float(d.servo_accel_limit_rad_s2) if accel is None else accel,
    )


def _commanded(
    run: RunData, n: int, tau: float, accel: float, dt: float, tau1: float = 0.0
) -> np.ndarray:
    """q̇ at steps 0..n of the servo following the recorded commands (or the set speed);
    with a command prefilter ``tau1`` > 0 (s) the command first passes a first lag."""
    if tau1 > 0.0:
        return _commanded_prefiltered(run, n, tau, accel, dt, tau1)
    if run.cmd_rad_s is None or run.cmd_k is None:
        return _servo(0.0, run.speed_rad_s, n, tau, accel, dt)
    starts = np.asarray(run.cmd_k, int)
    targets = np.asarray(run.cmd_rad_s, float)
    keep = starts < n
    starts, targets = starts[keep], targets[keep]
    if starts.size == 0 or starts[0] != 0:  # before the first command: the set speed
        starts = np.concatenate(([0], starts))
        targets = np.concatenate(([run.speed_rad_s], targets))
    change = np.concatenate(([True], np.diff(targets) != 0))  # merge equal commands
    starts, targets = starts[change], targets[change]
    ends = np.concatenate((starts[1:], [n]))
    pieces = []
    qd = 0.0
    for k0, k1, target in zip(starts, ends, targets, strict=True):
        seg = _servo(qd, float(target), int(k1 - k0), tau, accel, dt)
        pieces.append(seg[:-1])
        qd = float(seg[-1])
    pieces.append(np.array([qd]))
    return np.concatenate(pieces)


def _command_steps(run: RunData, n: int) -> np.ndarray:
    """The speed command at each physics step 0..n−1 (rad/s)."""
    c = np.full(n, run.speed_rad_s)
    if run.cmd_rad_s is not None and run.cmd_k is not None:
        for k0, v in zip(np.asarray(run.cmd_k, int), np.asarray(run.cmd_rad_s, float), strict=True):
            if k0 < n:
                c[k0:] = v
    return c


def _commanded_prefiltered(
    run: RunData, n: int, tau: float, accel: float, dt: float, tau1: float
) -> np.ndarray:
    """:func:`_commanded` with the command through a first lag τ₁ (exact discretisation:
    v1[k] = c[k] + (v1[k−1] − c[k])·e^(−dt/τ₁), v1[−1] = 0) before the servo."""
    beta = float(np.exp(-dt / tau1))
    v1 = lfilter([1.0 - beta], [1.0, -beta], _command_steps(run, n))
    return _servo_track(v1, 0.0, tau, accel, dt)


def _led(run: RunData, n: int, tau, accel, dt, tau1, lead_s, cache, cache_key) -> np.ndarray:
    """:func:`_commanded` (steps 0..n) with the servo ``lead_s`` ahead of the stamps: the
    profiles ``m`` and ``m + 1`` whole steps ahead, linear between them."""

    def ahead(m: int) -> np.ndarray:
        def make() -> np.ndarray:
            if m >= 0:
                return _commanded(run, n + m, tau, accel, dt, tau1)[m:]
            return np.concatenate((np.zeros(-m), _commanded(run, n + m, tau, accel, dt, tau1)))

        return _cached(cache, ("servo", cache_key, n, m, tau, accel, tau1), make)

    frac = lead_s / dt
    lo = int(np.floor(frac + 1e-9))
    w = frac - lo
    out = ahead(lo)
    if w > 1e-9:
        out = (1.0 - w) * out + w * ahead(lo + 1)
    return out


def _qd_profile(
    run: RunData,
    delay_steps: int,
    a_stop: float,
    tau: float,
    accel: float,
    tau1: float = 0.0,
    lead_s: float = 0.0,
    *,
    cache: dict | None = None,
    cache_key=None,
):
    n = run.n_steps
    dt = PHYSICS_DT_S
    if run.stop_time_s is None or run.stop_time_s / dt >= n:
        return _led(run, n, tau, accel, dt, tau1, lead_s, cache, cache_key)
    ks = int(np.rint(run.stop_time_s / dt))
    kb = min(ks + delay_steps, n)
    # the last command holds until braking
    p1 = _led(run, kb, tau, accel, dt, tau1, lead_s, cache, cache_key)
    qd_b = p1[-1]
    j = np.arange(n - kb + 1, dtype=float)
    p3 = (
        np.maximum(qd_b - j * a_stop * dt, 0.0)
        if qd_b >= 0
        else np.minimum(qd_b + j * a_stop * dt, 0.0)
    )
    return np.concatenate((p1[:-1], p3))


# --------------------------------------------------------------------------------------------
# the replay model
# --------------------------------------------------------------------------------------------

#: Baseline parameters of a case: name → (unit, description). The physical ones are fitted
#: (or fixed by the preset, see :mod:`app.mismatch.fit`); the nuisance ones
#: (:data:`NUISANCE_PARAMETERS`) are what a recording does not state and the fit estimates too.
BASELINE_PARAMETERS: Mapping[str, tuple[str, str]] = {
    "inertia_kg_m2": ("kg·m²", "J about joint 1"),
    "coulomb_friction_nm": ("N·m", "Coulomb friction τ_c"),
    "viscous_friction_nm_s_per_rad": ("N·m·s/rad", "viscous friction b"),
    "identified_friction_scale": ("1", "scale of the identified UR10 sigmoid friction"),
    "torque_constant_nm_per_a": ("N·m/A", "torque constant k_t (effective: k_t / reading scale)"),
    "contact_angle_rad": ("rad", "joint-1 angle at first contact q_c"),
    "stiffness_a_n": ("N", "surrogate a in F = a(e^{bx} − 1)"),
    "stiffness_b_per_m": ("1/m", "surrogate b"),
    "sensor_gain_counts_per_n": ("counts/N", "sensor gain"),
    "stop_decel_rad_s2": ("rad/s²", "stop deceleration"),
    "current_offset_a": ("A", "constant offset of the current reading"),
    "servo_time_constant_s": ("s", "velocity servo lag τ_v (nuisance)"),
    "servo_accel_limit_rad_s2": ("rad/s²", "velocity servo acceleration limit (nuisance)"),
    "servo_prefilter_s": ("s", "velocity servo's second lag τ₁ on the command (nuisance)"),
    "clock_offset_s": ("s", "sensor clock behind the robot clock (nuisance)"),
    "encoder_offset_rad": ("rad", "per-run encoder zero offset (nuisance, one per run)"),
    "start_angle_offset_rad": (
        "rad",
        "per-run start angle minus the first recorded sample (nuisance, one per run)",
    ),
    "position_lag_s": (
        "s",
        "recorded position sampled this much before the replay's q (nuisance): q − lag·q̇; "
        "a continuous-time robot's position lags the twin's semi-implicit Euler by ≈ dt/2",
    ),
    "motion_lead_s": (
        "s",
        "the servo's motion runs this far ahead of the robot's stamps (nuisance; > 0: the "
        "first command took effect before the first sample, as a continuous-time robot's "
        "reading at a command's own stamp already shows its acceleration)",
    ),
}

#: The nuisance parameters among :data:`BASELINE_PARAMETERS`.
NUISANCE_PARAMETERS: tuple[str, ...] = (
    "servo_time_constant_s",
    "servo_accel_limit_rad_s2",
    "servo_prefilter_s",
    "clock_offset_s",
    "encoder_offset_rad",
    "start_angle_offset_rad",
    "position_lag_s",
    "motion_lead_s",
)

#: Values of the baseline parameters a replay falls back on when ``base`` omits them (the
#: twin's own assumptions: known servo, synchronous clocks, no encoder offset, no sigmoid term).
BASELINE_DEFAULTS: Mapping[str, float] = {
    "identified_friction_scale": 0.0,
    "servo_prefilter_s": 0.0,
    "clock_offset_s": 0.0,
    "encoder_offset_rad": 0.0,
    "start_angle_offset_rad": 0.0,
    "position_lag_s": 0.0,
    "motion_lead_s": 0.0,
}


@dataclass(frozen=True)
class EffectTerm:
    """A fitter-form effect in the replay: id and parameters (per-run values as arrays)."""

    effect_id: str
    params: Mapping[str, float | np.ndarray]


#: The effect ids :func:`replay` has physics for (every library effect: each has the replay
#: hook of its stage); any other id is refused (a term the replay skipped would make a
#: candidate fit as "no change" and look absent).
REPLAYED_EFFECTS = frozenset(LIBRARY)

#: Library ids by replay stage, in the order the replay applies them.
_BY_STAGE = {
    stage: tuple(
        k
        for k in (CONTACT_ORDER if stage in ("elastic", "contact") else LIBRARY)
        if LIBRARY[k].replay_stage == stage
    )
    for stage in REPLAY_STAGES
}


def _terms(eff, stage: str) -> list[str]:
    return [k for k in _BY_STAGE[stage] if k in eff]


def _key(eff, ids) -> tuple:
    return tuple((eid, tuple(sorted((k, float(v)) for k, v in eff[eid].items()))) for eid in ids)


def replay(
    runs: Sequence[RunData],
    base: Mapping[str, float],
    effects: Sequence[EffectTerm] = (),
    *,
    servo_time_constant_s: float | None = None,
    servo_accel_limit_rad_s2: float | None = None,
    cache: dict | None = None,
    only: Sequence[int] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Noise-free model channels for every run (see the module docstring); with ``only``
    (run indices) for those runs alone, in that order.

    The servo's time constant and acceleration limit come from ``base`` (fitted nuisance
    parameters) or the keywords, else the twin's defaults. ``cache`` (optional dict) keeps
    intermediate stages keyed by the parameters they depend on, so a finite-difference
    Jacobian recomputes only what a parameter changes.
    """
    base = {**BASELINE_DEFAULTS, **base}
    servo_time_constant_s, servo_accel_limit_rad_s2 = _servo_defaults(
        base.get("servo_time_constant_s")
        if servo_time_constant_s is None
        else servo_time_constant_s,
        base.get("servo_accel_limit_rad_s2")
        if servo_accel_limit_rad_s2 is None
        else servo_accel_limit_rad_s2,
    )
    unknown = sorted({e.effect_id for e in effects} - REPLAYED_EFFECTS)
    if unknown:
        raise ValueError(
            f"replay has no physics for effect(s) {', '.join(map(repr, unknown))} "
            f"(replayed: {', '.join(sorted(REPLAYED_EFFECTS))})"
        )
    eff = {e.effect_id: e.params for e in effects}
    out = []
    for i in range(len(runs)) if only is None else only:
        out.append(
            _replay_run(
                i, runs[i], base, eff, servo_time_constant_s, servo_accel_limit_rad_s2, cache
            )
        )
    return out


#: Entries a replay cache keeps (least recently used dropped first): 16 stages per 4-run
#: parameter vector, so a finite-difference Jacobian's columns reuse the base point's stages.
CACHE_SIZE = 1024


def _cached(cache, key, fn):
    if cache is None:
        return fn()
    if key in cache:
        val = cache.pop(key)
        cache[key] = val  # most recently used last
        return val
    while len(cache) >= CACHE_SIZE:
        del cache[next(iter(cache))]
    val = fn()
    cache[key] = val
    return val


def _per_run(value, i: int) -> float:
    a = np.asarray(value, float)
    return float(a) if a.ndim == 0 else float(a[i])


def _stop_delay(eff, i: int) -> float:
    ids = _terms(eff, "stop")
    if not ids:
        return 0.0
    return sum(LIBRARY[k].replay_stop_delay(eff[k], i) for k in ids)


def _replay_run(i, run, base, eff, tau_v, accel, cache):
    a_stop = base["stop_decel_rad_s2"]
    delay = _stop_delay(eff, i)
    tau1 = float(base["servo_prefilter_s"])
    lead = float(base["motion_lead_s"])
    q0 = float(run.q_rad[0]) + _per_run(base["start_angle_offset_rad"], i)
    qd_key = ("qd", i, a_stop, delay, tau_v, accel, tau1, lead)
    qd_full = _cached(
        cache,
        qd_key,
        lambda: velocity_profile(
            run,
            stop_decel_rad_s2=a_stop,
            stop_delay_s=delay,
            servo_time_constant_s=tau_v,
            servo_accel_limit_rad_s2=accel,
            servo_prefilter_s=tau1,
            motion_lead_s=lead,
            cache=cache,
            cache_key=i,
        ),
    )
    kin_key = ("kin", qd_key, q0)
    q, qd, qdd = _cached(cache, kin_key, lambda: _integrate(qd_full, q0))
    contact = _key(eff, [*_terms(eff, "elastic"), *_terms(eff, "contact")])
    q_contact = base["contact_angle_rad"] + _per_run(base["encoder_offset_rad"], i)
    f_key = (
        "force",
        kin_key,
        q_contact,
        base["stiffness_a_n"],
        base["stiffness_b_per_m"],
        contact,
    )
    link = None
    for eid in _terms(eff, "elastic"):
        # e.g. the link as a second mass on the gear spring: its dynamic deflection e (rad) and
        # acceleration ë, driven by the motor's q̈ (the static deflection is the elastic law's)
        link = _cached(
            cache,
            ("link", kin_key, base["inertia_kg_m2"], _key(eff, [eid])),
            lambda eid=eid: LIBRARY[eid].replay_link(
                qdd, base["inertia_kg_m2"], eff[eid], PHYSICS_DT_S
            ),
        )
        if link is not None:
            break
    q_link = q if link is None else q - link[0]
    force = _cached(cache, f_key, lambda: _contact_force(run, q_link, q_contact, base, eff))

    rk = run.robot_k
    qd_r = qd[rk]
    q_r = q[rk]
    torque_terms = _key(eff, _terms(eff, "torque"))
    t_key = (
        "torque",
        kin_key,
        base["coulomb_friction_nm"],
        base["viscous_friction_nm_s_per_rad"],
        base["identified_friction_scale"],
        torque_terms,
    )
    # a run starts at rest: its first stamp sees no friction, whatever acceleration a servo
    # that leads the stamps (motion_lead_s) has already begun there
    qd_f = qd_r
    if rk.size and rk[0] == 0 and qd_r[0] != 0.0:
        qd_f = qd_r.copy()
        qd_f[0] = 0.0
    torque = _cached(cache, t_key, lambda: _joint_torque(qd_f, q_r, base, eff))
    current = (base["inertia_kg_m2"] * qdd[rk] + torque + run.lever_arm_m * force[rk]) / base[
        "torque_constant_nm_per_a"
    ] + base["current_offset_a"]
    if link is not None:
        # the motor's torque carries the link's inertial lag: τ = J·q̈_m − J_l·ë + …
        _, edd_d, j_link = link
        current = current - j_link * edd_d[rk] / base["torque_constant_nm_per_a"]
    for eid in _terms(eff, "current"):
        current = LIBRARY[eid].replay_current(current, run.t_s, eff[eid])

    sensor_terms = _key(eff, _terms(eff, "sensor"))
    s_key = ("sensor", f_key, base["clock_offset_s"], sensor_terms)
    f_s = _cached(cache, s_key, lambda: _sensor_side(run, force, base["clock_offset_s"], eff))
    counts = base["sensor_gain_counts_per_n"] * f_s
    lag = base["position_lag_s"]
    return {
        "current": current,
        "position": q_r - lag * qd_r if lag else q_r,
        "velocity": qd_r,
        "sensor": counts,
        "force_n": force[run.sensor_k],
    }


def _joint_torque(qd_r, q_r, base, eff) -> np.ndarray:
    """Friction (baseline form) plus the joint-torque effects, at the robot samples (N·m)."""
    torque = friction_torque_nm(
        qd_r,
        base["coulomb_friction_nm"],
        base["viscous_friction_nm_s_per_rad"],
        base["identified_friction_scale"],
    )
    for eid in _terms(eff, "torque"):
        torque = LIBRARY[eid].replay_torque(torque, q_r, qd_r, eff[eid])
    return torque


def _sensor_side(run: RunData, force: np.ndarray, clock_offset_s: float, eff) -> np.ndarray:
    """The force the sensor reports at its samples (N): clock offset, then the sensor effects."""
    f_s = _sensor_force(run, force, clock_offset_s)
    for eid in _terms(eff, "sensor"):
        f_s = LIBRARY[eid].replay_sensor(f_s, run.sensor_t_s, eff[eid])
    return f_s


def _sensor_force(run: RunData, force: np.ndarray, clock_offset_s: float) -> np.ndarray:
    """The physics-grid force at the sensor's samples: the sample stamped t was taken at robot
    time t − clock offset (linear interpolation on the 1 ms grid; exact at grid points)."""
    if clock_offset_s == 0.0 and run.sensor_k.size and _on_grid(run):
        return force[run.sensor_k]
    grid = np.arange(force.size) * PHYSICS_DT_S
    return np.interp(run.sensor_t_s - clock_offset_s, grid, force)


def _on_grid(run: RunData) -> bool:
    """Whether every sensor timestamp lies on the 1 ms physics grid (twin recordings)."""
    cached = run.meta.get("_sensor_on_grid")
    if cached is None:
        cached = bool(
            np.max(np.abs(run.sensor_t_s - run.sensor_k * PHYSICS_DT_S), initial=0.0) < 1e-9
        )
        run.meta["_sensor_on_grid"] = cached
    return cached


def _contact_force(
    run: RunData, q: np.ndarray, q_contact: float, base: Mapping[str, float], eff
) -> np.ndarray:
    """The contact force (N) on the physics grid: the elastic law a·(e^{b·x} − 1) (or an
    ``elastic`` effect's), then the ``contact`` effects in :data:`CONTACT_ORDER`."""
    a, b = base["stiffness_a_n"], base["stiffness_b_per_m"]
    x = np.maximum(0.0, run.lever_arm_m * (q - q_contact))
    elastic = _terms(eff, "elastic")
    if elastic:
        f = LIBRARY[elastic[0]].replay_elastic(x, a, b, run.lever_arm_m, eff[elastic[0]])
    else:
        f = a * np.expm1(b * x)
    for eid in _terms(eff, "contact"):
        f = LIBRARY[eid].replay_contact(f, x, eff[eid], PHYSICS_DT_S)
    return f
