"""What a running web app holds: settings, engine, session factory and job system.

Built by :func:`make_runtime` inside :func:`app.web.app.create_app` (never at import) and
stored on ``app.state.runtime``; dependencies in :mod:`app.web.deps` read it from there.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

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

    def close(self) -> None:
        """Dispose of the engine's connections."""
        self.engine.dispose()


def make_runtime(settings: Settings, *, immediate_queue: bool = False) -> WebRuntime:
    """Engine + sessions for ``settings.database_url`` and the job system on its queue."""
    engine = make_engine(settings.database_url)
    factory = make_session_factory(engine)
    jobs = make_job_system(
        make_huey(settings, immediate=immediate_queue),
        factory,
        headline_mc_runs=settings.headline_mc_runs,
    )
    return WebRuntime(settings=settings, engine=engine, session_factory=factory, jobs=jobs)
