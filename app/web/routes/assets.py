"""Vendored browser assets served offline: plotly.js from the installed plotly package.

plotly.min.js is ≈ 4.8 MB; it is gzip-compressed once (level 9, kept in memory) and sent
compressed to every browser that accepts gzip (≈ 1.4 MB on the wire), with a strong ETag so a
revalidation costs a 304. Nothing is fetched from a CDN.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
from importlib.resources import files

from fastapi import APIRouter, Request
from fastapi.responses import Response

router = APIRouter(tags=["assets"], include_in_schema=False)

_CACHE = "public, max-age=86400"


@functools.cache
def _plotly() -> tuple[bytes, bytes, str, str]:
    """(plain bytes, gzip bytes, plain ETag, gzip ETag) of the installed plotly's
    ``plotly.min.js`` (one strong validator per content coding, RFC 9110 §8.8.3)."""
    raw = (files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    packed = gzip.compress(raw, compresslevel=9, mtime=0)
    digest = hashlib.sha256(raw).hexdigest()[:32]
    return raw, packed, f'"{digest}"', f'"{digest}-gz"'


def _q(params: str) -> float:
    """The q-value of an Accept-Encoding entry's parameters (1 when absent; 0 when unreadable,
    which refuses the coding rather than failing the request)."""
    for p in params.split(";"):
        name, _, value = p.strip().partition("=")
        if name.strip().lower() == "q":
            try:
                return float(value)
            except ValueError:
                return 0.0
    return 1.0


def accepts_gzip(header: str) -> bool:
    """Whether an Accept-Encoding header allows gzip: its own entry decides (``gzip;q=0``
    refuses it), else a ``*`` entry does; no entry: not accepted."""
    star = None
    for part in header.split(","):
        name, _, params = part.strip().partition(";")
        name = name.strip().lower()
        if name == "gzip":
            return _q(params) > 0
        if name == "*":
            star = _q(params) > 0
    return bool(star)


def _matches(if_none_match: str, etags: tuple[str, ...]) -> bool:
    if if_none_match.strip() == "*":
        return True
    return any(t.strip().removeprefix("W/") in etags for t in if_none_match.split(","))


@router.get("/vendor/plotly.min.js")
def plotly_js(request: Request) -> Response:
    """``plotly/package_data/plotly.min.js`` of the installed plotly (never a CDN), gzip when
    the browser accepts it, 304 when its ETag still matches."""
    raw, packed, etag, etag_gz = _plotly()
    zipped = accepts_gzip(request.headers.get("accept-encoding", ""))
    headers = {
        "Cache-Control": _CACHE,
        "ETag": etag_gz if zipped else etag,
        "Vary": "Accept-Encoding",
    }
    if _matches(request.headers.get("if-none-match", ""), (etag, etag_gz)):
        return Response(status_code=304, headers=headers)
    if zipped:
        return Response(
            packed,
            media_type="text/javascript",
            headers={**headers, "Content-Encoding": "gzip"},
        )
    return Response(raw, media_type="text/javascript", headers=headers)
