"""Health and version."""

from __future__ import annotations

from fastapi import Request
from sqlalchemy.engine import make_url

from app import __version__
from app.web.auth import principal_of
from app.web.deps import JobsDep, SettingsDep
from app.web.routing import one_hop_router
from app.web.schemas import HealthOut, MeOut

router = one_hop_router(tags=["meta"])


@router.get("/health", response_model=HealthOut)
def health(settings: SettingsDep, jobs: JobsDep) -> HealthOut:
    """Liveness: version, database backend and queue class."""
    return HealthOut(
        version=__version__,
        database=make_url(settings.database_url).get_backend_name(),
        queue=type(jobs.huey).__name__,
    )


@router.get("/me", response_model=MeOut)
def me(request: Request) -> MeOut:
    """The user and role this request acts as (401 without a credential)."""
    p = principal_of(request)
    assert p is not None  # the auth middleware answers 401 first
    return MeOut(name=p.name, role=p.role, via=p.via, token_id=p.token_id)
