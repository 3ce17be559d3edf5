"""One thread-pool hop per request for the routes' blocking work.

FastAPI runs a plain ``def`` endpoint in the thread pool and then, because the endpoint was
synchronous, validates its response model in the thread pool too: two hops, each ≈ 0.45 ms of
CPU on the 2-core machine (thread hand-off, GIL, anyio bookkeeping) — more than most routes'
own query. :class:`OneHopRoute` wraps a synchronous endpoint in a coroutine that runs the whole
endpoint in one hop; FastAPI then treats it as asynchronous and validates the response on the
event loop (pure CPU, no I/O). The endpoint's signature, with its annotations resolved in its
own module, is kept, so dependencies, parameters, the response model and the OpenAPI are as
before (``tests/test_web_routing.py``).
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool


def in_one_hop(endpoint: Callable[..., Any]) -> Callable[..., Any]:
    """``endpoint`` itself when it is a coroutine function, else a coroutine function that
    runs it in the thread pool (same signature, annotations resolved)."""
    if inspect.iscoroutinefunction(endpoint):
        return endpoint

    @functools.wraps(endpoint)
    async def hop(*args: Any, **kwargs: Any) -> Any:
        return await run_in_threadpool(endpoint, *args, **kwargs)

    # resolved here: FastAPI would otherwise look the string annotations up in this module
    hop.__signature__ = inspect.signature(endpoint, eval_str=True)  # type: ignore[attr-defined]
    return hop


class OneHopRoute(APIRoute):
    """An :class:`APIRoute` whose synchronous endpoint costs one thread-pool hop."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        super().__init__(path, in_one_hop(endpoint), **kwargs)


def one_hop_router(**kwargs: Any) -> APIRouter:
    """An :class:`APIRouter` of :class:`OneHopRoute` routes (the API modules' routers)."""
    return APIRouter(route_class=OneHopRoute, **kwargs)
