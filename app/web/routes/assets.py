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
def _plotly() -> tuple[bytes, bytes, str]:
    """(plain bytes, gzip bytes, ETag) of the installed plotly's ``plotly.min.js``."""
    raw = (files("plotly") / "package_data" / "plotly.min.js").read_bytes()
    packed = gzip.compress(raw, compresslevel=9, mtime=0)
    return raw, packed, '"' + hashlib.sha256(raw).hexdigest()[:32] + '"'


def _accepts_gzip(header: str) -> bool:
    """Whether an Accept-Encoding header allows gzip (``gzip`` or ``*`` without ``q=0``)."""
    for part in header.split(","):
        name, _, params = part.strip().partition(";")
        if name.strip().lower() in ("gzip", "*"):
            q = params.strip().lower()
            return not (q.startswith("q=") and float(q[2:] or 0) == 0.0)
    return False


@router.get("/vendor/plotly.min.js")
def plotly_js(request: Request) -> Response:
    """``plotly/package_data/plotly.min.js`` of the installed plotly (never a CDN), gzip when
    the browser accepts it, 304 when its ETag still matches."""
    raw, packed, etag = _plotly()
    headers = {"Cache-Control": _CACHE, "ETag": etag, "Vary": "Accept-Encoding"}
    if etag in request.headers.get("if-none-match", ""):
        return Response(status_code=304, headers=headers)
    if _accepts_gzip(request.headers.get("accept-encoding", "")):
        return Response(
            packed,
            media_type="text/javascript",
            headers={**headers, "Content-Encoding": "gzip"},
        )
    return Response(raw, media_type="text/javascript", headers=headers)
