"""The OpenAPI document states the errors the API really answers, as problem+json.

FastAPI lists only 200 and a 422 ``HTTPValidationError`` it never sends here (every error body
is RFC 9457 problem+json, :mod:`app.web.problems`). :func:`install_problem_openapi` rewrites
the generated document once: each operation lists 422 (bad input), 500 (internal error, a
request id), 401 and 403 (no or a too-low credential; every operation but the health check,
which declares ``security: []``; the document's ``bearer`` scheme is an API token), 404 where
its path names a resource (``{…_id}``) or its query does (``openapi_extra`` :data:`NAMES_RECORDS`),
409 where it changes state
(POST/PUT/PATCH/DELETE: a campaign or run not in a state that allows it) or names a resource
(a result its data cannot give yet) and 413 where it takes
an upload, each with the ``Problem`` schema under ``application/problem+json``.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from app.web.problems import PROBLEM_JSON

PROBLEM_SCHEMA: dict[str, Any] = {
    "title": "Problem",
    "type": "object",
    "description": "RFC 9457 problem details (app.web.problems).",
    "required": ["type", "title", "status", "detail", "instance"],
    "properties": {
        "type": {"type": "string", "description": "/problems/<slug>"},
        "title": {"type": "string"},
        "status": {"type": "integer"},
        "detail": {"type": "string", "description": "names the field, file, line where known"},
        "instance": {"type": "string", "description": "the request path"},
        "field": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
        "column": {"type": "string"},
        "request_id": {"type": "string"},
        "errors": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"field": {"type": "string"}, "message": {"type": "string"}},
            },
        },
    },
    "additionalProperties": True,
}

ERROR_DESCRIPTIONS = {
    "404": "Not found: the resource the path names does not exist",
    "409": "Conflict with the current state (e.g. a run that is not running, a campaign "
    "that is not done)",
    "401": "Not authenticated: send 'Authorization: Bearer dgt_…' (driftguard token create)",
    "403": "Authenticated, but the token's role is too low for this operation (or, from a "
    "browser session, the CSRF token is missing)",
    "413": "Upload too large",
    "429": "Too many changes from this user: retry after the Retry-After header's seconds",
    "422": "Invalid input: the problem names the field, file, line and column",
    "500": "Internal error: the body carries a request id, the server log the details",
}

_CHANGES_STATE = {"post", "put", "patch", "delete"}

#: ``openapi_extra`` key of an operation whose *query* names stored records (e.g.
#: ``/compare/campaigns?a=&b=``): it answers 404 for an unknown one, as a path id would.
NAMES_RECORDS = "x-names-records"


#: Operations anyone may call (app.web.auth.PUBLIC_PATHS under /api/v1).
_PUBLIC = {"/api/v1/health"}


def _error_codes(path: str, method: str, operation: dict) -> list[str]:
    codes = ["422", "500"]
    if path not in _PUBLIC:
        codes += ["401", "403"]
    if "{" in path or operation.pop(NAMES_RECORDS, False):
        codes.append("404")
    if method in _CHANGES_STATE and path not in _PUBLIC:
        codes.append("429")
    if method in _CHANGES_STATE or "{" in path:
        # a change refused in the resource's state, or a derived result its data cannot give
        # yet (e.g. the allowable drift of a campaign without a drift-free run)
        codes.append("409")
    body = operation.get("requestBody", {}).get("content", {})
    if "multipart/form-data" in body:
        codes.append("413")
    return codes


def problem_openapi(app: FastAPI) -> dict[str, Any]:
    """The app's OpenAPI document with its error responses stated as problem+json."""
    doc = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    schemas = doc.setdefault("components", {}).setdefault("schemas", {})
    schemas["Problem"] = PROBLEM_SCHEMA
    doc["components"]["securitySchemes"] = {
        "bearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "An API token from `driftguard token create` (dgt_…); browser "
            "pages use the session cookie of /login instead",
        }
    }
    doc["security"] = [{"bearer": []}]
    ref = {"$ref": "#/components/schemas/Problem"}
    for path, item in doc.get("paths", {}).items():
        for method, operation in item.items():
            if not isinstance(operation, dict) or "responses" not in operation:
                continue
            responses = operation["responses"]
            if path in _PUBLIC:
                operation["security"] = []  # no credential needed
            for code in _error_codes(path, method, operation):
                responses[code] = {
                    "description": ERROR_DESCRIPTIONS[code],
                    "content": {PROBLEM_JSON: {"schema": ref}},
                }
    for unused in ("HTTPValidationError", "ValidationError"):
        if not any(unused in str(v) for v in doc.get("paths", {}).values()):
            schemas.pop(unused, None)
    return doc


def install_problem_openapi(app: FastAPI) -> None:
    """Serve :func:`problem_openapi` at ``/openapi.json`` (built once, on first request)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = problem_openapi(app)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
