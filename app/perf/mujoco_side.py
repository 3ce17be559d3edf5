"""The twin's single-axis collision rebuilt in MuJoCo, as a user of MuJoCo would build it, to
time the batched twin against it in one process (issue 13, item 2).

The model (:func:`build_mjcf`, a small MJCF written here) is joint 1 of the paper's test: a
hinge about z with the twin's inertia J (kg·m²), viscous friction b as the joint's ``damping``
(N·m·s/rad) and Coulomb friction τ_c as its ``frictionloss`` (N·m); physics at the twin's 1 kHz.
The robot's velocity servo is the twin's reference model — first-order lag τ_v towards the
command, clipped to the acceleration limit, braking at a_stop after a stop — integrated each
physics step in Python and tracked by a stiff PD plus a computed-torque feed-forward of the
joint's own inertia and friction (J·a_ref + b·v_ref + τ_c·sign v_ref, as servo drives feed
friction forward) on three MuJoCo actuators (``position``, ``velocity``, ``motor``),
integrated by MuJoCo's semi-implicit Euler (an implicit integrator would damp the servo's
velocity term inside the step, and the actuator force read back would no longer be the torque
that moved the joint); the motor current the controller reads is the actuators' joint torque
÷ k_t, as on a real arm. The surrogate contact comes two ways:

* **A** — the twin's force law F = a·(e^{b·x} − 1) at indentation x = r·(q − q_c), applied each
  physics step through ``qfrc_applied`` (−r·F about the joint);
* **B** — MuJoCo's native soft contact: a sphere on the arm at lever arm r meets a fixed plane at
  the contact angle, ``condim`` 1, with ``solref``/``solimp`` fitted to the force law by
  :func:`fit_native_contact` (static force against penetration, least squares).

The 100 Hz controller is the twin's own :class:`~app.core.control.BatchedController` with one
run (median filter, stop rule), fed from MuJoCo's state every 10 physics steps, with the same
per-run current noise stream as the twin (``default_rng([seed, stream_id])``), so a MuJoCo run
and the twin run of the same stream see the same noise. One run at a time, as MuJoCo is used;
:func:`rollout_runs_per_s` times ``mujoco.rollout`` (open loop, B's model, the controls of a
looped run) as MuJoCo's own ceiling.

Needs the PyPI package ``mujoco`` (test extra); nothing in the product imports this module.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.core.control import BatchedController, PIDGains
from app.core.params import PlantParams

#: Servo closed-loop bandwidth (rad/s) and damping ratio of the PD that tracks the reference:
#: stiff enough that the hold force's tracking error is ≈ 0.3 % (r·F / k_p at 47 N).
SERVO_BANDWIDTH_RAD_S = 500.0
SERVO_DAMPING_RATIO = 1.0
#: Radius of the contact sphere on the arm in model B (m); the plane sits one radius ahead.
CAP_RADIUS_M = 0.02
#: Damping ratio of model B's contact reference dynamics (solref damping = 2·ζ·√k): light,
#: as the surrogate's force law is rate-independent; critical damping (ζ = 1) makes the
#: impact a damper and stops the run 0.14 s early at a fifth of the force.
NATIVE_DAMPING_RATIO = 0.01


@dataclass(frozen=True)
class RunSpec:
    """One collision run: set speed (rad/s), length (s), stop threshold (A), controller
    median window (samples), seed and noise stream."""

    speed_rad_s: float = math.radians(4.0)
    duration_s: float = 5.0
    stop_threshold_a: float = 1.75
    median_window: int = 40
    seed: int = 0
    stream_id: int = 0
    physics_dt_s: float = 0.001
    cycle_s: float = 0.01
    sensor_rate_hz: float = 250.0


def build_mjcf(
    plant: PlantParams,
    variant: str,
    *,
    dt_s: float = 0.001,
    solref: tuple[float, float] = (-1e5, -1e3),
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0),
) -> str:
    """MJCF of joint 1 and the surrogate for ``variant`` "A" (force law through
    ``qfrc_applied``, no contact geometry) or "B" (native soft contact with ``solref``,
    ``solimp``). ``plant`` holds scalars (one run's parameters)."""
    if variant not in ("A", "B"):
        raise ValueError(f"variant must be 'A' or 'B', got {variant!r}")
    j = float(plant.inertia_kg_m2)
    r = float(plant.lever_arm_m)
    kp = j * SERVO_BANDWIDTH_RAD_S**2
    kv = 2.0 * SERVO_DAMPING_RATIO * j * SERVO_BANDWIDTH_RAD_S
    qc = float(plant.contact_angle_rad)
    # J as a point mass at the cap (90 %) plus its own inertia (10 %): the body's centre of mass
    # sits at the contact point, so MuJoCo's constraint-mass approximation (body_invweight0)
    # there is the joint's, m_eff = J/r², and the soft contact's stiffness is well scaled
    m_cap = 0.9 * j / r**2
    i_cap = 0.1 * j
    cap = ""
    surface = ""
    if variant == "B":
        # the cap's centre at q_c is r·(cos q_c, sin q_c); it moves along t = (−sin, cos)
        c = np.array([r * math.cos(qc), r * math.sin(qc), 0.0])
        t = np.array([-math.sin(qc), math.cos(qc), 0.0])
        p = c + CAP_RADIUS_M * t
        n = -t
        cap = (
            f'<geom name="cap" type="sphere" size="{CAP_RADIUS_M}" pos="{r} 0 0" mass="0" '
            'contype="1" conaffinity="0" condim="1"/>'
        )
        sr = " ".join(f"{v:.10g}" for v in solref)
        si = " ".join(f"{v:.10g}" for v in solimp)
        surface = (
            f'<geom name="surrogate" type="plane" size="0.1 0.1 0.01" '
            f'pos="{p[0]:.10g} {p[1]:.10g} {p[2]:.10g}" zaxis="{n[0]:.10g} {n[1]:.10g} 0" '
            f'contype="0" conaffinity="1" condim="1" solref="{sr}" solimp="{si}"/>'
        )
    return f"""<mujoco model="driftguard-joint1-{variant}">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{dt_s:.10g}" gravity="0 0 0" integrator="Euler"/>
  <worldbody>
    {surface}
    <body name="arm">
      <joint name="j1" type="hinge" axis="0 0 1"
             damping="{float(plant.viscous_friction_nm_s_per_rad):.10g}"
             frictionloss="{float(plant.coulomb_friction_nm):.10g}"/>
      <inertial pos="{r:.10g} 0 0" mass="{m_cap:.10g}"
                diaginertia="{i_cap:.10g} {i_cap:.10g} {i_cap:.10g}"/>
      {cap}
    </body>
  </worldbody>
  <actuator>
    <position name="servo_p" joint="j1" kp="{kp:.10g}"/>
    <velocity name="servo_v" joint="j1" kv="{kv:.10g}"/>
    <motor name="servo_ff" joint="j1" gear="1"/>
  </actuator>
</mujoco>"""


class MujocoCollision:
    """One compiled model (A or B) that runs the collision one run at a time."""

    def __init__(self, plant: PlantParams | None = None, variant: str = "A", **contact: Any):
        import mujoco

        self.mujoco = mujoco
        self.plant = plant or PlantParams()
        self.variant = variant
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.plant, variant, **contact))
        self.data = mujoco.MjData(self.model)

    def run(self, spec: RunSpec, *, record_controls: bool = False) -> dict[str, Any]:
        """One closed-loop run: returns stop time (s), peak and final surrogate force (N),
        final joint angle (rad) and (``record_controls``) the actuator controls per step."""
        mj = self.mujoco
        p = self.plant
        m, d = self.model, self.data
        mj.mj_resetData(m, d)
        dt = spec.physics_dt_s
        per_cycle = round(spec.cycle_s / dt)
        per_sensor = round(1.0 / (spec.sensor_rate_hz * dt))
        n_steps = round(spec.duration_s / spec.cycle_s) * per_cycle
        n_cycles = n_steps // per_cycle
        g = np.random.default_rng([spec.seed, spec.stream_id])
        i_noise = float(p.current_noise_a) * g.standard_normal(n_cycles)
        ctrl = BatchedController(
            1,
            cycle_s=spec.cycle_s,
            speed_set_rad_s=np.array([spec.speed_rad_s]),
            drift_a_per_s=np.zeros(1),
            compensation=np.zeros(1, bool),
            stop_threshold_a=np.array([spec.stop_threshold_a]),
            stop_on_filtered=np.zeros(1, bool),
            median_window=spec.median_window,
            gains=PIDGains(),
            predictor=None,
        )
        j = float(p.inertia_kg_m2)
        r = float(p.lever_arm_m)
        qc = float(p.contact_angle_rad)
        fa = float(p.stiffness_a_n)
        fb = float(p.stiffness_b_per_m)
        kt = float(p.torque_constant_nm_per_a)
        tau_v = float(p.servo_time_constant_s)
        a_lim = float(p.servo_accel_limit_rad_s2)
        a_stop = float(p.stop_decel_rad_s2)
        b_visc = float(p.viscous_friction_nm_s_per_rad)
        tau_c = float(p.coulomb_friction_nm)
        law = self.variant == "A"
        qpos, qvel, ctrl_arr = d.qpos, d.qvel, d.ctrl
        qfrc, act_force = d.qfrc_applied, d.qfrc_actuator
        q_ref = v_ref = 0.0
        v_cmd = spec.speed_rad_s
        stopped = False
        peak = force = 0.0
        controls = np.zeros((n_steps, 3)) if record_controls else None
        qa = np.zeros(1)
        qda = np.zeros(1)
        ia = np.zeros(1)
        step = mj.mj_step
        for k in range(n_steps):
            q = qpos[0]
            x = r * (q - qc)
            force = fa * math.expm1(fb * x) if x > 0.0 else 0.0
            if law:
                qfrc[0] = -r * force
            if k % per_cycle == 0:
                qa[0] = q
                qda[0] = qvel[0]
                ia[0] = act_force[0] / kt + i_noise[k // per_cycle]
                out = ctrl.step(k * dt, qa, qda, ia)
                if not stopped:
                    v_cmd = float(out["v_cmd_rad_s"][0])
                    stopped = bool(ctrl.stopped[0])
            if k % per_sensor == 0:
                # B's force is MuJoCo's own contact force, not the force law at its angle
                sensed = force if law else self.contact_normal_force_n()
                if sensed > peak:
                    peak = sensed
            if stopped:
                a_ref = -math.copysign(min(a_stop, abs(v_ref) / dt), v_ref) if v_ref else 0.0
            else:
                a_ref = min(max((v_cmd - v_ref) / tau_v, -a_lim), a_lim)
            # the PD holds the joint on the reference's state at the start of the step; the
            # computed-torque feed-forward of the joint's own inertia and friction moves it
            v_next = v_ref + a_ref * dt
            ff = j * a_ref + b_visc * v_next + (math.copysign(tau_c, v_next) if v_next else 0.0)
            ctrl_arr[0] = q_ref
            ctrl_arr[1] = v_ref
            ctrl_arr[2] = ff
            if controls is not None:
                controls[k] = (q_ref, v_ref, ff)
            step(m, d)
            v_ref = v_next
            q_ref += v_ref * dt
        q = float(qpos[0])
        x = r * (q - qc)
        final = fa * math.expm1(fb * x) if x > 0.0 else 0.0
        if self.variant == "B":
            final = self.contact_normal_force_n()
        return {
            "stop_time_s": float(ctrl.stop_time_s[0]),
            "peak_force_n": peak,
            "final_force_n": final,
            "final_q_rad": q,
            "controls": controls,
        }

    def contact_normal_force_n(self) -> float:
        """Normal force (N) of the cap–surrogate contact now (B), 0 without contact."""
        mj = self.mujoco
        f = np.zeros(6)
        total = 0.0
        for i in range(self.data.ncon):
            mj.mj_contactForce(self.model, self.data, i, f)
            total += abs(f[0])
        return total


def static_native_force_n(
    plant: PlantParams,
    indentations_m: np.ndarray,
    solref: tuple[float, float],
    solimp: tuple[float, float, float, float, float],
    settle_steps: int = 400,
) -> tuple[np.ndarray, np.ndarray]:
    """Model B held by its servo at each commanded indentation until it settles: the actual
    penetration (m, from the contact's distance) and the contact's normal force (N)."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(build_mjcf(plant, "B", solref=solref, solimp=solimp))
    d = mujoco.MjData(m)
    r = float(plant.lever_arm_m)
    qc = float(plant.contact_angle_rad)
    pen = np.zeros(len(indentations_m))
    force = np.zeros(len(indentations_m))
    f6 = np.zeros(6)
    for i, x in enumerate(indentations_m):
        mujoco.mj_resetData(m, d)
        q = qc + float(x) / r
        d.qpos[0] = q
        d.ctrl[:] = (q, 0.0, 0.0)
        for _ in range(settle_steps):
            mujoco.mj_step(m, d)
        for c in range(d.ncon):
            mujoco.mj_contactForce(m, d, c, f6)
            force[i] += abs(f6[0])
            pen[i] = max(pen[i], -float(d.contact[c].dist))
    return pen, force


def fit_native_contact(
    plant: PlantParams | None = None, max_force_n: float = 70.0, n_points: int = 9
) -> dict[str, Any]:
    """Fit model B's ``solref`` (direct stiffness k, damping 2·ζ·√k with ζ
    :data:`NATIVE_DAMPING_RATIO`) and ``solimp`` (d_min, d_max, width, midpoint ½, power) to
    the force law F = a·(e^{b·x} − 1) over 0…``max_force_n``: least squares of the static
    force against the force law at the penetration MuJoCo settles to, at ``n_points``
    indentations. k sets the force's scale and the impedance d(x), rising with penetration,
    stiffens the contact; the start takes the static force as ≈ k·m_eff·d²/(1 − d)·x (1/m_eff:
    MuJoCo's ``body_invweight0`` at the cap), which is right to a factor ≈ 1.7 only. Returns
    the parameters and the fit's errors."""
    from scipy.optimize import least_squares

    p = plant or PlantParams()
    fa, fb = float(p.stiffness_a_n), float(p.stiffness_b_per_m)
    x_max = math.log1p(max_force_n / fa) / fb
    xs = np.linspace(x_max / n_points, x_max, n_points)
    import mujoco

    # MuJoCo's own constraint-mass approximation at the cap (translational inverse weight)
    m_eff = 1.0 / float(mujoco.MjModel.from_xml_string(build_mjcf(p, "B")).body_invweight0[1, 0])

    def unpack(z):
        k = math.exp(z[0])
        dmin = 0.05 + 0.9 / (1.0 + math.exp(-z[1]))
        dmax = 0.05 + 0.9499 / (1.0 + math.exp(-z[2]))
        width = math.exp(z[3])
        power = 1.0 + math.exp(z[4])
        return (-k, -2.0 * NATIVE_DAMPING_RATIO * math.sqrt(k)), (dmin, dmax, width, 0.5, power)

    def resid(z):
        solref, solimp = unpack(z)
        pen, f = static_native_force_n(p, xs, solref, solimp, settle_steps=300)
        law = fa * np.expm1(fb * pen)
        return (f - law) / (law + 1.0)

    # start: d from 0.6 to 0.9 over the range, k from the small-indentation stiffness a·b
    d0 = 0.6
    k0 = fa * fb * (1.0 - d0) / (m_eff * d0**2)
    z0 = np.array([math.log(k0), math.log((d0 - 0.05) / (0.95 - d0)), 1.5, math.log(x_max), 0.0])
    sol = least_squares(resid, z0, method="trf", diff_step=1e-3, max_nfev=200)
    solref, solimp = unpack(sol.x)
    pen, f = static_native_force_n(p, xs, solref, solimp)
    law = fa * np.expm1(fb * pen)
    rel = (f - law) / law
    return {
        "solref": solref,
        "solimp": solimp,
        "penetration_m": pen.tolist(),
        "force_law_n": law.tolist(),
        "native_force_n": f.tolist(),
        "max_rel_error": float(np.max(np.abs(rel))),
    }


def twin_runs(
    spec: RunSpec, n_runs: int, plant: PlantParams | None = None, pool: Any = None
) -> dict[str, Any]:
    """The batched twin on ``n_runs`` runs of ``spec`` (streams 0…n−1, no effects, no
    recording), in this process or split over ``pool`` (a
    :class:`~app.core.twin_pool.TwinPool`): wall time and per-run results."""
    from app.core.twin import Conditions, simulate

    cond = Conditions(
        speed_rad_s=np.full(n_runs, spec.speed_rad_s),
        stop_threshold_a=spec.stop_threshold_a,
        median_window=spec.median_window,
        duration_s=spec.duration_s,
        physics_dt_s=spec.physics_dt_s,
        cycle_s=spec.cycle_s,
        sensor_rate_hz=spec.sensor_rate_hz,
    )
    t0 = time.perf_counter()
    if pool is None:
        res = simulate(plant or PlantParams(), cond, seed=spec.seed, record=False)
    else:
        res = pool.simulate(plant or PlantParams(), cond, seed=spec.seed)
    wall = time.perf_counter() - t0
    return {
        "wall_s": wall,
        "runs_per_s": n_runs / wall,
        "stop_time_s": res.stop_time_s,
        "final_force_n": res.final_force_true_n,
        "peak_force_n": res.peak_force_true_n,
    }


def rollout_runs_per_s(
    model: Any, controls: np.ndarray, n_runs: int, threads: int
) -> dict[str, float]:
    """``mujoco.rollout`` of ``n_runs`` open-loop runs of ``controls`` (steps × 3) on
    ``threads`` threads: runs/s (MuJoCo's own ceiling: no Python between steps) and each
    run's final joint angle (rad)."""
    import mujoco
    from mujoco import rollout

    datas = [mujoco.MjData(model) for _ in range(threads)]
    d0 = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, d0, state0, spec)
    init = np.tile(state0, (n_runs, 1))
    ctrl = np.broadcast_to(controls, (n_runs, *controls.shape)).copy()
    rollout.rollout([model] * n_runs, datas, init, ctrl[:, :10])  # warm the pool
    t0 = time.perf_counter()
    state, _ = rollout.rollout([model] * n_runs, datas, init, ctrl)
    wall = time.perf_counter() - t0
    # the state layout starts (time, qpos, …): the joint angle after the last step
    return {"runs_per_s": n_runs / wall, "wall_s": wall, "final_q_rad": state[:, -1, 1].copy()}


