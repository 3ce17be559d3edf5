"""FastAPI dependencies as ``Annotated`` aliases (full-stack-fastapi-template style).

``SessionDep`` — a SQLAlchemy session per request (closed afterwards; the repository commits);
``SettingsDep`` — the app's :class:`~app.settings.Settings`; ``JobsDep`` — the
:class:`~app.jobs.system.JobSystem`; ``CurrentUser`` — who is asking (authenticated and
role-checked by :mod:`app.web.auth` before any route runs).

Every dependency here is ``async def``: none does blocking I/O (a session opens its database
connection only when a route's query runs, in the route's thread), and FastAPI runs a plain
``def`` dependency in the thread pool — a hop each, which under 50 concurrent clients cost more
than the queries themselves (``benchmarks/load_api.py``).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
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


async def get_session(request: Request) -> AsyncIterator[Session]:
    """One session per request (closed on the event loop afterwards: closing returns the
    connection to the pool with a rollback, which never waits on a lock)."""
    with request.app.state.runtime.session_factory() as session:
        yield session


async def get_settings_dep(request: Request) -> Settings:
    """The app's settings."""
    return request.app.state.runtime.settings


async def get_jobs(request: Request) -> JobSystem:
    """The app's job system (queue)."""
    return request.app.state.runtime.jobs


@dataclass(frozen=True)
class User:
    """Who is asking (:class:`app.services.accounts.Principal`, as the routes see it)."""

    name: str
    role: str = "viewer"
    anonymous: bool = False


async def get_current_user(request: Request) -> User:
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


async def get_pagination(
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
