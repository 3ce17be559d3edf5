"""Server-rendered pages (Jinja2 + htmx): campaigns, runs, summaries, models, devices.

Every page route uses :class:`~app.web.pages.common.PageRoute`, so a missing record (or a
malformed id) answers an HTML 404 page instead of the API's problem+json. "One view, two
renders": a route that has a live part returns the full page, or only the fragment when htmx
asks (``HX-Request: true``); a polling fragment stops itself when its job is finished.
"""

from __future__ import annotations

from fastapi import APIRouter


def pages_router() -> APIRouter:
    """A fresh router with every HTML page (built per app, nothing shared)."""
    from app.web.pages import (
        account,
        campaigns,
        compare,
        devices,
        mismatch,
        models,
        notes,
        reports,
        runs,
        sweeps,
    )

    router = APIRouter(include_in_schema=False)
    for module in (
        account,
        campaigns,
        runs,
        models,
        devices,
        mismatch,
        notes,
        compare,
        reports,
        sweeps,
    ):
        router.include_router(module.router)
    return router


def install_pages(app, dependencies=()) -> None:
    """Include the pages on ``app`` (with ``dependencies``, e.g. the CSRF check) and register
    the template filters and globals they use."""
    from app.web.pages.common import install_filters

    install_filters(app.state.templates)
    app.include_router(pages_router(), dependencies=list(dependencies))
