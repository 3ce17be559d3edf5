"""The controller shared by the batched twin and the real-time run executor.

Each 10 ms cycle: inject drift into the robot's current reading, median-filter it, check the
stop rule, and (with compensation) run the velocity network and the PID that corrects the speed
command. All state is batched over runs (arrays of shape ``(n_runs,)``); the real-time executor
uses ``n_runs = 1``.

Sign convention and form of the compensator (paper §2, Fig. 1):
    e      = v_pred − v_meas                        (rad/s; negative when the net says "slower")
    u      = Kp·e + Ki·∫e dt + Kd·de/dt             (rad/s)
    v_cmd  = clip(v_set + u, 0, v_max)              (rad/s)
The correction is built around the set speed, not around the measured speed: a command built on
a measured velocity of 0 at start would never move the robot (the paper's "initial fixed joint
velocity"). The PID engages after ``engage_after_s`` (the start ramp) and is frozen once the stop
command is latched. Anti-windup: the integrator does not integrate while the output is saturated
in the direction of the error (conditional integration), and is clamped to ±``integral_limit``.

Variant ``drift-observer`` (:class:`DriftObserver`, not the paper's structure): instead of the
NN + PID, compensated runs estimate the drift rate from the residual of the current reading
against the free-motion current model fitted on the calibration runs, and add the estimated drift
back to the reading before the median filter and the stop rule:
    r_k    = I_meas,k − (c0 + c1·v_meas,k)                 (A; −d·t_k in free motion)
    d̂     = −Σ r_k·t_k / Σ t_k²   over the observation window   (A/s; least squares through 0)
    I_corr = I_meas + d̂·t                                  (the filter and the stop rule use it)
The window opens at ``observe_after_s`` and closes for good when the smoothed innovation
``r_k + d̂·t_k`` exceeds ``freeze_above_a`` (contact raises the current) or at the stop command.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .filters import BatchedCausalMedian

STOP_SIGNALS = ("measured", "filtered")

VelocityPredictor = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""(t_s, q_rad, i_filt_a) → v_pred_rad_s, batched over runs (e.g. a NumpyMLP)."""


@dataclass(frozen=True)
class StopRule:
    """Stop when the chosen current signal exceeds ``threshold_a``.

    ``signal``: ``"measured"`` (the drifted reading) or ``"filtered"`` (its running median).
    Default ``measured``: it reproduces the paper (≈ 47 N, 8.5 mm); the filtered reading lags a
    ramp by 195 ms and drives the surrogate far past the paper's deformation (see README).
    """

    threshold_a: float = 1.75
    signal: str = "measured"
    median_window: int = 40

    def __post_init__(self):
        if self.signal not in STOP_SIGNALS:
            raise ValueError(f"stop signal must be one of {STOP_SIGNALS}, got {self.signal!r}")
        if self.median_window < 1:
            raise ValueError(f"median_window must be ≥ 1, got {self.median_window}")


@dataclass(frozen=True)
class PIDGains:
    """PID gains on the velocity error (rad/s in, rad/s out).

    ``kp`` dimensionless, ``ki`` in 1/s, ``kd`` in s; ``v_max_rad_s`` clamps the command;
    ``engage_after_s``: time from run start before the compensator acts;
    ``integral_limit_rad`` bounds the integral term's state (rad/s·s = rad).
    """

    kp: float = 0.6
    ki: float = 1.5
    kd: float = 0.0
    v_max_rad_s: float = 0.2
    engage_after_s: float = 1.0
    integral_limit_rad: float = 0.2


