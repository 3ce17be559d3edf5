"""Sweeps through the queue: a stored sweep split into chunk tasks that any number of
``driftguard worker`` processes, on any machine sharing the queue and the database, take; the
worker that stores the last chunk merges them into the sweep's summary.

Every run of a sweep is a pure function of ``(seed, point, r)`` (:mod:`app.analysis.sweep`) and
chunks are stored as the float64 bytes they were computed as, so the merged sweep equals the
in-process one bit for bit, whichever worker ran which chunk.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

from app.analysis.sweep import SweepSpec, merge, observer_for, run_chunk, summarise
from app.storage import sweeps as store

log = logging.getLogger(__name__)

#: Each worker process fits a sweep's drift observer once (it is deterministic in the spec).
_OBSERVERS: dict[str, Any] = {}


def submit(system: Any, spec: SweepSpec, *, chunk_runs: int = 20_000) -> int:
    """Store ``spec`` as a queued sweep and queue one task per chunk; returns its id."""
    if chunk_runs < 1:
        raise ValueError(f"chunk_runs must be ≥ 1, got {chunk_runs}")
    with system.session_factory() as s:
        sweep_id, starts = store.create_sweep(s, spec.to_dict(), spec.n_runs, chunk_runs)
    for a in starts:
        system.enqueue_sweep_chunk(sweep_id, a)
    return sweep_id


def _observer(spec: SweepSpec) -> Any:
    if all(c == "none" for c in spec.compensation):
        return None
    key = json.dumps([spec.seed, sorted(spec.speeds_deg_s), spec.preset])
    if key not in _OBSERVERS:
        _OBSERVERS[key] = observer_for(spec)
    return _OBSERVERS[key]


def run_chunk_task(system: Any, sweep_id: int, start: int) -> None:
    """Compute and store one chunk; merge the sweep when it was the last one."""
    with system.session_factory() as s:
        info = store.get_sweep(s, sweep_id)
    if info["status"] in ("failed", "done"):
        return
    spec = SweepSpec.from_dict(info["spec"])
    stop = min(int(start) + info["chunk_runs"], info["n_runs"])
    try:
        res = run_chunk(spec, int(start), stop, observer=_observer(spec))
        with system.session_factory() as s:
            last = store.put_chunk(s, sweep_id, start, res["peak_force_n"], res["stop_time_s"])
        if last:
            with system.session_factory() as s:
                if store.claim_merge(s, sweep_id):
                    runs = merge(store.load_chunks(s, sweep_id), spec.n_runs)
                    store.finish_sweep(s, sweep_id, summarise(spec, runs))
    except Exception as exc:  # the sweep says why; the task is not retried
        log.exception("sweep %s chunk %s failed", sweep_id, start)
        with system.session_factory() as s:
            store.fail_sweep(s, sweep_id, f"chunk at run {start}: {exc!r}", start)


def wait(
    session_factory: Any, sweep_id: int, *, timeout_s: float = 3600.0, poll_s: float = 0.5
) -> dict[str, Any]:
    """Poll the store until the sweep is done or failed (TimeoutError after ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while True:
        with session_factory() as s:
            info = store.get_sweep(s, sweep_id)
        if info["status"] in ("done", "failed"):
            return info
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"sweep {sweep_id} not finished after {timeout_s:g} s: {info['chunks']} chunks"
            )
        time.sleep(poll_s)


def per_run(session_factory: Any, sweep_id: int) -> dict[str, Any]:
    """The merged per-run arrays of a done sweep (from its stored chunks)."""
    with session_factory() as s:
        info = store.get_sweep(s, sweep_id)
        return merge(store.load_chunks(s, sweep_id), info["n_runs"])


__all__ = ["per_run", "run_chunk_task", "submit", "wait"]
