"""Sweeps: how likely a breach of the body region's limit is at a drift rate, across the people,
surrogates and conditions a cell will meet — with and without compensation (issue 13, item 3).

A sweep is a grid of *points* (drift rate × compensation mode), each run ``runs_per_point``
times through the batched twin. Run ``r`` of every point draws the same surrogate and speed
(stiffness a ∈ [a_lo, a_hi] N, stiffening b ∈ [b_lo, b_hi] 1/m, lever arm r ∈ [r_lo, r_hi] m
uniform; speed uniform over ``speeds_deg_s``) and the same current-noise stream — common random
numbers, so the curve across drift rates moves with drift alone. Every run is a pure function
of ``(seed, point, r)``: a sweep split into chunks of runs (:func:`run_chunk`, in any order, on
any process or machine) and joined (:func:`merge`) is bit-identical to the whole sweep.

A run *exceeds* when its peak surrogate force passes the region's quasi-static limit, or when
its stop rule never fires (a stop that does not come is no protection). Each point gives the
fraction p̂ = k/n with a 95 % Wilson score interval. Compensation modes: ``none`` and
``drift-observer`` (:class:`~app.core.control.DriftObserver`, fitted to drift-free twin runs of
the sweep's own speeds). Units: drift rates in mA/s (the paper's), speeds in °/s at the edges,
SI inside.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..core.control import DriftObserver
from ..core.params import BASELINE_PRESETS, PlantParams
from ..core.twin import Conditions, simulate
from ..core.units import deg_to_rad, ma_per_s_to_a_per_s
from .iso15066 import DEFAULT_REGION, get_region

COMPENSATION_MODES = ("none", "drift-observer")
#: z of the two-sided 95 % Wilson interval.
Z_95 = 1.959963984540054


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep varies and how many runs each point gets (see the module docstring)."""

    drift_ma_s: tuple[float, ...] = (0.0, 15.0, 30.0, 45.0, 60.0, 90.0, 120.0, 180.0, 240.0)
    compensation: tuple[str, ...] = COMPENSATION_MODES
    runs_per_point: int = 1000
    #: the paper's speeds around its 4 °/s test; at 8 °/s the twin's gentle stop (0.5 rad/s²)
    #: brakes over ≈ 11 mm of the surrogate and every run exceeds 160 N without any drift
    speeds_deg_s: tuple[float, ...] = (2.0, 4.0, 6.0)
    stiffness_a_n: tuple[float, float] = (8.0, 14.0)
    stiffness_b_per_m: tuple[float, float] = (160.0, 230.0)
    lever_arm_m: tuple[float, float] = (0.55, 0.62)
    region: str = DEFAULT_REGION
    stop_threshold_a: float = 1.75
    duration_s: float = 6.0
    seed: int = 0
    preset: str = "paper-fit"
    notes: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        problems = _problems(self)
        if problems:
            raise ValueError("invalid sweep: " + "; ".join(problems))

    @property
    def points(self) -> list[tuple[float, str]]:
        """(drift rate mA/s, compensation mode) of every point, in run order."""
        return [(d, c) for c in self.compensation for d in self.drift_ma_s]

    @property
    def n_runs(self) -> int:
        return len(self.points) * self.runs_per_point

    @property
    def limit_n(self) -> float:
        return float(get_region(self.region).force_quasi_static_n)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SweepSpec:
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"invalid sweep: unknown field(s) {', '.join(unknown)}")
        tuples = {k: tuple(v) for k, v in d.items() if isinstance(v, list)}
        return cls(**{**d, **tuples})


#: Time after first contact a run needs to stop and brake (s): the stop comes ≈ 0.1–0.2 s after
#: contact and braking at 0.5 rad/s² from ≤ 6 °/s takes ≤ 0.2 s.
STOP_MARGIN_S = 1.0


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _numbers(v: Any) -> bool:
    return isinstance(v, (tuple, list)) and all(_is_number(x) for x in v)


