"""Signing in and out, and changing one's own password (a generated one-time password must be
changed at the first sign-in). The pages of :mod:`app.web.auth`."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse

from app.services.accounts import AccountError, authenticate, set_password
from app.storage import audit
from app.web.auth import PASSWORD_PAGE, csrf_token, principal_of, safe_next
from app.web.deps import SessionDep
from app.web.pages.common import PageRoute, render, see_other

router = APIRouter(route_class=PageRoute)


def _client(request: Request) -> str:
    return request.client.host if request.client else "?"


@router.get("/login")
def login_page(request: Request, next: str = "/") -> HTMLResponse:
    csrf_token(request)
    return render(request, "account/login.html", {"next": safe_next(next), "error": None})


@router.post("/login", response_model=None)
def login(
    request: Request,
    session: SessionDep,
    username: Annotated[str, Form(max_length=64)],
    password: Annotated[str, Form(max_length=1024)],
    next: Annotated[str, Form(max_length=2000)] = "/",
) -> HTMLResponse | RedirectResponse:
    throttle = request.app.state.login_throttle
    who = _client(request)
    target = safe_next(next)
    if throttle.blocked(who):
        return render(
            request,
            "account/login.html",
            {"next": target, "error": "Too many failed sign-ins from here: wait 5 minutes."},
            status_code=429,
        )
    user = authenticate(session, username, password)
    sf = request.app.state.runtime.session_factory
    audit.record(
        sf, username[:64], "login" if user else "login.failed", f"user:{username[:64]}", who
    )
    if user is None:
        throttle.failed(who)
        return render(
            request,
            "account/login.html",
            {"next": target, "error": "Wrong user name or password, or the user is disabled."},
            status_code=401,
        )
    throttle.succeeded(who)
    request.session.clear()  # a fresh session (and CSRF token) at every sign-in
    request.session.update({"uid": user.id, "ver": user.session_version})
    csrf_token(request)
    return see_other(PASSWORD_PAGE if user.password_expired else target)


@router.post("/logout")
def logout(request: Request) -> RedirectResponse:
    request.session.clear()
    return see_other("/login")


@router.get(PASSWORD_PAGE)
def password_page(request: Request) -> HTMLResponse:
    p = principal_of(request)
    return render(request, "account/password.html", {"principal": p, "error": None})


@router.post(PASSWORD_PAGE, response_model=None)
def change_password(
    request: Request,
    session: SessionDep,
    current: Annotated[str, Form(max_length=1024)],
    new: Annotated[str, Form(max_length=1024)],
    repeat: Annotated[str, Form(max_length=1024)],
) -> HTMLResponse | RedirectResponse:
    p = principal_of(request)
    assert p is not None  # the middleware admits only signed-in users here

    def again(msg: str, code: int = 422) -> HTMLResponse:
        return render(
            request, "account/password.html", {"principal": p, "error": msg}, status_code=code
        )

    if authenticate(session, p.name, current) is None:
        return again("The current password is wrong.", 401)
    if new != repeat:
        return again("The two new passwords differ.")
    if new == current:
        return again("The new password must differ from the current one.")
    try:
        row = set_password(session, p.name, new)
    except AccountError as exc:
        return again(str(exc))
    request.session.update({"uid": row.id, "ver": row.session_version})
    return see_other("/")
