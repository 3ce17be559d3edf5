"""Vendored browser assets served offline: plotly.js, never from a CDN.

``/vendor/plotly.min.js`` is plotly.js's *basic* partial bundle (scatter, bar, pie: every chart
DriftGuard draws is a scatter trace; ``static/vendor/plotly-basic.min.js``, 1.2 MB, the same
plotly.js version as the ``plotly`` Python package, see ``static/README.md``);
``/vendor/plotly-full.min.js`` is the full bundle of the installed ``plotly`` package (4.8 MB),
for a page or a user that needs other trace types. Each is compressed once and kept in memory
— brotli (quality 9) and gzip (level 9), ≈ 0.2 s of CPU — and sent in the best coding the
browser accepts (brotli, then gzip, else plain), with one strong ETag per coding so a
revalidation costs a 304.
The compression is started in a background thread when the app is built (:func:`warm`), so the
first page does not wait for it.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
import threading
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import brotli
from fastapi import APIRouter, Request
from fastapi.responses import Response

router = APIRouter(tags=["assets"], include_in_schema=False)

_CACHE = "public, max-age=86400"
_VENDOR = Path(__file__).resolve().parents[3] / "static" / "vendor"


@dataclass(frozen=True)
class Encoded:
    """One asset in every content coding, each with its own strong ETag (RFC 9110 §8.8.3)."""

    plain: bytes
    gzip: bytes
    br: bytes
    etag: str

    def body(self, coding: str) -> bytes:
        return {"identity": self.plain, "gzip": self.gzip, "br": self.br}[coding]

    def tag(self, coding: str) -> str:
        return self.etag if coding == "identity" else f'{self.etag[:-1]}-{coding}"'


def _encode(raw: bytes) -> Encoded:
    digest = hashlib.sha256(raw).hexdigest()[:32]
    return Encoded(
        plain=raw,
        gzip=gzip.compress(raw, compresslevel=9, mtime=0),
        # quality 9: 348 KiB in 0.14 s; 11 saves 28 KiB more for 2.2 s of CPU at start-up
        br=brotli.compress(raw, quality=9, mode=brotli.MODE_TEXT),
        etag=f'"{digest}"',
    )


_LOCK = threading.Lock()


def _plotly(bundle: str) -> Encoded:
    """``basic``: the vendored partial bundle; ``full``: the installed plotly's own (each
    compressed once; a request that arrives while :func:`warm` compresses waits for it)."""
    with _LOCK:
        return _compressed(bundle)


@functools.cache
def _compressed(bundle: str) -> Encoded:
    if bundle == "basic":
        return _encode((_VENDOR / "plotly-basic.min.js").read_bytes())
    return _encode((files("plotly") / "package_data" / "plotly.min.js").read_bytes())


def warm() -> threading.Thread:
    """Compress the basic bundle in a background thread (the first page then finds it ready)."""
    t = threading.Thread(target=_plotly, args=("basic",), name="plotly-compress", daemon=True)
    t.start()
    return t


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


def _accepted(header: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for part in header.split(","):
        name, _, params = part.strip().partition(";")
        if name.strip():
            out[name.strip().lower()] = _q(params)
    return out


def accepts(header: str, coding: str) -> bool:
    """Whether an Accept-Encoding header allows ``coding``: its own entry decides
    (``gzip;q=0`` refuses it), else a ``*`` entry does; no entry: not accepted."""
    q = _accepted(header)
    if coding in q:
        return q[coding] > 0
    return q.get("*", 0.0) > 0


def accepts_gzip(header: str) -> bool:
    """:func:`accepts` for gzip."""
    return accepts(header, "gzip")


def choose_coding(header: str) -> str:
    """The coding sent for an Accept-Encoding header: ``br``, else ``gzip``, else
    ``identity``."""
    for coding in ("br", "gzip"):
        if accepts(header, coding):
            return coding
    return "identity"


def _matches(if_none_match: str, etags: tuple[str, ...]) -> bool:
    if if_none_match.strip() == "*":
        return True
    return any(t.strip().removeprefix("W/") in etags for t in if_none_match.split(","))


def _serve(request: Request, asset: Encoded) -> Response:
    coding = choose_coding(request.headers.get("accept-encoding", ""))
    headers = {"Cache-Control": _CACHE, "ETag": asset.tag(coding), "Vary": "Accept-Encoding"}
    tags = tuple(asset.tag(c) for c in ("identity", "gzip", "br"))
    if _matches(request.headers.get("if-none-match", ""), tags):
        return Response(status_code=304, headers=headers)
    if coding != "identity":
        headers["Content-Encoding"] = coding
    return Response(asset.body(coding), media_type="text/javascript", headers=headers)


@router.get("/vendor/plotly.min.js")
def plotly_js(request: Request) -> Response:
    """plotly.js's basic partial bundle (vendored, never a CDN): brotli or gzip when the
    browser accepts it, 304 when its ETag still matches."""
    return _serve(request, _plotly("basic"))


@router.get("/vendor/plotly-full.min.js")
def plotly_full_js(request: Request) -> Response:
    """The installed plotly's full bundle (every trace type), served the same way."""
    return _serve(request, _plotly("full"))
