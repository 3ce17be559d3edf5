"""Shared helpers of the HTML pages: the 404-aware route class, rendering, number formatting.

Numbers are formatted by the ``num`` filter (``{{ x|num(1, "N") }}`` → ``47.2 N``; missing or
non-finite values → an em dash), so every number a page shows carries its unit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Coroutine, Mapping
from typing import Any

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.routing import APIRoute
from fastapi.templating import Jinja2Templates

from app import __version__
from app.analysis.iso15066 import BODY_REGIONS, DEFAULT_REGION, LIMIT_TABLE, BodyRegion
from app.analysis.validity import verdict_label
from app.storage.errors import NotFoundError
from app.vocabulary import CHANNELS
from app.web.auth import install_template_globals

#: Rows per page of the HTML lists.
PAGE_SIZE = 20

#: Human-readable names of the stored channels (plot legends, CSV links): the vocabulary's.
CHANNEL_LABELS: dict[str, str] = {k: c.label for k, c in CHANNELS.items()}


class PageInputError(ValueError):
    """A page's query that cannot be followed (answered 422 with the message)."""


def query_id(name: str, text: str | None, what: str) -> int | None:
    """A page query's record id (``what``: "device", "campaign"), None when empty.

    Raises:
        PageInputError: not a positive integer, naming ``query.<name>``.
    """
    if not text:
        return None
    if not text.isdigit() or int(text) < 1:
        raise PageInputError(f"query.{name}: {text!r} is not a {what} id")
    return int(text)


def is_htmx(request: Request) -> bool:
    """Whether htmx sent the request (and wants a fragment)."""
    return request.headers.get("HX-Request") == "true"


def render(
    request: Request,
    template: str,
    context: Mapping[str, Any] | None = None,
    *,
    status_code: int = 200,
) -> HTMLResponse:
    """Render ``template`` with ``context`` (``request`` and ``nav`` are added)."""
    templates: Jinja2Templates = request.app.state.templates
    response = templates.TemplateResponse(
        request, template, {"version": __version__, **(context or {})}, status_code=status_code
    )
    response.headers["Vary"] = "HX-Request"
    return response


def not_found_page(request: Request, detail: str) -> HTMLResponse:
    """The HTML 404 page."""
    return render(request, "404.html", {"detail": detail}, status_code=404)


def see_other(url: str) -> RedirectResponse:
    """A 303 redirect (after a form POST)."""
    return RedirectResponse(url, status_code=303)


class PageRoute(APIRoute):
    """An APIRoute whose missing records and malformed path ids answer an HTML 404 page."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def page_handler(request: Request) -> Response:
            try:
                return await handler(request)
            except NotFoundError as exc:
                return not_found_page(request, str(exc))
            except RequestValidationError as exc:
                where = [str(e.get("loc", ("",))[0]) for e in exc.errors()]
                if "path" in where:
                    return not_found_page(request, f"no such page: {request.url.path}")
                detail = "; ".join(
                    f"{'.'.join(str(p) for p in e.get('loc', ()))}: {e.get('msg', '')}"
                    for e in exc.errors()
                )
                return render(request, "error.html", {"detail": detail}, status_code=422)

        return page_handler


# --- formatting ------------------------------------------------------------------------------


def finite(value: Any) -> bool:
    """Whether ``value`` is a finite number."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def num(value: Any, digits: int = 2, unit: str = "", signed: bool = False) -> str:
    """``value`` with ``digits`` decimals and its unit; em dash for missing / non-finite."""
    if not finite(value):
        return "—"
    text = f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"
    text = text.replace("-", "−")
    return f"{text} {unit}" if unit else text


def sci(value: Any, digits: int = 3, unit: str = "") -> str:
    """``value`` in scientific notation (e.g. fit slopes) with its unit."""
    if not finite(value):
        return "—"
    mantissa, exp = f"{value:.{digits}e}".split("e")
    text = f"{mantissa}×10{_superscript(int(exp))}".replace("-", "−")
    return f"{text} {unit}" if unit else text


def _superscript(n: int) -> str:
    table = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
    return str(n).translate(table)


def when(epoch_s: Any) -> str:
    """Epoch seconds as ``YYYY-MM-DD HH:MM:SS UTC``."""
    if not finite(epoch_s):
        return "—"
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(float(epoch_s)))


def clean(value: Any) -> Any:
    """JSON-safe copy: non-finite floats → None (for ``tojson`` in templates)."""
    if isinstance(value, Mapping):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return clean(value.item())
    return value


def region(region_id: str | None) -> BodyRegion:
    """The body region by id (the default region when unset or unknown)."""
    return BODY_REGIONS.get(region_id or DEFAULT_REGION) or BODY_REGIONS[DEFAULT_REGION]


STATUS_CLASSES = {
    "done": "ok",
    "pass": "ok",
    "failed": "bad",
    "fail": "bad",
    "invalid": "warn",
    "inconclusive": "warn",
    "interrupted": "bad",
    "cancelled": "muted",
    "cancelling": "warn",
    "created": "muted",
    "queued": "muted",
}


def status_class(status: Any) -> str:
    """CSS class of a status badge."""
    return STATUS_CLASSES.get(str(status), "active")


def install_filters(templates: Jinja2Templates) -> None:
    """Register the formatting filters and globals on the page templates."""
    env = templates.env
    env.filters.update(num=num, sci=sci, when=when, status_class=status_class, clean=clean)
    env.globals.update(
        channel_labels=CHANNEL_LABELS,
        body_regions=BODY_REGIONS,
        finite=finite,
        region=region,
        verdict_label=verdict_label,
        limit_table=LIMIT_TABLE,
    )
    install_template_globals(env)
