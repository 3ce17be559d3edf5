"""Errors as RFC 9457 problem details (``application/problem+json``).

Every error body has ``type`` (a relative URI ``/problems/<slug>``), ``title``, ``status``,
``detail`` (a sentence naming the field, file/line/column where known) and ``instance`` (the
request path). Extensions: ``errors`` — a list of ``{"field", "message"}`` (validation);
``file``/``line``/``column`` (bundle and CSV uploads); ``field`` (the first offending field).
"""

from __future__ import annotations

import logging
import uuid
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.analysis.calibration_fit import CalibrationDataError
from app.bundles import BundleError
from app.core.calibration import ImplausibleCalibrationError
from app.jobs.campaigns import CampaignStateError, PlanError
from app.storage.errors import IllegalTransitionError, NotFoundError, StorageError

PROBLEM_JSON = "application/problem+json"
log = logging.getLogger(__name__)


class ApiProblem(Exception):
    """Raise from a handler to answer with a problem document."""

    def __init__(self, status: int, slug: str, title: str, detail: str, **extensions: Any) -> None:
        super().__init__(detail)
        self.status = status
        self.slug = slug
        self.title = title
        self.detail = detail
        self.extensions = extensions


def problem_response(
    request: Request, status: int, slug: str, title: str, detail: str, **extensions: Any
) -> JSONResponse:
    """A problem+json response for ``request``."""
    body = {
        "type": f"/problems/{slug}",
        "title": title,
        "status": status,
        "detail": detail,
        "instance": request.url.path,
        **{k: v for k, v in extensions.items() if v is not None},
    }
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON)


def _loc(loc: tuple[Any, ...] | list[Any]) -> str:
    return ".".join(str(p) for p in loc)


async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [{"field": _loc(e.get("loc", ())), "message": e.get("msg", "")} for e in exc.errors()]
    first = errors[0] if errors else {"field": "", "message": "invalid request"}
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return problem_response(
        request,
        422,
        "validation-error",
        "Invalid request",
        f"{first['field']}: {first['message']}{more}",
        field=first["field"],
        errors=errors,
    )


async def _api_problem(request: Request, exc: ApiProblem) -> JSONResponse:
    return problem_response(request, exc.status, exc.slug, exc.title, exc.detail, **exc.extensions)


#: FastAPI's and Starlette's answers to a body they cannot decode at all (bytes that are not
#: UTF-8 under ``Content-Type: application/json``; a multipart body whose parts are not
#: well-formed), turned into a 422 that says where.
_UNPARSEABLE_BODY = ("There was an error parsing the body", "Invalid multipart data.")


async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400 and str(exc.detail) in _UNPARSEABLE_BODY:
        ctype = request.headers.get("content-type", "(none)")
        return problem_response(
            request,
            422,
            "invalid-body",
            "Body cannot be read",
            f"body: not readable as {ctype} (JSON must be UTF-8 text; a form must be well-formed)",
        )
    titles = {404: "Not found", 405: "Method not allowed", 501: "Not implemented"}
    slug = {404: "not-found", 405: "method-not-allowed", 501: "not-implemented"}
    return problem_response(
        request,
        exc.status_code,
        slug.get(exc.status_code, "http-error"),
        titles.get(exc.status_code, "HTTP error"),
        str(exc.detail),
    )


async def _not_found(request: Request, exc: NotFoundError) -> JSONResponse:
    return problem_response(request, 404, "not-found", "Not found", str(exc))


async def _plan(request: Request, exc: PlanError) -> JSONResponse:
    field = f"body.{exc.field}"
    return problem_response(
        request,
        422,
        "validation-error",
        "Invalid request",
        f"{field}: {exc.detail}",
        field=field,
        errors=[{"field": field, "message": exc.detail}],
    )


async def _conflict(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(request, 409, "conflict", "Conflict with the current state", str(exc))


async def _bundle(request: Request, exc: BundleError) -> JSONResponse:
    return problem_response(
        request,
        422,
        "invalid-bundle",
        "Invalid recording bundle",
        str(exc),
        file=exc.file,
        line=exc.line,
        column=exc.column,
    )


async def _calibration(request: Request, exc: CalibrationDataError) -> JSONResponse:
    return problem_response(
        request,
        422,
        "invalid-calibration-data",
        "Invalid calibration data",
        str(exc),
        file=exc.source,
        line=exc.line,
        column=exc.column,
    )


async def _implausible_calibration(
    request: Request, exc: ImplausibleCalibrationError
) -> JSONResponse:
    field = f"body.{exc.field}"
    return problem_response(
        request,
        422,
        "implausible-calibration",
        "Implausible calibration",
        str(exc),
        field=field,
        errors=[{"field": field, "message": str(exc)}],
    )


async def _internal(request: Request, exc: Exception) -> JSONResponse:
    # the exception's text can carry server paths and SQL: it goes to the log under a request
    # id, the client gets only the id
    request_id = uuid.uuid4().hex[:12]
    log.error(
        "unhandled error %s on %s %s", request_id, request.method, request.url.path, exc_info=exc
    )
    return problem_response(
        request,
        500,
        "internal-error",
        "Internal server error",
        f"an internal error occurred; the server log has it under request id {request_id}",
        request_id=request_id,
    )


async def _overflow(request: Request, exc: OverflowError) -> JSONResponse:
    """An integer in the request beyond what the store holds (64-bit): bad input, not a crash."""
    return problem_response(
        request,
        422,
        "validation-error",
        "Invalid input",
        "an integer in the request is beyond the range the store holds (−2⁶³ … 2⁶³−1)",
    )


def install_problem_handlers(app: FastAPI) -> None:
    """Register every problem handler on ``app``."""
    app.add_exception_handler(RequestValidationError, _validation)  # type: ignore[arg-type]
    app.add_exception_handler(ApiProblem, _api_problem)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _http)  # type: ignore[arg-type]
    app.add_exception_handler(NotFoundError, _not_found)  # type: ignore[arg-type]
    app.add_exception_handler(PlanError, _plan)  # type: ignore[arg-type]
    app.add_exception_handler(BundleError, _bundle)  # type: ignore[arg-type]
    app.add_exception_handler(CalibrationDataError, _calibration)  # type: ignore[arg-type]
    app.add_exception_handler(ImplausibleCalibrationError, _implausible_calibration)  # type: ignore[arg-type]
    for exc_type in (CampaignStateError, IllegalTransitionError, StorageError):
        app.add_exception_handler(exc_type, _conflict)
    app.add_exception_handler(OverflowError, _overflow)  # type: ignore[arg-type]
    app.add_exception_handler(Exception, _internal)