def side_by_side(
    n_mujoco: int = 20, n_twin: int = 10_000, n_rollout: int = 40, spec: RunSpec | None = None
) -> dict[str, Any]:
    """Twin vs MuJoCo A and B looped (one run at a time) and ``mujoco.rollout`` (1 and 2
    threads) on the paper's 4 °/s run, 5 s, in this process; plus A's and B's steady-state
    (final) force against the twin's run on the same noise stream (%)."""
    spec = spec or RunSpec()
    plant = PlantParams()
    t0 = time.perf_counter()
    fit = fit_native_contact(plant)
    fit_s = time.perf_counter() - t0
    runners = {
        "A": MujocoCollision(plant, "A"),
        "B": MujocoCollision(plant, "B", solref=fit["solref"], solimp=fit["solimp"]),
    }
    from app.core.twin_pool import TwinPool

    twin_runs(RunSpec(duration_s=0.5), 8, plant)  # imports, caches
    one = twin_runs(spec, n_twin, plant)
    with TwinPool(2) as pool:
        pool.warm()
        twin = twin_runs(spec, n_twin, plant, pool=pool)
    out: dict[str, Any] = {
        "twin": {
            "runs": n_twin,
            "workers": 2,
            "runs_per_s": twin["runs_per_s"],
            "wall_s": twin["wall_s"],
            "one_process_runs_per_s": one["runs_per_s"],
        },
        "native_fit": {
            "solref": list(fit["solref"]),
            "solimp": list(fit["solimp"]),
            "max_rel_error": fit["max_rel_error"],
            "fit_s": fit_s,
        },
    }
    controls = None
    for name, sim in runners.items():
        sim.run(RunSpec(duration_s=0.2))  # warm
        finals, stops = [], []
        t0 = time.perf_counter()
        for i in range(n_mujoco):
            res = sim.run(
                RunSpec(**{**spec.__dict__, "stream_id": i}),
                record_controls=(name == "B" and i == 0),
            )
            finals.append(res["final_force_n"])
            stops.append(res["stop_time_s"])
            if res["controls"] is not None:
                controls = res["controls"]
        wall = time.perf_counter() - t0
        tw_final = twin["final_force_n"][:n_mujoco]
        err = 100.0 * (np.asarray(finals) - tw_final) / tw_final
        cycles_apart = np.rint(
            np.abs(np.asarray(stops) - twin["stop_time_s"][:n_mujoco]) / spec.cycle_s
        )
        out[name] = {
            "runs": n_mujoco,
            "runs_per_s": n_mujoco / wall,
            "ratio": twin["runs_per_s"] / (n_mujoco / wall),
            "runs_per_s_one_process_ratio": one["runs_per_s"] / (n_mujoco / wall),
            "final_force_n_mean": float(np.mean(finals)),
            "twin_final_force_n_mean": float(np.mean(tw_final)),
            "force_error_pct_median": float(np.median(err)),
            "force_error_pct_mean": float(np.mean(err)),
            "force_error_pct_max_abs": float(np.max(np.abs(err))),
            "runs_stopping_other_cycle": int(np.count_nonzero(cycles_apart)),
        }
    for threads in (1, 2):
        roll = rollout_runs_per_s(runners["B"].model, controls, n_rollout, threads)
        roll.pop("final_q_rad")
        out[f"rollout_{threads}"] = {
            **roll,
            "runs": n_rollout,
            "ratio": twin["runs_per_s"] / roll["runs_per_s"],
        }
    return out


