"""``driftguard sweep``: probability of exceeding the body region's limit against drift rate,
with and without compensation, over varied surrogates and speeds (:mod:`app.analysis.sweep`).

Writes ``OUT/sweep.json`` (the spec, every point's p̂ with its 95 % Wilson interval, the largest
drift rate whose interval stays ≤ 1 %) and ``OUT/sweep.csv`` (one row per point), and prints
the table. In this process by default; ``--workers N`` splits every chunk of runs over N worker
processes on this machine (bit-identical to one process).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Annotated

import typer

POINT_COLUMNS = (
    "compensation",
    "drift_ma_s",
    "runs",
    "exceedances",
    "no_stop",
    "no_contact",
    "p_exceed",
    "ci95_low",
    "ci95_high",
    "peak_force_n_median",
    "peak_force_n_p99",
)


def _floats(text: str | None, name: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise typer.BadParameter(
            f"a comma-separated list of numbers, got {text!r}", param_hint=name
        ) from None


def sweep_command(
    out: Annotated[Path, typer.Option("--out", help="Folder for sweep.json and sweep.csv.")],
    spec_file: Annotated[
        Path | None, typer.Option("--spec", help="A JSON sweep spec (fields of SweepSpec).")
    ] = None,
    runs_per_point: Annotated[
        int | None, typer.Option("--runs-per-point", help="Runs per (drift, mode) point.")
    ] = None,
    drift: Annotated[
        str | None, typer.Option("--drift", help="Drift rates in mA/s, e.g. 0,30,60,120.")
    ] = None,
    compensation: Annotated[
        str | None,
        typer.Option("--compensation", help="Modes, comma-separated: none, drift-observer."),
    ] = None,
    speeds: Annotated[
        str | None, typer.Option("--speeds", help="Speeds in °/s each run draws from.")
    ] = None,
    region: Annotated[
        str | None, typer.Option("--region", help="ISO/TS 15066 body region id (its limit).")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="The sweep's seed.")] = None,
    workers: Annotated[
        int, typer.Option("--workers", help="Worker processes on this machine (1: none).")
    ] = 1,
    chunk_runs: Annotated[int, typer.Option("--chunk-runs", help="Runs per chunk.")] = 20_000,
    in_process: Annotated[
        bool,
        typer.Option(
            "--in-process", help="Run here even when DRIFTGUARD_QUEUE_URL names a Redis queue."
        ),
    ] = False,
    timeout_s: Annotated[
        float, typer.Option("--timeout-s", help="Through the queue: give up waiting after this.")
    ] = 3600.0,
) -> None:
    """Probability of exceeding the region's limit against drift rate, with and without
    compensation, with 95 % confidence bands. With DRIFTGUARD_QUEUE_URL on Redis the sweep is
    stored, split into chunk tasks that every `driftguard worker` sharing the queue and the
    database takes, and merged in the store (bit-identical to --in-process)."""
    from app.analysis.sweep import SweepSpec, run_sweep

    fields: dict = {}
    if spec_file is not None:
        try:
            fields = json.loads(spec_file.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise typer.BadParameter(
                f"cannot read {spec_file}: {exc}", param_hint="--spec"
            ) from None
        if not isinstance(fields, dict):
            raise typer.BadParameter("the spec must be a JSON object", param_hint="--spec")
    given = {
        "runs_per_point": runs_per_point,
        "drift_ma_s": _floats(drift, "--drift"),
        "compensation": None
        if compensation is None
        else tuple(c.strip() for c in compensation.split(",") if c.strip()),
        "speeds_deg_s": _floats(speeds, "--speeds"),
        "region": region,
        "seed": seed,
    }
    fields.update({k: v for k, v in given.items() if v is not None})
    try:
        spec = SweepSpec.from_dict(fields)
    except (TypeError, ValueError) as exc:
        raise typer.BadParameter(str(exc), param_hint="the sweep spec") from None
    if workers < 1:
        raise typer.BadParameter(f"must be ≥ 1, got {workers}", param_hint="--workers")
    if chunk_runs < 1:
        raise typer.BadParameter(f"must be ≥ 1, got {chunk_runs}", param_hint="--chunk-runs")
    t0 = time.perf_counter()
    queue = None if in_process else _redis_queue()
    if queue is not None:
        summary = _through_queue(spec, chunk_runs, timeout_s)
    elif workers > 1:
        from app.core.twin_pool import TwinPool

        with TwinPool(workers) as pool:
            summary, _ = run_sweep(spec, chunk_runs=chunk_runs, pool=pool)
    else:
        summary, _ = run_sweep(spec, chunk_runs=chunk_runs)
    summary["wall_s"] = time.perf_counter() - t0
    summary["workers"] = "queue" if queue is not None else workers
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "sweep.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2))
    tmp.replace(out / "sweep.json")
    with (out / "sweep.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=POINT_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(summary["points"])
    typer.echo(
        f"{spec.n_runs:,} runs in {summary['wall_s']:.1f} s; limit {summary['limit_n']:g} N "
        f"({spec.region})"
    )
    for p in summary["points"]:
        typer.echo(
            f"  {p['compensation']:>15} {p['drift_ma_s']:7.1f} mA/s  p = {p['p_exceed']:.4f} "
            f"[{p['ci95_low']:.4f}, {p['ci95_high']:.4f}]  ({p['exceedances']}/{p['runs']})"
        )
    for mode, d in summary["allowable_drift_ma_s_at_1pct"].items():
        text = "none of the tested rates" if d is None else f"{d:g} mA/s"
        if summary["allowable_is_lower_bound"][mode]:
            text = f"≥ {d:g} mA/s (the grid's top rate: a lower bound)"
        typer.echo(f"largest drift with P(exceed) ≤ 1 % at 95 % confidence, {mode}: {text}")


def _redis_queue() -> str | None:
    from app.settings import get_settings

    url = get_settings().queue_url
    return url if url and url.startswith(("redis://", "rediss://", "unix://")) else None


def _through_queue(spec, chunk_runs: int, timeout_s: float) -> dict:
    from app.jobs import sweeps
    from app.jobs.queue import make_huey
    from app.jobs.system import make_job_system
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory, upgrade_database

    settings = get_settings()
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        system = make_job_system(make_huey(settings), make_session_factory(engine))
        sweep_id = sweeps.submit(system, spec, chunk_runs=chunk_runs)
        typer.echo(f"sweep {sweep_id}: {spec.n_runs:,} runs queued in chunks of {chunk_runs:,}")
        info = sweeps.wait(system.session_factory, sweep_id, timeout_s=timeout_s)
    finally:
        engine.dispose()
    if info["status"] != "done":
        typer.echo(f"sweep {sweep_id} failed: {info['error']}", err=True)
        raise typer.Exit(1)
    return {**info["summary"], "sweep_id": sweep_id}


__all__ = ["sweep_command"]
