"""What a running web app holds: settings, engine, session factory and job system.

Built by :func:`make_runtime` inside :func:`app.web.app.create_app` (never at import) and
stored on ``app.state.runtime``; dependencies in :mod:`app.web.deps` read it from there.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import Engine, make_url
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import StaticPool

from app.jobs.queue import make_huey
from app.jobs.system import JobSystem, make_job_system
from app.settings import Settings
from app.storage.db import make_engine, make_session_factory


@dataclass(frozen=True)
class WebRuntime:
    """The app's long-lived objects (one per app instance)."""

    settings: Settings
    engine: Engine
    session_factory: sessionmaker[Session]
    jobs: JobSystem
    #: Sessions for the short reads the event loop makes itself (who a request is): one
    #: connection of its own, used only by the loop's thread, so a read there never waits for
    #: the routes' pool — which the loop itself refills when it closes their sessions (a
    #: shared pool deadlocks under load). None for an in-memory SQLite database (one per
    #: connection: the reads then go through the thread pool on ``session_factory``).
    loop_session_factory: sessionmaker[Session] | None = None

    def close(self) -> None:
        """Dispose of the engines' connections."""
        self.engine.dispose()
        if self.loop_session_factory is not None:
            self.loop_session_factory.kw["bind"].dispose()


def make_runtime(settings: Settings, *, immediate_queue: bool = False) -> WebRuntime:
    """Engine + sessions for ``settings.database_url`` and the job system on its queue."""
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    jobs = make_job_system(
        make_huey(settings, immediate=immediate_queue),
        factory,
        headline_mc_runs=settings.headline_mc_runs,
    )
    return WebRuntime(
        settings=settings,
        engine=engine,
        session_factory=factory,
        jobs=jobs,
        loop_session_factory=_loop_sessions(settings.database_url),
    )


def _loop_sessions(url: str) -> sessionmaker[Session] | None:
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        return make_session_factory(make_engine(parsed, poolclass=StaticPool))
    if parsed.database in (None, "", ":memory:") or parsed.query.get("mode") == "memory":
        return None
    engine = make_engine(parsed, poolclass=StaticPool, connect_args={"check_same_thread": False})
    return make_session_factory(engine)