@dataclass(frozen=True)
class DriftObserver:
    """The ``drift-observer`` compensator variant (see the module docstring).

    ``free_current_a`` (c0, A) and ``free_current_a_s_per_rad`` (c1, A per rad/s): the current
    reading in free motion at velocity v, ``c0 + c1·v``, fitted on drift-free calibration runs.
    ``observe_after_s``: start of the observation window (after the start ramp);
    ``freeze_above_a``: the exponentially smoothed innovation (weight ``smoothing`` per cycle)
    above which contact is assumed and the estimate is frozen.
    """

    free_current_a: float
    free_current_a_s_per_rad: float
    observe_after_s: float = 1.0
    freeze_above_a: float = 0.04
    smoothing: float = 0.1

    NAME = "drift-observer"

    def __post_init__(self):
        if not 0.0 < self.smoothing <= 1.0:
            raise ValueError(f"smoothing must be in (0, 1], got {self.smoothing}")
        if self.freeze_above_a <= 0.0:
            raise ValueError(f"freeze_above_a must be > 0, got {self.freeze_above_a}")

    def to_dict(self) -> dict:
        return {
            "name": self.NAME,
            "free_current_a": float(self.free_current_a),
            "free_current_a_s_per_rad": float(self.free_current_a_s_per_rad),
            "observe_after_s": float(self.observe_after_s),
            "freeze_above_a": float(self.freeze_above_a),
            "smoothing": float(self.smoothing),
        }


