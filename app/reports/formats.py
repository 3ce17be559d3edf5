"""The figure module's output formats (:mod:`app.reports.figures`), importable without drawing
anything (the web routes name them at start-up; matplotlib loads when a figure is drawn)."""

from __future__ import annotations

#: Output formats of every figure function (``fmt=``): vector for the PDF, raster for files,
#: Plotly figure JSON for a browser or a rig (:mod:`app.reports.figure_plotly`).
FORMATS = ("svg", "png", "pdf", "plotly")
#: File extension of each format.
EXTENSIONS = {"svg": "svg", "png": "png", "pdf": "pdf", "plotly": "json"}
#: Media type of each format.
MEDIA_TYPES = {
    "svg": "image/svg+xml",
    "png": "image/png",
    "pdf": "application/pdf",
    "plotly": "application/json",
}

__all__ = ["EXTENSIONS", "FORMATS", "MEDIA_TYPES"]