def _problems(spec: SweepSpec) -> list[str]:
    """Every problem of ``spec``, each naming its field."""
    out: list[str] = []
    if not _numbers(spec.drift_ma_s) or not spec.drift_ma_s:
        out.append(f"drift_ma_s: a non-empty list of numbers (mA/s), got {spec.drift_ma_s!r}")
    elif any(not math.isfinite(d) or d < 0 for d in spec.drift_ma_s):
        out.append(f"drift_ma_s: rates must be finite and ≥ 0, got {spec.drift_ma_s}")
    if not isinstance(spec.compensation, (tuple, list)) or not spec.compensation:
        out.append(f"compensation: choose from {', '.join(COMPENSATION_MODES)}")
    else:
        bad = [c for c in spec.compensation if c not in COMPENSATION_MODES]
        if bad:
            out.append(f"compensation: {bad}; choose from {', '.join(COMPENSATION_MODES)}")
    if not isinstance(spec.runs_per_point, (int, np.integer)) or isinstance(
        spec.runs_per_point, bool
    ):
        out.append(f"runs_per_point: a whole number, got {spec.runs_per_point!r}")
    elif spec.runs_per_point < 1:
        out.append(f"runs_per_point must be ≥ 1, got {spec.runs_per_point}")
    speeds_ok = _numbers(spec.speeds_deg_s) and spec.speeds_deg_s
    if not speeds_ok or any(not 0 < v <= 30 for v in spec.speeds_deg_s):
        out.append(
            f"speeds_deg_s: a non-empty list, each in (0, 30] °/s, got {spec.speeds_deg_s!r}"
        )
        speeds_ok = False
    for name in ("stiffness_a_n", "stiffness_b_per_m", "lever_arm_m"):
        v = getattr(spec, name)
        if not _numbers(v) or len(v) != 2:
            out.append(f"{name}: a (low, high) pair of numbers, got {v!r}")
        elif not (0 < v[0] <= v[1] and math.isfinite(v[1])):
            out.append(f"{name}: need 0 < low ≤ high, finite, got ({v[0]}, {v[1]})")
    if not _is_number(spec.stop_threshold_a) or not 0 < spec.stop_threshold_a < math.inf:
        out.append(f"stop_threshold_a: a finite current > 0 A, got {spec.stop_threshold_a!r}")
    if not _is_number(spec.duration_s) or not 0 < spec.duration_s <= 600:
        out.append(f"duration_s: in (0, 600] s, got {spec.duration_s!r}")
    elif speeds_ok:
        reach_s = math.degrees(float(PlantParams().contact_angle_rad)) / min(spec.speeds_deg_s)
        if spec.duration_s < reach_s + STOP_MARGIN_S:
            out.append(
                f"duration_s: {spec.duration_s:g} s is too short — at "
                f"{min(spec.speeds_deg_s):g} °/s the surrogate is reached at {reach_s:.2f} s and "
                f"a run needs ≥ {reach_s + STOP_MARGIN_S:.2f} s to stop and brake"
            )
    if not isinstance(spec.seed, (int, np.integer)) or isinstance(spec.seed, bool) or spec.seed < 0:
        out.append(f"seed: a whole number ≥ 0, got {spec.seed!r}")
    if spec.preset not in BASELINE_PRESETS:
        out.append(f"preset: {spec.preset!r}; choose from {', '.join(BASELINE_PRESETS)}")
    try:
        get_region(spec.region)
    except ValueError as exc:
        out.append(f"region: {exc}")
    return out


def draws(spec: SweepSpec) -> dict[str, np.ndarray]:
    """The per-run draws shared by every point (length ``runs_per_point``), from the sweep's
    own generator: speed (rad/s), stiffness a (N), b (1/m), lever arm (m)."""
    rng = np.random.default_rng([int(spec.seed), 0x5EE9])
    n = spec.runs_per_point
    speeds = np.asarray(spec.speeds_deg_s, float)
    return {
        "speed_rad_s": deg_to_rad(speeds[rng.integers(0, len(speeds), n)]),
        "stiffness_a_n": rng.uniform(*spec.stiffness_a_n, n),
        "stiffness_b_per_m": rng.uniform(*spec.stiffness_b_per_m, n),
        "lever_arm_m": rng.uniform(*spec.lever_arm_m, n),
    }


def observer_for(spec: SweepSpec) -> DriftObserver:
    """The drift observer's free-motion model, fitted to drift-free twin runs at the sweep's
    speeds (the nominal plant of its preset), as a lab fits it to its calibration runs."""
    from ..campaigns import RunSpec, run_campaign
    from ..compensator import fit_drift_observer

    speeds = sorted(set(spec.speeds_deg_s)) or [4.0]
    if len(speeds) < 2:
        speeds = [speeds[0], speeds[0] * 1.5]
    runs = [RunSpec(v, 0.0, False, r) for v in speeds for r in range(2)]
    calib = run_campaign(runs, PlantParams.preset(spec.preset), seed=int(spec.seed) + 1)
    return fit_drift_observer(calib)


def run_chunk(
    spec: SweepSpec,
    start: int,
    stop: int,
    *,
    observer: DriftObserver | None = None,
    pool: Any = None,
) -> dict[str, np.ndarray]:
    """Runs ``start``…``stop − 1`` of the sweep (run j: point j // R, draw j % R): their peak
    force (N) and stop time (s, NaN: no stop). ``pool``: a
    :class:`~app.core.twin_pool.TwinPool` to split the chunk over its workers."""
    if not 0 <= start <= stop <= spec.n_runs:
        raise ValueError(f"chunk [{start}, {stop}) is outside the sweep's 0…{spec.n_runs} runs")
    j = np.arange(start, stop)
    if j.size == 0:
        return {"peak_force_n": np.zeros(0), "stop_time_s": np.zeros(0)}
    r = j % spec.runs_per_point
    pts = spec.points
    point = j // spec.runs_per_point
    drift = np.array([pts[p][0] for p in point])
    comp = np.array([pts[p][1] != "none" for p in point])
    if comp.any() and observer is None:
        observer = observer_for(spec)
    d = draws(spec)
    cond = Conditions(
        speed_rad_s=d["speed_rad_s"][r],
        drift_a_per_s=ma_per_s_to_a_per_s(drift),
        compensation=comp,
        stop_threshold_a=spec.stop_threshold_a,
        duration_s=spec.duration_s,
    )
    plant = PlantParams.preset(
        spec.preset,
        stiffness_a_n=d["stiffness_a_n"][r],
        stiffness_b_per_m=d["stiffness_b_per_m"][r],
        lever_arm_m=d["lever_arm_m"][r],
    )
    kw = {"observer": observer if comp.any() else None}
    if pool is not None:
        res = pool.simulate(plant, cond, seed=int(spec.seed), stream_ids=r.tolist(), **kw)
    else:
        res = simulate(plant, cond, seed=int(spec.seed), stream_ids=r.tolist(), record=False, **kw)
    return {"peak_force_n": res.peak_force_true_n, "stop_time_s": res.stop_time_s}


