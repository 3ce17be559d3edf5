"""FastAPI dependencies as ``Annotated`` aliases (full-stack-fastapi-template style).

``SessionDep`` — a SQLAlchemy session per request (closed afterwards; the repository commits);
``SettingsDep`` — the app's :class:`~app.settings.Settings`; ``JobsDep`` — the
:class:`~app.jobs.system.JobSystem`; ``CurrentUser`` — who is asking (authenticated and
role-checked by :mod:`app.web.auth` before any route runs).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Query, Request
from sqlalchemy.orm import Session

from app.jobs.system import JobSystem
from app.settings import Settings
from app.storage.repository import MAX_PAGE_SIZE
from app.web.runtime import WebRuntime


def get_runtime(request: Request) -> WebRuntime:
    """The app's :class:`WebRuntime`."""
    return request.app.state.runtime


def get_session(request: Request) -> Iterator[Session]:
    """One session per request."""
    with get_runtime(request).session_factory() as session:
        yield session


def get_settings_dep(request: Request) -> Settings:
    """The app's settings."""
    return get_runtime(request).settings


def get_jobs(request: Request) -> JobSystem:
    """The app's job system (queue)."""
    return get_runtime(request).jobs


@dataclass(frozen=True)
class User:
    """Who is asking (:class:`app.services.accounts.Principal`, as the routes see it)."""

    name: str
    role: str = "viewer"
    anonymous: bool = False


def get_current_user(request: Request) -> User:
    """The request's authenticated principal (:mod:`app.web.auth` has checked its role);
    anonymous only on a public route."""
    p = getattr(request.state, "principal", None)
    if p is None:
        return User(name="anonymous", anonymous=True)
    return User(name=p.name, role=p.role)


@dataclass(frozen=True)
class Pagination:
    """``limit`` (1–1000) and ``offset`` (≥ 0) query parameters of list endpoints."""

    limit: int
    offset: int


def get_pagination(
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE_SIZE, description="page size")] = 50,
    offset: Annotated[int, Query(ge=0, le=2**63 - 1, description="rows to skip")] = 0,
) -> Pagination:
    """Pagination query parameters."""
    return Pagination(limit=limit, offset=offset)


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
JobsDep = Annotated[JobSystem, Depends(get_jobs)]
CurrentUser = Annotated[User, Depends(get_current_user)]
PageDep = Annotated[Pagination, Depends(get_pagination)]
