"""Who may do what: authentication, the role each request needs, and CSRF protection.

- **Authentication** (:class:`AuthMiddleware`, inside Starlette's signed-cookie
  ``SessionMiddleware``): a ``Authorization: Bearer dgt_…`` API token, or a browser session
  cookie (HTTP-only, ``SameSite=Lax``, signed with :func:`app.settings.session_secret`,
  holding the user id, the user's session version and a CSRF token). The principal is put in
  ``request.state.principal``. Without one: ``/api/…`` and ``/openapi.json`` answer 401
  problem+json (``WWW-Authenticate: Bearer``), pages redirect to ``/login``. Public: the login
  page, ``/api/v1/health``, static files and the vendored plotly.js.
- **Authorisation** (:func:`required_role`): reading needs ``viewer``; every state change
  needs ``engineer``, except registering devices (and what is under ``/api/v1/users``,
  ``/api/v1/tokens``) which needs ``admin``; signing out and changing one's own password need
  only a session. A role too low → 403 problem+json.
- **CSRF** (:func:`csrf_protect`, a dependency of every router): a state-changing request that
  is not bearer-authenticated must carry the session's token in ``X-CSRF-Token`` (htmx sends
  it from ``hx-headers`` on ``<body>``) or the form field ``csrf_token`` (every form has it);
  compared in constant time. Bearer requests need none: a browser never attaches them by
  itself. The same-origin check on writes (:mod:`app.web.security`) stays in front.
"""

from __future__ import annotations

import hmac
import logging
import secrets
import time
from collections import deque
from urllib.parse import quote

from fastapi import Request
from sqlalchemy.exc import DBAPIError
from starlette.concurrency import run_in_threadpool
from starlette.responses import RedirectResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from app.services.accounts import (
    TOUCH_EVERY_S,
    Principal,
    check_token,
    session_principal,
    touch_token,
)
from app.storage import audit
from app.web.problems import ApiProblem, problem_response

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
PUBLIC_PATHS = frozenset({"/login", "/api/v1/health"})
PUBLIC_PREFIXES = ("/static/", "/vendor/", "/static-offline-docs/")
#: Paths answered 401 (not redirected to the login page) without a principal.
API_PREFIXES = ("/api/", "/openapi.json")
#: Requests that need ``admin``: (method or "*", exact path or prefix ending in "/").
ADMIN_WRITES: tuple[tuple[str, str], ...] = (
    ("POST", "/api/v1/devices"),
    ("*", "/api/v1/users/"),
    ("*", "/api/v1/tokens/"),
    ("*", "/api/v1/audit/"),
    ("*", "/api/v1/audit.csv"),
)
#: Reads that are recorded in the audit log as exports (reports, bundles, CSV downloads).
EXPORT_SUFFIXES = (".pdf", ".zip", ".csv")
#: Changes any signed-in user may make to their own session.
SELF_SERVICE = frozenset({"/logout", "/account/password"})
PASSWORD_PAGE = "/account/password"
CSRF_HEADER = "x-csrf-token"
CSRF_FIELD = "csrf_token"
SESSION_COOKIE = "driftguard_session"
log = logging.getLogger(__name__)


def required_role(method: str, path: str) -> str | None:
    """The least role a request needs; None for a public one."""
    if path in PUBLIC_PATHS or path.startswith(PUBLIC_PREFIXES):
        return None
    for m, p in ADMIN_WRITES:
        if m in ("*", method) and (path == p or (p.endswith("/") and path.startswith(p))):
            return "admin"
        if m == "*" and path == p.rstrip("/"):
            return "admin"
    if method in SAFE_METHODS or path in SELF_SERVICE:
        return "viewer"
    return "engineer"


def audited(method: str, path: str) -> bool:
    """Whether a request by a signed-in user goes into the audit log: every state change and
    every export."""
    return method not in SAFE_METHODS or path.endswith(EXPORT_SUFFIXES)


def client_address(scope: Scope) -> str:
    client = scope.get("client")
    return str(client[0]) if client else ""


def _bearer(scope: Scope) -> str | None:
    for k, v in scope.get("headers", []):
        if k == b"authorization":
            text = v.decode("latin-1")
            scheme, _, cred = text.partition(" ")
            return cred.strip() if scheme.lower() == "bearer" else ""
    return None