def merge(chunks: Sequence[tuple[int, dict[str, np.ndarray]]], n_runs: int) -> dict:
    """Join ``(start, chunk)`` pairs into the sweep's per-run arrays; every run exactly once."""
    peak = np.full(n_runs, np.nan)
    stop = np.full(n_runs, np.nan)
    seen = np.zeros(n_runs, int)
    for start, c in chunks:
        k = len(c["peak_force_n"])
        if len(c["stop_time_s"]) != k:
            raise ValueError(f"chunk at run {start}: peak and stop arrays differ in length")
        if not 0 <= start <= n_runs - k:
            raise ValueError(f"chunk at run {start} with {k} runs is outside the sweep's {n_runs}")
        peak[start : start + k] = c["peak_force_n"]
        stop[start : start + k] = c["stop_time_s"]
        seen[start : start + k] += 1
    if not np.all(seen == 1):
        missing, twice = int(np.sum(seen == 0)), int(np.sum(seen > 1))
        raise ValueError(
            f"chunks do not cover the sweep once: {missing} runs missing, {twice} twice"
        )
    return {"peak_force_n": peak, "stop_time_s": stop}


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (two-sided, z = 1.96 → 95 %)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(spec: SweepSpec, runs: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per point: runs, exceedances (force above the limit / no stop), p̂ and its 95 % Wilson
    interval, median and 99th-percentile peak force; per mode the largest drift rate whose
    interval's upper end stays ≤ 1 % below the first point that does not (None if even the
    smallest does not; a lower bound when it is the grid's top rate)."""
    limit = spec.limit_n
    peak, stop = runs["peak_force_n"], runs["stop_time_s"]
    no_stop = ~np.isfinite(stop)
    exceed = (peak > limit) | no_stop
    R = spec.runs_per_point
    points = []
    for p, (drift, mode) in enumerate(spec.points):
        s = slice(p * R, (p + 1) * R)
        k = int(exceed[s].sum())
        lo, hi = wilson_interval(k, R)
        points.append(
            {
                "drift_ma_s": drift,
                "compensation": mode,
                "runs": R,
                "exceedances": k,
                "no_stop": int(no_stop[s].sum()),
                "no_contact": int((peak[s] <= 0.0).sum()),
                "p_exceed": k / R,
                "ci95_low": lo,
                "ci95_high": hi,
                "peak_force_n_median": float(np.median(peak[s])),
                "peak_force_n_p99": float(np.percentile(peak[s], 99)),
            }
        )
    allowable = {}
    for mode in spec.compensation:
        ok = [
            q["drift_ma_s"] for q in points if q["compensation"] == mode and q["ci95_high"] <= 0.01
        ]
        first_bad = min(
            (
                q["drift_ma_s"]
                for q in points
                if q["compensation"] == mode and q["ci95_high"] > 0.01
            ),
            default=math.inf,
        )
        below = [d for d in ok if d < first_bad]
        allowable[mode] = max(below) if below else None
    top = max(spec.drift_ma_s)
    return {
        "format": "driftguard-sweep/1",
        "spec": spec.to_dict(),
        "limit_n": limit,
        "n_runs": spec.n_runs,
        "points": points,
        "allowable_drift_ma_s_at_1pct": allowable,
        # the grid's top rate passed: the true allowable drift is at least that (a lower bound)
        "allowable_is_lower_bound": {m: d == top for m, d in allowable.items()},
    }


def run_sweep(
    spec: SweepSpec, *, chunk_runs: int = 20_000, pool: Any = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The whole sweep in this process (chunks of ``chunk_runs``; over ``pool``'s workers if
    given): (summary, per-run arrays)."""
    if chunk_runs < 1:
        raise ValueError(f"chunk_runs must be ≥ 1, got {chunk_runs}")
    observer = observer_for(spec) if any(c != "none" for c in spec.compensation) else None
    starts = range(0, spec.n_runs, chunk_runs)
    chunks = [
        (a, run_chunk(spec, a, min(a + chunk_runs, spec.n_runs), observer=observer, pool=pool))
        for a in starts
    ]
    runs = merge(chunks, spec.n_runs)
    return summarise(spec, runs), runs


__all__ = [
    "COMPENSATION_MODES",
    "SweepSpec",
    "draws",
    "merge",
    "observer_for",
    "run_chunk",
    "run_sweep",
    "summarise",
    "wilson_interval",
]
