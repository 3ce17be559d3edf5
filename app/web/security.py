"""HTTP hardening of the web app: which Host headers it answers and the security headers.

- **Trusted hosts** (Starlette's ``TrustedHostMiddleware``): a request whose ``Host`` is not one
  of ``Settings.allowed_host_list`` is answered 400 — a page on another site that rebinds its
  DNS name to 127.0.0.1 cannot reach the cell's STOP button or API through the browser.
- **Same-origin writes** (:class:`OriginCheckMiddleware`): a POST, PUT, PATCH or DELETE whose
  ``Origin`` (or, without one, ``Referer``) names another site than the request's own ``Host``
  is refused with 403 before any route runs — a page elsewhere cannot submit the STOP, cancel
  or campaign forms, nor call the API from a visitor's browser. Browsers send ``Origin`` on
  every cross-site POST; rigs and ``curl`` send neither header and are not affected.
- **Security headers** on every response: a Content-Security-Policy with no inline or foreign
  script (``script-src 'self'``; the pages start their charts from JSON blocks,
  ``static/js/boot.js``), ``frame-ancestors 'none'`` and ``X-Frame-Options: DENY`` (the STOP
  page cannot be framed and clicked through), ``X-Content-Type-Options: nosniff``,
  ``Referrer-Policy: same-origin``. Styles may be inline (Plotly writes its own); images may be
  ``data:`` (Plotly's PNG export). The API docs (``/docs``, ``/redoc``) are FastAPI's pages,
  whose start-up script is inline: there, and only there, inline script and blob workers
  (ReDoc) are allowed.
"""

from __future__ import annotations

from collections.abc import Sequence
from urllib.parse import urlsplit

from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.web.problems import problem_response

PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; font-src 'self'; connect-src 'self'; object-src 'none'; "
    "base-uri 'self'; form-action 'self'; frame-ancestors 'none'"
)
DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; worker-src 'self' blob:; connect-src 'self'; object-src 'none'; "
    "base-uri 'self'; frame-ancestors 'none'"
)
DOCS_PATHS = ("/docs", "/redoc")

SECURITY_HEADERS = {
    b"x-content-type-options": b"nosniff",
    b"x-frame-options": b"DENY",
    b"referrer-policy": b"same-origin",
}


class SecurityHeadersMiddleware:
    """Add the CSP and the other security headers to every HTTP response (pure ASGI, so
    streamed and file responses get them too)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        csp = DOCS_CSP if path in DOCS_PATHS or path.startswith("/docs/") else PAGE_CSP

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [
                    (k, v)
                    for k, v in message.get("headers", [])
                    if k.lower() not in SECURITY_HEADERS and k.lower() != b"content-security-policy"
                ]
                headers += list(SECURITY_HEADERS.items())
                headers.append((b"content-security-policy", csp.encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)


UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


class OriginCheckMiddleware:
    """Refuse a state-changing request sent from another origin (403 problem+json)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method", "GET") not in UNSAFE_METHODS:
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        source = headers.get("origin") or headers.get("referer")
        if source is None or _same_origin(source, headers.get("host", "")):
            await self.app(scope, receive, send)
            return
        response = problem_response(
            Request(scope),
            403,
            "cross-origin",
            "Cross-origin request refused",
            f"header.origin: a {scope['method']} from {source!r} is not from this service "
            f"({headers.get('host', '')!r}); state changes must come from its own pages or from "
            "a client that sends no Origin",
        )
        await response(scope, receive, send)


def _same_origin(source: str, host: str) -> bool:
    """Whether an Origin/Referer URL names the request's own host (and port)."""
    if source == "null":
        return False  # a sandboxed frame or a privacy-stripped redirect: no origin to trust
    netloc = urlsplit(source).netloc
    return bool(netloc) and netloc.lower() == host.lower()


def install_security(app, allowed_hosts: Sequence[str]) -> None:
    """Install the security headers, the same-origin check on writes and the trusted-host
    check (outermost: a bad Host is refused before anything else runs)."""
    app.add_middleware(SecurityHeadersMiddleware)
    app.add_middleware(OriginCheckMiddleware)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=list(allowed_hosts))