class PrincipalCache:
    """Who a credential stood for, kept only while the database is unchanged.

    SQLite's ``PRAGMA data_version`` (on the event loop's own connection) changes whenever any
    other connection — a route, the worker, the CLI in another process — commits; the cache
    is emptied then. So a revocation, a disable, a role or password change acts on the very
    next request, as without a cache, and a token's expiry is checked on every hit. Without a
    loop connection of SQLite (PostgreSQL, an in-memory database) nothing is cached.
    """

    MAX_ENTRIES = 4096

    def __init__(self, loop_session_factory) -> None:
        self._engine = None
        if loop_session_factory is not None:
            engine = loop_session_factory.kw["bind"]
            if engine.dialect.name == "sqlite":
                self._engine = engine
        self._version: tuple[object, int] | None = None
        self._entries: dict[tuple, list] = {}

    def _fresh(self) -> bool:
        if self._engine is None:
            return False
        try:
            with self._engine.connect() as c:  # the loop's one pooled connection
                conn = c.connection.driver_connection
                version = (conn, conn.execute("PRAGMA data_version").fetchone()[0])
        except Exception as exc:  # a broken connection: no cache until a new one answers
            log.warning("auth cache: data_version unreadable (%s); reopening", exc)
            self._entries.clear()
            self._version = None
            self._engine.dispose()
            return False
        # data_version counts per connection: a new connection (the engine was disposed and
        # reopened) starts a new count, so the connection is part of the key
        if version != self._version:
            self._entries.clear()
        self._version = version
        return True

    def get(self, key: tuple, now_s: float) -> tuple[Principal | None, float] | None:
        """``(principal or None, when it was looked up)`` while valid, else None (look it up)."""
        if not self._fresh():
            return None
        entry = self._entries.get(key)
        if entry is None:
            return None
        principal, touched_s = entry
        if principal is not None and principal.valid_until_s is not None:
            if now_s >= principal.valid_until_s:
                return None
        return principal, touched_s

    def put(self, key: tuple, principal: Principal | None, now_s: float) -> None:
        if self._engine is None:
            return
        if len(self._entries) >= self.MAX_ENTRIES:
            self._entries.clear()
        self._entries[key] = [principal, now_s]


