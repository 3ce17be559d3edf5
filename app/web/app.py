"""The FastAPI app factory. Nothing is built at import time.

``create_app(settings)`` builds a :class:`~app.web.runtime.WebRuntime` (engine, sessions, job
system on the configured queue), installs the problem+json handlers, mounts ``/static`` and
``/vendor/plotly.min.js``, and includes the REST API under ``/api/v1`` (OpenAPI at
``/openapi.json``, its errors as problem+json; Swagger UI at ``/docs`` and ReDoc at ``/redoc``
from local files, so they work offline).
Pages (Jinja2 + htmx) go in their own routers under :mod:`app.web.pages` and use
``app.state.templates`` (a :class:`Jinja2Templates` on ``templates/``).

The database schema must exist (``driftguard db upgrade``; ``serve`` runs it at start).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import Depends, FastAPI
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from fastapi_offline import FastAPIOffline
from starlette.middleware.sessions import SessionMiddleware

from app import __version__
from app.jobs.queue import make_consumer
from app.jobs.recovery import recover_orphaned_runs
from app.settings import Settings, get_settings, session_secret
from app.web.auth import (
    SESSION_COOKIE,
    AuthMiddleware,
    LoginThrottle,
    TokenBucket,
    csrf_protect,
)
from app.web.openapi_problems import install_problem_openapi
from app.web.pages import install_pages
from app.web.problems import install_problem_handlers
from app.web.routes import api_router
from app.web.routes.assets import router as assets_router
from app.web.routes.assets import warm as warm_assets
from app.web.runtime import WebRuntime, make_runtime
from app.web.security import install_security

PROJECT_ROOT = Path(__file__).resolve().parents[2]
STATIC_DIR = PROJECT_ROOT / "static"
TEMPLATES_DIR = PROJECT_ROOT / "templates"


def _lifespan(runtime: WebRuntime, embedded_workers: int, recover: bool):
    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        consumer = None
        if recover:
            recover_orphaned_runs(runtime.jobs)
        if embedded_workers > 0:
            consumer = make_consumer(runtime.jobs.huey, workers=embedded_workers, embedded=True)
            consumer.start()
        try:
            yield
        finally:
            if consumer is not None:
                consumer.stop(graceful=True)
            runtime.close()

    return lifespan


def create_app(
    settings: Settings | None = None,
    *,
    immediate_queue: bool = False,
    embedded_workers: int = 0,
    recover_orphans: bool = False,
) -> FastAPI:
    """Build the web app.

    ``settings``: default :func:`get_settings` (environment). ``immediate_queue``: run tasks
    synchronously at enqueue (tests). ``embedded_workers``: start a huey consumer with this many
    worker threads for the app's lifetime (``driftguard serve``); 0 = a separate
    ``driftguard worker`` consumes the queue. ``recover_orphans``: at start-up, mark runs left
    ``running`` by a dead worker ``interrupted`` and release stale cell locks
    (:func:`app.jobs.recovery.recover_orphaned_runs`; only where no other worker runs).
    """
    settings = settings or get_settings()
    runtime = make_runtime(settings, immediate_queue=immediate_queue)
    # /docs and /redoc from the package's local Swagger UI / ReDoc files, not a CDN
    app = FastAPIOffline(
        title="DriftGuard",
        version=__version__,
        description="Collision-test validation of collaborative robots (ISO/TS 15066) with "
        "current-drift compensation: campaigns, runs, series, bundles, verdicts.",
        lifespan=_lifespan(runtime, embedded_workers, recover_orphans),
    )
    app.state.runtime = runtime
    app.state.templates = Jinja2Templates(directory=str(TEMPLATES_DIR))
    app.state.login_throttle = LoginThrottle(session_factory=runtime.session_factory)
    install_problem_handlers(app)
    install_problem_openapi(app)
    # inside out: the session cookie is read before the principal, both after the host and
    # origin checks (app.web.security)
    app.add_middleware(
        AuthMiddleware,
        session_factory=runtime.session_factory,
        write_limiter=TokenBucket(settings.write_rate_per_s, settings.write_burst),
        loop_session_factory=runtime.loop_session_factory,
    )
    app.add_middleware(
        SessionMiddleware,
        secret_key=session_secret(settings),
        session_cookie=SESSION_COOKIE,
        max_age=settings.session_max_age_s,
        same_site="lax",
        https_only=settings.cookie_secure,
    )
    install_security(app, settings.allowed_host_list)
    csrf = [Depends(csrf_protect)]
    app.include_router(api_router(), dependencies=csrf)
    app.include_router(assets_router)
    warm_assets()  # compress plotly.js in the background: the first chart page finds it ready
    install_pages(app, dependencies=csrf)
    app.mount("/static", StaticFiles(directory=str(STATIC_DIR), check_dir=False), name="static")
    return app


def create_web_app() -> FastAPI:
    """The app of one of several web processes (``driftguard serve --web-processes N``):
    settings from the environment, no queue consumer (the supervising process runs it)."""
    return create_app()
