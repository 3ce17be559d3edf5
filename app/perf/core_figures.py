"""Figures of the domain core: the batched twin, the controller step, the velocity net's
cross-validated training and the mismatch analysis per case. Each returns ``{key: value, …}``
with optional ``"<key>.reference"`` (a dict beside the figure) and ``"<key>.note"``."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np


def _quick_net() -> Any:
    """A small trained velocity net (numpy inference) for compensated runs."""
    from app.nn.velocity_net import VelocityNet

    rng = np.random.default_rng(0)
    t = rng.uniform(0, 10, 2000)
    q = rng.uniform(0, 0.4, 2000)
    i = rng.uniform(0.5, 1.8, 2000)
    v = 0.07 * np.tanh(q / (t + 0.1)) + 0.01 * i
    return VelocityNet(max_iter=50, seed=0).fit(np.column_stack([t, q, i]), v).to_numpy()


def twin_throughput(work: Path, n_runs: int = 10_000, duration_s: float = 5.0) -> dict[str, Any]:
    """``n_runs`` runs of ``duration_s`` (half compensated, drifts 0–90 mA/s, stiffness
    varied) as one batch: on both cores (:class:`~app.core.twin_pool.TwinPool`, 2 workers,
    started and warmed before the clock) and in one process, in the same run; runs/s and
    run-steps/s (physics steps × runs / s)."""
    from app.core.params import PlantParams
    from app.core.twin import Conditions, simulate
    from app.core.twin_pool import TwinPool

    mlp = _quick_net()
    rng = np.random.default_rng(1)
    cond = Conditions.paper_units(
        np.full(n_runs, 4.0),
        rng.choice([0.0, 30.0, 60.0, 90.0], n_runs),
        compensation=rng.random(n_runs) < 0.5,
        duration_s=duration_s,
    )
    plant = PlantParams(stiffness_a_n=rng.uniform(9.0, 12.0, n_runs))
    warm = Conditions.paper_units(np.full(8, 4.0), np.zeros(8), duration_s=0.5)
    simulate(PlantParams(), warm, seed=0, predictor=mlp, record=False)  # imports, caches
    t0 = time.perf_counter()
    one = simulate(plant, cond, seed=0, predictor=mlp, record=False)
    wall_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    with TwinPool(2) as pool:
        pool.warm()
        start_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        both = pool.simulate(plant, cond, seed=0, predictor=mlp)
        wall = time.perf_counter() - t0
    same = all(
        np.array_equal(getattr(one, k), getattr(both, k), equal_nan=True)
        for k in ("stop_time_s", "final_force_true_n", "final_q_rad")
    )
    differ = int(np.sum(~np.isclose(one.final_force_true_n, both.final_force_true_n, 0, 0)))
    # the velocity net's BLAS product may differ in the last bit with batch size (TwinPool):
    # reported, not fatal
    steps = duration_s / cond.physics_dt_s
    return {
        "twin_runs_per_s": n_runs / wall,
        "twin_runs_per_s.reference": {
            "runs": n_runs,
            "run_s": duration_s,
            "wall_s": wall,
            "workers": 2,
            "pool_start_s": start_s,
            "bit_identical_to_one_process": same,
            "runs_differing_from_one_process": differ,
        },
        "twin_runs_per_s_one_process": n_runs / wall_one,
        "twin_run_steps_per_s": n_runs * steps / wall,
        "twin_10k_wall_s": wall * 10_000 / n_runs,
    }


def control_step(work: Path, n_steps: int = 20_000) -> dict[str, Any]:
    """One 100 Hz controller step of one run (filter, stop rule, net inference, PID) as the
    real-time executor calls it: p50 / p99 / p99.9 over ``n_steps`` steps (µs)."""
    from app.core.control import BatchedController, PIDGains

    mlp = _quick_net()
    ctrl = BatchedController(
        1,
        cycle_s=0.01,
        speed_set_rad_s=np.array([0.0698]),
        drift_a_per_s=np.array([0.09]),
        compensation=np.array([True]),
        stop_threshold_a=np.array([1.75]),
        stop_on_filtered=np.array([False]),
        median_window=40,
        gains=PIDGains(),
        predictor=mlp,
    )
    rng = np.random.default_rng(2)
    q, qd = np.zeros(1), np.array([0.0698])
    cur = 0.75 + 0.03 * rng.standard_normal(n_steps)
    times = np.empty(n_steps)
    for k in range(n_steps):
        t = 1.0 + (k % 300) * 0.01  # stays engaged and below the threshold
        i = np.array([cur[k]])
        t0 = time.perf_counter_ns()
        ctrl.step(t, q, qd, i)
        times[k] = (time.perf_counter_ns() - t0) * 1e-9
        ctrl.stopped[:] = False
    us = times * 1e6
    return {
        "control_step_p50_us": float(np.percentile(us, 50)),
        "control_step_p99_us": float(np.percentile(us, 99)),
        "control_step_p999_us": float(np.percentile(us, 99.9)),
    }


def net_training_cv(work: Path) -> dict[str, Any]:
    """Training the velocity net with 5-fold cross-validation on a paper-sized data set (12
    drift-free calibration runs at 2–8 °/s, simulated)."""
    from app.campaigns import RunSpec, run_campaign
    from app.compensator import train_velocity_net, training_data
    from app.core.params import PlantParams

    specs = [RunSpec(v, 0.0, False, r) for v in (2.0, 4.0, 6.0, 8.0) for r in range(3)]
    calib = run_campaign(specs, PlantParams(), seed=11, hold_s=7.0)
    t0 = time.perf_counter()
    _, cv, _ = train_velocity_net(calib, seed=0)
    wall = time.perf_counter() - t0
    n = int(training_data(calib)[0].shape[0])
    return {
        "net_cv5_wall_s": wall,
        "net_cv5_wall_s.reference": {"samples": n, "cv_r2": float(cv.r2)},
        "net_cv5_wall_s.note": "5-fold CV then the final fit, the paper's recipe",
    }


def mismatch_per_case(work: Path, n_cases: int = 2, seed: int = 20261223) -> dict[str, Any]:
    """Mean CPU seconds of the blind mismatch analysis over ``n_cases`` benchmark cases (one
    twin, one independent-simulator case; generated here, analysed one at a time)."""
    from app.mismatch import bench

    labels = bench.generate(n_cases, seed, work, signatures=False)
    names = [lab["case"] for lab in labels]
    results, _ = bench.run_blind(work, names, workers=1)
    cpu = [float(results[n]["cpu_seconds"]) for n in names]
    (work / "perf_cases.json").write_text(json.dumps({"cases": names, "cpu_s": cpu}))
    return {
        "mismatch_cpu_s_per_case": statistics.fmean(cpu),
        "mismatch_cpu_s_per_case.reference": {"cases": n_cases, "seed": seed, "max_s": max(cpu)},
        "mismatch_cpu_s_per_case.note": "2 cases only: `bench mismatch` gives the 200-case mean",
    }


def sweep_figures(work: Path, runs_per_point: int = 5556) -> dict[str, Any]:
    """``driftguard sweep``'s engine on ≈ 100,000 runs (9 drift rates × 2 modes × 5,556, 6 s
    each): in this process, then on 2 worker processes (started before the clock), checked
    equal run for run."""
    from app.analysis.sweep import SweepSpec, run_sweep
    from app.core.twin_pool import TwinPool

    spec = SweepSpec(runs_per_point=runs_per_point, seed=20261223)
    t0 = time.perf_counter()
    summary, one = run_sweep(spec)
    wall_one = time.perf_counter() - t0
    with TwinPool(2) as pool:
        pool.warm()
        t0 = time.perf_counter()
        _, two = run_sweep(spec, pool=pool)
        wall_two = time.perf_counter() - t0
    same = all(
        np.array_equal(one[k], two[k], equal_nan=True) for k in ("peak_force_n", "stop_time_s")
    )
    if not same:
        raise RuntimeError("the 2-worker sweep differs from the one-process sweep")
    work.mkdir(parents=True, exist_ok=True)
    (work / "sweep.json").write_text(json.dumps(summary, indent=1))
    d_star = summary["allowable_drift_ma_s_at_1pct"]
    return {
        "sweep_100k_s": wall_one * 100_000 / spec.n_runs,
        "sweep_100k_s.reference": {
            "runs": spec.n_runs,
            "run_s": spec.duration_s,
            "wall_s": wall_one,
            "allowable_none_ma_s": d_star["none"],
            "allowable_observer_ma_s": d_star["drift-observer"],
        },
        "sweep_100k_s.note": "one process; the drift observer's fit included",
        "sweep_two_worker_speedup": wall_one / wall_two,
        "sweep_two_worker_speedup.reference": {"wall_s": wall_two, "bit_identical": same},
        "sweep_two_worker_speedup.note": "2 worker processes on this machine (TwinPool); the "
        "split over `driftguard worker` processes on Redis is checked bit for bit "
        "(tests/test_sweep_queue.py), not timed here",
    }


def executor_vs_floor(work: Path) -> dict[str, Any]:
    """The real-time executor against its machine floor, read from ``benchmarks/bench_executor.py``
    's committed runs (``benchmarks/results/executor_vs_floor_{500,125}hz.json``: ≥ 5 min per
    rate, which the harness's 10 minutes cannot hold) — read, not measured in this run. The
    figure is the larger jitter p99 − floor p99 of the two rates (ms)."""
    results = Path(__file__).resolve().parents[2] / "benchmarks" / "results"
    rates = {}
    for hz in (500, 125):
        path = results / f"executor_vs_floor_{hz}hz.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: run benchmarks/bench_executor.py")
        rates[hz] = json.loads(path.read_text())["executor_vs_floor"]
    worst = max(r["jitter_p99_over_floor_ms"] for r in rates.values())
    ref = {
        f"{hz}hz_{k}": r[k]
        for hz, r in rates.items()
        for k in ("jitter_p99_over_floor_ms", "misses_per_min", "misses_without_floor_stalls")
    }
    return {
        "executor_jitter_p99_over_floor_ms": worst,
        "executor_jitter_p99_over_floor_ms.reference": ref,
        "executor_jitter_p99_over_floor_ms.note": "read from benchmarks/results/"
        "executor_vs_floor_*.json (bench_executor.py, 5 min per rate), not measured in this run",
    }


__all__ = [
    "control_step",
    "executor_vs_floor",
    "mismatch_per_case",
    "net_training_cv",
    "sweep_figures",
    "twin_throughput",
]