def perf_figures(work: Any = None) -> dict[str, Any]:
    """The harness's MuJoCo figures (:mod:`app.perf`): twin ÷ MuJoCo looped (A and B), twin ÷
    ``mujoco.rollout`` on 1 and 2 threads, and A's and B's steady-state force against the
    twin's (median over runs of the per-run error, %)."""
    import mujoco

    sbs = side_by_side()
    ref = {
        "mujoco": mujoco.__version__,
        "twin_runs_per_s": sbs["twin"]["runs_per_s"],
        "twin_workers": 2,
        "twin_one_process_runs_per_s": sbs["twin"]["one_process_runs_per_s"],
    }
    a, b = sbs["A"], sbs["B"]
    return {
        "mujoco_looped_ratio": a["ratio"],
        "mujoco_looped_ratio.reference": {**ref, "mujoco_a_runs_per_s": a["runs_per_s"]},
        "mujoco_looped_ratio.note": "MuJoCo A (force law through qfrc_applied), one run at a "
        "time, the twin's controller in Python; same test: 4 °/s, 5 s, uncompensated; the twin "
        "on 2 workers",
        "mujoco_looped_ratio_one_process": a["runs_per_s_one_process_ratio"],
        "mujoco_native_looped_ratio": b["ratio"],
        "mujoco_native_looped_ratio.reference": {**ref, "mujoco_b_runs_per_s": b["runs_per_s"]},
        "mujoco_rollout_ratio": sbs["rollout_2"]["ratio"],
        "mujoco_rollout_ratio.reference": {
            **ref,
            "rollout_2_threads_runs_per_s": sbs["rollout_2"]["runs_per_s"],
            "rollout_1_thread_runs_per_s": sbs["rollout_1"]["runs_per_s"],
        },
        "mujoco_rollout_ratio.note": "open loop: model B replaying one looped run's controls",
        "mujoco_rollout_1thread_ratio": sbs["rollout_1"]["ratio"],
        "mujoco_force_error_pct": abs(a["force_error_pct_median"]),
        "mujoco_force_error_pct.reference": {
            "signed_median_pct": a["force_error_pct_median"],
            "mean_pct": a["force_error_pct_mean"],
            "max_abs_pct": a["force_error_pct_max_abs"],
            "runs": a["runs"],
            "runs_stopping_other_cycle": a["runs_stopping_other_cycle"],
            "twin_final_force_n_mean": a["twin_final_force_n_mean"],
        },
        "mujoco_force_error_pct.note": "|median| over runs of A's final force vs the twin run "
        "on the same noise stream; a run whose stop falls one cycle apart differs by ≈ 10 %",
        "mujoco_native_force_error_pct": abs(b["force_error_pct_median"]),
        "mujoco_native_force_error_pct.reference": {
            "signed_median_pct": b["force_error_pct_median"],
            "max_abs_pct": b["force_error_pct_max_abs"],
            "runs_stopping_other_cycle": b["runs_stopping_other_cycle"],
            **sbs["native_fit"],
        },
    }


__all__ = [
    "MujocoCollision",
    "RunSpec",
    "build_mjcf",
    "fit_native_contact",
    "perf_figures",
    "rollout_runs_per_s",
    "side_by_side",
    "static_native_force_n",
    "twin_runs",
]
