"""One unrecorded twin batch split across worker processes (both cores of a 2-core machine).

:func:`~app.core.twin.simulate` is numpy over runs in one thread; threads do not help (the
per-step Python holds the GIL: 2 threads measured slower than 1). :class:`TwinPool` keeps
worker processes, splits a batch's runs into interleaved shares, simulates each share in a worker
with its runs' own noise streams (``stream_ids`` = their indices in the whole batch, so every
run draws what it would draw in one call) and joins the per-run summaries. Without the velocity
net the joined result is bit-identical to the single call (``tests/test_twin_pool.py``); with it,
the net's BLAS matrix product can differ in the last bit with the number of rows it is given
(seen on 117 of 452,000 rows), which can move a run's stop by a cycle in rare cases.
A predictor that cannot be pickled (a lambda) runs the batch in this process.

Only unrecorded batches without effects are split (sweeps keep summaries, not streams);
anything else runs in this process.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import pickle
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from .params import PlantParams
from .recording import BatchResult
from .twin import Conditions, simulate


def take_runs(obj: Any, idx: np.ndarray, n_runs: int) -> Any:
    """A copy of a per-run dataclass (:class:`~app.core.params.PlantParams`,
    :class:`~app.core.twin.Conditions`) keeping runs ``idx``: every field that is an array
    over the ``n_runs`` runs is indexed, scalars and batch-wide fields are kept."""
    values = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if np.ndim(v) == 1 and np.size(v) == n_runs:
            v = np.asarray(v)[idx]
        values[f.name] = v
    return type(obj)(**values)


def _share(args: tuple) -> dict[str, np.ndarray]:
    plant, conditions, seed, ids, kwargs = args
    res = simulate(plant, conditions, seed=seed, record=False, stream_ids=ids, **kwargs)
    return {
        "stop_time_s": res.stop_time_s,
        "peak_force_true_n": res.peak_force_true_n,
        "final_force_true_n": res.final_force_true_n,
        "final_q_rad": res.final_q_rad,
        "t_s": res.t_s,
        "sensor_t_s": res.sensor_t_s,
        "calibration": res.calibration,
    }


class TwinPool:
    """``workers`` processes (default: the CPUs this process may use) that share batches.

    ``min_runs_per_worker``: a batch smaller than that per worker runs in this process (a
    share's fixed cost is ≈ 10 ms). Use as a context manager or call :meth:`close`.
    """

    def __init__(self, workers: int | None = None, *, min_runs_per_worker: int = 256):
        if workers is None:
            cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
            workers = len(cpus) if cpus else (os.cpu_count() or 1)
        self.workers = int(workers)
        if self.workers < 1:
            raise ValueError(f"workers must be ≥ 1, got {self.workers}")
        self.min_runs_per_worker = int(min_runs_per_worker)
        # forkserver: workers start from a clean process, never a fork of a threaded server
        ctx = multiprocessing.get_context("forkserver")
        self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx)

    def __enter__(self) -> TwinPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._pool.shutdown(cancel_futures=True)

    def warm(self) -> None:
        """Start every worker and import the twin there (the first batch then pays nothing)."""
        small = Conditions(speed_rad_s=0.07, duration_s=0.05)
        list(self._pool.map(_share, [(PlantParams(), small, 0, [0], {})] * self.workers))

    def simulate(
        self,
        plant: Any,
        conditions: Conditions,
        *,
        seed: int,
        stream_ids: Sequence[int] | None = None,
        **kwargs: Any,
    ) -> BatchResult:
        """:func:`~app.core.twin.simulate` with ``record=False``, split over the workers.
        ``kwargs`` (gains, predictor, observer, calibration) go to every share; ``effects``,
        ``record=True``, a small batch or arguments that cannot be pickled run in this process
        (recorded as asked)."""
        n = conditions.n_runs()
        ids = np.arange(n) if stream_ids is None else np.asarray(list(stream_ids), dtype=object)
        if len(ids) != n:
            raise ValueError(f"stream_ids has {len(ids)} entries for {n} runs")
        k = min(self.workers, n // max(1, self.min_runs_per_worker))
        record = bool(kwargs.pop("record", False))
        if kwargs.get("effects") or record or k < 2 or not _picklable(kwargs):
            return simulate(plant, conditions, seed=seed, record=record, stream_ids=ids, **kwargs)
        # interleaved shares (runs i, i + k, …): a batch ordered by condition (cheap runs first,
        # compensated ones after) still gives each worker the same mix
        shares = [np.arange(i, n, k) for i in range(k)]
        jobs = [
            (take_runs(plant, s, n), take_runs(conditions, s, n), seed, ids[s].tolist(), kwargs)
            for s in shares
        ]
        parts = list(self._pool.map(_share, jobs))

        def cat(key: str) -> np.ndarray:
            out = np.empty(n, dtype=parts[0][key].dtype)
            for idx, part in zip(shares, parts, strict=True):
                out[idx] = part[key]
            return out

        return BatchResult(
            t_s=parts[0]["t_s"],
            sensor_t_s=parts[0]["sensor_t_s"],
            channels={},
            sensor_raw=None,
            force_true_n=None,
            peak_force_true_n=cat("peak_force_true_n"),
            final_force_true_n=cat("final_force_true_n"),
            conditions=conditions,
            plant=plant.broadcast(n),
            stop_time_s=cat("stop_time_s"),
            calibration=parts[0]["calibration"],
            final_q_rad=cat("final_q_rad"),
            effects=[],
            seed=seed,
        )


def _picklable(kwargs: dict[str, Any]) -> bool:
    """Whether the shares' arguments can go to a worker (a lambda predictor cannot: the batch
    then runs in this process)."""
    try:
        pickle.dumps(kwargs)
    except (pickle.PicklingError, TypeError, AttributeError):
        return False
    return True


__all__ = ["TwinPool", "take_runs"]