class AuthMiddleware:
    """Authenticate each HTTP request and enforce :func:`required_role` (pure ASGI)."""

    def __init__(
        self, app: ASGIApp, session_factory, write_limiter=None, loop_session_factory=None
    ) -> None:
        self.app = app
        self.session_factory = session_factory
        self.write_limiter = write_limiter
        self.loop_session_factory = loop_session_factory
        self.cache = PrincipalCache(loop_session_factory)

    async def _read(self, fn, *args):
        """``fn(session, *args)``, a short read: on the event loop with its own connection
        (:attr:`WebRuntime.loop_session_factory`; a thread-pool hop costs more than the
        query), else in the thread pool."""
        if self.loop_session_factory is None:
            return await run_in_threadpool(self._read_in_pool, fn, *args)
        try:
            with self.loop_session_factory() as s:
                return fn(s, *args)
        except DBAPIError as exc:
            # the loop's one connection went bad (a database restart): drop it — the next
            # read opens a new one — and answer this request through the routes' pool
            log.warning("auth: the event loop's database connection failed (%s); reopening", exc)
            self.loop_session_factory.kw["bind"].dispose()
            return await run_in_threadpool(self._read_in_pool, fn, *args)

    def _read_in_pool(self, fn, *args):
        with self.session_factory() as s:
            return fn(s, *args)

    async def _from_token(self, token: str) -> Principal | None:
        # checked on every request (a cache hit only while nothing was written, see
        # PrincipalCache); the once-a-minute "last used" write in the thread pool, where
        # waiting on another writer blocks nothing else (its commit empties the cache)
        now = time.time()
        hit = self.cache.get(("token", token), now)
        if hit is not None:
            principal, touched_s = hit
            stale = principal is not None and now - touched_s > TOUCH_EVERY_S
        else:
            principal, stale = await self._read(check_token, token, now)
            self.cache.put(("token", token), principal, now)
        if principal is not None and stale:
            await run_in_threadpool(self._touch, principal.token_id, now)
        return principal

    async def _from_session(self, uid: int, ver: int) -> Principal | None:
        now = time.time()
        hit = self.cache.get(("session", uid, ver), now)
        if hit is not None:
            return hit[0]
        principal = await self._read(session_principal, uid, ver)
        self.cache.put(("session", uid, ver), principal, now)
        return principal

    def _touch(self, token_id: int | None, now_s: float) -> None:
        with self.session_factory() as s:
            touch_token(s, token_id, now_s)

    def _audit(self, p: Principal, scope: Scope, status: int) -> None:
        method, path = scope.get("method", ""), scope.get("path", "")
        detail = {"status": status, "via": p.via}
        if p.token_id is not None:
            detail["token_id"] = p.token_id
        row = audit.record(
            self.session_factory, p.name, f"http.{method}", path, client_address(scope), detail
        )
        if row is None:
            log.error("audit: could not record %s %s by %s", method, path, p.name)

    async def _respond(self, p: Principal, response, scope, receive, send) -> None:
        """Send a refusal to a signed-in user, recorded when the request was a change."""
        await response(scope, receive, send)
        if audited(scope.get("method", ""), scope.get("path", "")):
            await run_in_threadpool(self._audit, p, scope, response.status_code)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path, method = scope.get("path", ""), scope.get("method", "GET")
        need = required_role(method, path)
        principal: Principal | None = None
        bad_token = False
        token = _bearer(scope)
        if token is not None:
            principal = await self._from_token(token) if token else None
            bad_token = principal is None
        else:
            sess = scope.get("session") or {}
            uid, ver = sess.get("uid"), sess.get("ver")
            if isinstance(uid, int) and isinstance(ver, int):
                principal = await self._from_session(uid, ver)
                if principal is None:
                    sess.pop("uid", None)  # a disabled user or an old password: sign in again
                    sess.pop("ver", None)
        scope.setdefault("state", {})["principal"] = principal
        if need is None:
            await self.app(scope, receive, send)
            return
        request = Request(scope)
        if principal is None:
            if path.startswith(API_PREFIXES) or method not in SAFE_METHODS or bad_token:
                detail = (
                    "header.authorization: the bearer token is not valid (unknown, expired, "
                    "revoked or its user disabled)"
                    if bad_token
                    else "sign in, or send an API token as 'Authorization: Bearer dgt_…'"
                )
                response = problem_response(
                    request, 401, "unauthenticated", "Authentication required", detail
                )
                response.headers["WWW-Authenticate"] = "Bearer"
            else:
                query = scope.get("query_string", b"").decode("latin-1")
                target = path + (f"?{query}" if query else "")
                response = RedirectResponse(f"/login?next={quote(target, safe='')}", 303)
            await response(scope, receive, send)
            return
        if principal.password_expired and path not in SELF_SERVICE:
            if method in SAFE_METHODS and not path.startswith(API_PREFIXES):
                response = RedirectResponse(PASSWORD_PAGE, 303)
            else:
                response = problem_response(
                    request,
                    403,
                    "password-expired",
                    "Password change required",
                    f"user {principal.name!r}: set a new password at {PASSWORD_PAGE} first",
                )
            await self._respond(principal, response, scope, receive, send)
            return
        if not principal.allows(need):
            response = problem_response(
                request,
                403,
                "forbidden",
                "Not allowed for this role",
                f"{method} {path} needs the role {need!r}; {principal.name!r} acts as "
                f"{principal.role!r}",
            )
            await self._respond(principal, response, scope, receive, send)
            return
        if method not in SAFE_METHODS and self.write_limiter is not None:
            wait_s = self.write_limiter.take(principal.name)
            if wait_s > 0:
                response = problem_response(
                    request,
                    429,
                    "rate-limited",
                    "Too many changes",
                    f"{principal.name!r} sent changes faster than "
                    f"{self.write_limiter.rate_per_s:g}/s (bursts of "
                    f"{self.write_limiter.burst:g}); retry in {wait_s:.1f} s",
                )
                response.headers["Retry-After"] = str(max(1, round(wait_s + 0.5)))
                await self._respond(principal, response, scope, receive, send)
                return
        if not audited(method, path):
            await self.app(scope, receive, send)
            return
        status = {"code": 500}

        async def send_status(message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            await run_in_threadpool(self._audit, principal, scope, status["code"])


def csrf_token(request: Request) -> str:
    """The session's CSRF token (made on first use)."""
    sess = request.session
    tok = sess.get("csrf")
    if not isinstance(tok, str) or len(tok) < 20:
        tok = sess["csrf"] = secrets.token_urlsafe(32)
    return tok


def principal_of(request: Request) -> Principal | None:
    return getattr(request.state, "principal", None)


async def csrf_protect(request: Request) -> None:
    """Refuse (403) a state-changing request without the session's CSRF token, unless it
    carries a bearer token (see the module docstring)."""
    if request.method in SAFE_METHODS:
        return
    p = principal_of(request)
    if p is not None and p.via == "token":
        return
    expected = request.session.get("csrf")
    sent = request.headers.get(CSRF_HEADER)
    if sent is None:
        ctype = request.headers.get("content-type", "")
        if ctype.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
            value = (await request.form()).get(CSRF_FIELD)
            sent = value if isinstance(value, str) else None
    if not (isinstance(expected, str) and sent and hmac.compare_digest(sent, expected)):
        raise ApiProblem(
            403,
            "csrf",
            "CSRF token missing or wrong",
            f"header.{CSRF_HEADER} or form.{CSRF_FIELD}: a {request.method} from a browser "
            "session must carry the token of its page (reload the page and try again); API "
            "clients send a bearer token instead",
        )


class TokenBucket:
    """Per-key token buckets: ``burst`` requests at once, refilled at ``rate_per_s``."""

    def __init__(self, rate_per_s: float, burst: float) -> None:
        self.rate_per_s, self.burst = float(rate_per_s), float(burst)
        self._state: dict[str, tuple[float, float]] = {}

    def take(self, key: str, now: float | None = None) -> float:
        """0 when the request may go (one token taken), else the seconds until it may."""
        now = time.monotonic() if now is None else now
        tokens, last = self._state.get(key, (self.burst, now))
        tokens = min(self.burst, tokens + (now - last) * self.rate_per_s)
        if tokens >= 1.0:
            self._state[key] = (tokens - 1.0, now)
            return 0.0
        self._state[key] = (tokens, now)
        if len(self._state) > 10_000:
            self._state.clear()  # bounded memory
        return (1.0 - tokens) / self.rate_per_s


class LoginThrottle:
    """At most ``limit`` failed sign-ins per client address per ``window_s`` seconds.

    With ``session_factory`` the count is read from the audit log (every failed sign-in is an
    entry with its address), so it holds across the web processes of ``serve --web-processes
    N`` and across restarts; without one, it is kept in this process (``now`` is then any
    clock; with the log it is Unix time)."""

    def __init__(self, limit: int = 10, window_s: float = 300.0, session_factory=None) -> None:
        self.limit, self.window_s = limit, window_s
        self.session_factory = session_factory
        self._fails: dict[str, deque[float]] = {}

    def blocked(self, client: str, now: float | None = None) -> bool:
        if self.session_factory is not None:
            now = time.time() if now is None else now
            with self.session_factory() as s:
                return audit.failed_sign_ins(s, client, now - self.window_s) >= self.limit
        now = time.monotonic() if now is None else now
        q = self._fails.get(client)
        while q and now - q[0] > self.window_s:
            q.popleft()
        return bool(q) and len(q) >= self.limit

    def failed(self, client: str, now: float | None = None) -> None:
        if self.session_factory is not None:
            return  # the audit entry of the failure is the count
        now = time.monotonic() if now is None else now
        if len(self._fails) > 10_000:
            self._fails.clear()  # bounded memory under a spray of addresses
        self._fails.setdefault(client, deque()).append(now)

    def succeeded(self, client: str) -> None:
        self._fails.pop(client, None)


def safe_next(target: str | None) -> str:
    """A local path to go to after signing in (never another site)."""
    if not target or not target.startswith("/") or target.startswith("//") or "\\" in target:
        return "/"
    return target


def install_template_globals(env) -> None:
    """``csrf_field()`` (the hidden form input), ``csrf_value()`` and ``signed_in()`` (the
    principal or None) for the page templates."""
    from jinja2 import pass_context
    from markupsafe import Markup, escape

    @pass_context
    def csrf_value(ctx) -> str:
        return csrf_token(ctx["request"])

    @pass_context
    def csrf_field(ctx) -> Markup:
        value = escape(csrf_token(ctx["request"]))
        return Markup(f'<input type="hidden" name="{CSRF_FIELD}" value="{value}">')

    @pass_context
    def signed_in(ctx) -> Principal | None:
        return principal_of(ctx["request"])

    env.globals.update(csrf_field=csrf_field, csrf_value=csrf_value, signed_in=signed_in)
