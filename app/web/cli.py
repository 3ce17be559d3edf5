"""``serve``, ``worker`` and ``db upgrade`` commands (a Typer app the main CLI mounts).

Mount in ``app/cli.py`` with ``app.add_typer(web_cli, name=None)``-style registration, e.g.::

    from app.web.cli import register
    register(app)
"""

from __future__ import annotations

import logging
from typing import Annotated

import typer

cli = typer.Typer(help="Web service, queue worker and database.", no_args_is_help=True)
db_cli = typer.Typer(help="Database schema (Alembic).", no_args_is_help=True)
cli.add_typer(db_cli, name="db")


def _upgrade() -> str:
    from sqlalchemy.engine import make_url

    from app.settings import get_settings
    from app.storage.db import upgrade_database

    settings = get_settings()
    upgrade_database(settings.database_url)
    return make_url(settings.database_url).render_as_string(hide_password=True)


@db_cli.command("upgrade")
def db_upgrade() -> None:
    """Apply every Alembic migration to DRIFTGUARD_DATABASE_URL (or the default SQLite)."""
    typer.echo(f"database at head: {_upgrade()}")


def _ensure_sim_devices() -> None:
    from app.jobs.devices import ensure_sim_devices
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory

    engine = make_engine(get_settings().database_url)
    try:
        with make_session_factory(engine)() as session:
            ensure_sim_devices(session)
    finally:
        engine.dispose()


def _ensure_admin() -> None:
    """On a store without users, create ``admin`` and print its one-time password once."""
    from app.services.accounts import ensure_admin
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory

    settings = get_settings()
    engine = make_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session:
            generated = ensure_admin(session, settings.admin_password or None)
    finally:
        engine.dispose()
    if generated:
        bar = "=" * 72
        typer.echo(
            f"{bar}\nCreated user 'admin' (role admin). One-time password, shown only now:\n"
            f"    {generated}\nSign in at /login and set your own; add users with "
            f"'driftguard user add'.\n{bar}"
        )
    elif settings.admin_password:
        pass  # users exist: DRIFTGUARD_ADMIN_PASSWORD only provisions an empty store


@cli.command()
def serve(
    host: Annotated[str, typer.Option(help="Bind address.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8000,
    workers: Annotated[int, typer.Option(help="Embedded queue worker threads (0: none).")] = 2,
    web_processes: Annotated[
        int,
        typer.Option(
            min=1,
            max=64,
            help="Web server processes (uvicorn workers). With more than one, the queue worker "
            "threads run in the supervising process; the per-user write rate limit then "
            "counts per process (the sign-in throttle reads the audit log: shared).",
        ),
    ] = 1,
    recover: Annotated[
        bool,
        typer.Option(
            help="At start, mark runs left 'running' by a dead worker 'interrupted' and release "
            "stale cell locks (default with an embedded worker; turn off if separate "
            "'driftguard worker' processes share the database)."
        ),
    ] = True,
) -> None:
    """Run the web service with an embedded queue consumer and the simulated devices
    (runs ``db upgrade`` first)."""
    import uvicorn

    from app.settings import get_settings
    from app.web.app import create_app

    logging.basicConfig(level=logging.INFO)
    typer.echo(f"database at head: {_upgrade()}")
    _ensure_sim_devices()
    _ensure_admin()
    settings = get_settings()
    if host not in ("127.0.0.1", "localhost", "::1"):
        typer.echo(
            f"WARNING: serving on {host}:{port} beyond loopback over plain HTTP: passwords, "
            "session cookies and API tokens cross the network in clear. Put it behind a TLS "
            "reverse proxy (README) and set DRIFTGUARD_COOKIE_SECURE=1"
            + ("" if settings.cookie_secure else " (it is off now)")
            + ". Only these Host names are answered: "
            f"{', '.join(settings.allowed_host_list)} (DRIFTGUARD_ALLOWED_HOSTS).",
            err=True,
        )
    if web_processes == 1:
        app = create_app(embedded_workers=workers, recover_orphans=recover and workers > 0)
        uvicorn.run(app, host=host, port=port)
        return
    _serve_processes(host, port, web_processes, workers, recover)


def _serve_processes(host: str, port: int, processes: int, workers: int, recover: bool) -> None:
    """``processes`` uvicorn worker processes (each its own :func:`create_app`, no queue
    consumer) under uvicorn's supervisor, with the queue consumer's ``workers`` threads in
    this supervising process: one Python process is bound to one core by its GIL
    (``benchmarks/load_api.py``)."""
    import uvicorn

    from app.jobs.queue import make_consumer
    from app.jobs.recovery import recover_orphaned_runs
    from app.settings import get_settings
    from app.web.runtime import make_runtime

    runtime = make_runtime(get_settings())
    consumer = None
    try:
        if workers > 0:
            if recover:
                recover_orphaned_runs(runtime.jobs)
            consumer = make_consumer(runtime.jobs.huey, workers=workers, embedded=True)
            consumer.start()
        uvicorn.run(
            "app.web.app:create_web_app", factory=True, host=host, port=port, workers=processes
        )
    finally:
        if consumer is not None:
            consumer.stop(graceful=True)
        runtime.close()


@cli.command()
def worker(
    workers: Annotated[int, typer.Option(help="Worker processes/threads.")] = 2,
    worker_type: Annotated[str, typer.Option(help="'thread' or 'process'.")] = "process",
    recover: Annotated[
        bool,
        typer.Option(
            help="Before consuming, mark runs left 'running' by a dead worker 'interrupted' and "
            "release stale cell locks. Only when this is the only worker of the database."
        ),
    ] = False,
) -> None:
    """Run a queue consumer (needs DRIFTGUARD_QUEUE_URL shared with the web service)."""
    from app.jobs.queue import make_consumer, make_huey
    from app.jobs.system import make_job_system
    from app.settings import get_settings
    from app.storage.db import make_engine, make_session_factory

    logging.basicConfig(level=logging.INFO)
    settings = get_settings()
    engine = make_engine(settings.database_url)
    huey = make_huey(settings)
    system = make_job_system(
        huey, make_session_factory(engine), headline_mc_runs=settings.headline_mc_runs
    )
    if recover:
        from app.jobs.recovery import recover_orphaned_runs

        recovery = recover_orphaned_runs(system)
        typer.echo(
            f"recovered {len(recovery.interrupted_run_ids)} orphaned run(s), "
            f"released {len(recovery.released_locks)} cell lock(s)"
        )
    make_consumer(huey, workers=workers, worker_type=worker_type).run()


def register(app: typer.Typer) -> None:
    """Add ``serve``, ``worker`` and ``db`` to the main ``driftguard`` Typer app."""
    app.command("serve")(serve)
    app.command("worker")(worker)
    app.add_typer(db_cli, name="db")
