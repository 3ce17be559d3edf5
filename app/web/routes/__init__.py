"""API routers, one per domain; :func:`api_router` gathers them under ``/api/v1``."""

from __future__ import annotations

from fastapi import APIRouter


def api_router() -> APIRouter:
    """A fresh router with every API route (built per app, nothing shared)."""
    from app.web.routes import (
        audit,
        bundles,
        campaigns,
        compare,
        devices,
        meta,
        mismatch,
        models,
        notes,
        reports,
        runs,
        series,
        sweeps,
    )

    router = APIRouter(prefix="/api/v1")
    for module in (
        meta,
        campaigns,
        runs,
        series,
        bundles,
        models,
        devices,
        reports,
        mismatch,
        audit,
        notes,
        compare,
        sweeps,
    ):
        router.include_router(module.router)
    return router