class BatchedController:
    """Controller state for ``n_runs`` runs: filter, stop latch, PID.

    ``step`` is called once per robot cycle with that cycle's readings and returns the speed
    command (rad/s) and whether each run has latched a stop.
    """

    def __init__(
        self,
        n_runs: int,
        *,
        cycle_s: float,
        speed_set_rad_s: np.ndarray,
        drift_a_per_s: np.ndarray,
        compensation: np.ndarray,
        stop_threshold_a: np.ndarray,
        stop_on_filtered: np.ndarray,
        median_window: int,
        gains: PIDGains,
        predictor: VelocityPredictor | None,
        observer: DriftObserver | None = None,
        filter_all: bool = True,
    ):
        self.n_runs = n_runs
        #: False: the median filter runs only where its output is used (compensated runs and
        #: runs stopping on the filtered reading, until they stop); elsewhere
        #: ``current_filt_a`` is NaN. The twin's unrecorded sweeps set it; every decision is
        #: the same either way.
        self.filter_all = bool(filter_all)
        self.cycle_s = float(cycle_s)
        self.v_set = np.broadcast_to(np.asarray(speed_set_rad_s, float), (n_runs,)).copy()
        self.drift = np.broadcast_to(np.asarray(drift_a_per_s, float), (n_runs,)).copy()
        self.comp = np.broadcast_to(np.asarray(compensation, bool), (n_runs,)).copy()
        self.threshold = np.broadcast_to(np.asarray(stop_threshold_a, float), (n_runs,)).copy()
        self.on_filtered = np.broadcast_to(np.asarray(stop_on_filtered, bool), (n_runs,)).copy()
        self.observer = observer
        if self.comp.any() and predictor is None and observer is None:
            raise ValueError("compensation is on for some runs but no velocity predictor given")
        self.gains = gains
        self.predictor = predictor
        self.median = BatchedCausalMedian(n_runs, median_window)
        self.stopped = np.zeros(n_runs, bool)
        self.stop_time_s = np.full(n_runs, np.nan)
        self.integral = np.zeros(n_runs)
        self.prev_error = np.full(n_runs, np.nan)
        self.v_cmd = self.v_set.copy()
        # drift observer state (used only with ``observer``)
        self.drift_hat_a_s = np.zeros(n_runs)
        self.observer_frozen = np.zeros(n_runs, bool)
        self._obs_stt = np.zeros(n_runs)
        self._obs_srt = np.zeros(n_runs)
        self._obs_innov = np.zeros(n_runs)

    def step(self, t_s: float, q_rad: np.ndarray, qd_rad_s: np.ndarray, current_raw_a: np.ndarray):
        """One control cycle at time ``t_s`` (s since run start).

        Returns a dict with the cycle's ``current_meas_a`` (drifted reading),
        ``current_corrected_a`` (the reading the filter and stop rule see: the measured one, or
        with a :class:`DriftObserver` the drift-corrected one on compensated runs),
        ``current_filt_a``, ``v_pred_rad_s`` (NaN where the PID compensator is off),
        ``v_cmd_rad_s`` and ``stopped`` (latched stop).
        """
        meas = current_raw_a - self.drift * t_s
        corr = meas if self.observer is None else self._observe(t_s, meas, qd_rad_s)
        if self.filter_all:
            filt = self.median.update(corr)
        else:
            filt = self.median.update(corr, rows=(self.comp | self.on_filtered) & ~self.stopped)
        signal = np.where(self.on_filtered, filt, corr)
        newly = (~self.stopped) & (signal > self.threshold)
        self.stop_time_s = np.where(newly, t_s, self.stop_time_s)
        self.stopped |= newly

        v_pred = np.full(self.n_runs, np.nan)
        if self.observer is None and self.predictor is not None and self.comp.any():
            v_pred = np.where(
                self.comp, self.predictor(np.full(self.n_runs, t_s), q_rad, filt), np.nan
            )
            self._pid(t_s, v_pred, qd_rad_s)
        return {
            "current_meas_a": meas,
            "current_corrected_a": corr,
            "current_filt_a": filt,
            "v_pred_rad_s": v_pred,
            "v_cmd_rad_s": np.where(self.stopped, 0.0, self.v_cmd),
            "stopped": self.stopped.copy(),
        }

    def _observe(self, t_s: float, meas: np.ndarray, qd_rad_s: np.ndarray) -> np.ndarray:
        """Update the drift estimate of compensated runs; return their corrected reading."""
        o = self.observer
        assert o is not None
        active = self.comp & ~self.stopped & ~self.observer_frozen & (t_s >= o.observe_after_s)
        if active.any():
            r = meas - (o.free_current_a + o.free_current_a_s_per_rad * qd_rad_s)
            innov = r + self.drift_hat_a_s * t_s
            self._obs_innov = np.where(
                active, (1.0 - o.smoothing) * self._obs_innov + o.smoothing * innov, 0.0
            )
            contact = active & (self._obs_innov > o.freeze_above_a)
            self.observer_frozen |= contact
            take = active & ~contact
            self._obs_stt = self._obs_stt + np.where(take, t_s * t_s, 0.0)
            self._obs_srt = self._obs_srt + np.where(take, r * t_s, 0.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                est = np.where(self._obs_stt > 0, -self._obs_srt / self._obs_stt, 0.0)
            self.drift_hat_a_s = np.where(take, est, self.drift_hat_a_s)
        return np.where(self.comp, meas + self.drift_hat_a_s * t_s, meas)

    def _pid(self, t_s: float, v_pred: np.ndarray, qd_rad_s: np.ndarray) -> None:
        g = self.gains
        active = self.comp & ~self.stopped & (t_s >= g.engage_after_s)
        error = np.where(active, v_pred - qd_rad_s, 0.0)
        deriv = np.where(np.isnan(self.prev_error), 0.0, (error - self.prev_error) / self.cycle_s)
        unsat = self.v_set + g.kp * error + g.ki * self.integral + g.kd * deriv
        # conditional integration: freeze when saturated and the error pushes further out
        sat_hi = (unsat >= g.v_max_rad_s) & (error > 0)
        sat_lo = (unsat <= 0.0) & (error < 0)
        integrate = active & ~sat_hi & ~sat_lo
        self.integral = np.clip(
            self.integral + np.where(integrate, error * self.cycle_s, 0.0),
            -g.integral_limit_rad,
            g.integral_limit_rad,
        )
        u = g.kp * error + g.ki * self.integral + g.kd * deriv
        cmd = np.clip(self.v_set + u, 0.0, g.v_max_rad_s)
        self.v_cmd = np.where(active, cmd, np.where(self.stopped, self.v_cmd, self.v_set))
        self.prev_error = np.where(active, error, np.nan)
