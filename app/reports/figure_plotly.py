"""A drawn report figure as Plotly figure JSON: the figure module's third output (``fmt="plotly"``
of every :mod:`app.reports.figures` function), from the same drawing as its SVG and PNG.

The figure module draws each figure once, with matplotlib. This module reads what was drawn —
every axes' lines, error bars, filled bands, spans, texts, titles, axis labels, scales and
limits, and the legend entries (a figure-level legend's proxy entries included) — and writes the
equivalent Plotly ``{"data": [...], "layout": {...}}`` (schema-valid: ``plotly.graph_objects``
accepts it, ``tests/test_figures.py``). Positions are data coordinates: a line drawn in axes
coordinates (``axhline``, ``axvspan``) is mapped through the display transform onto the data
axes at the drawn limits. Only the primitives the figure module uses are read; anything else in
a figure raises ``ValueError`` naming it, so a new kind of artist cannot go missing silently.
Non-finite values become ``null`` (a gap in the line, as in the drawing).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import to_hex, to_rgba
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon, Rectangle
from matplotlib.text import Annotation, Text

#: CSS pixels per inch (the printed size is kept: a figure is as wide as the PDF's text).
PX_PER_IN = 96.0
#: Points → CSS pixels (line widths, marker sizes).
PX_PER_PT = PX_PER_IN / 72.0

_DASH = {"-": "solid", "--": "dash", ":": "dot", "-.": "dashdot"}
_SYMBOL = {
    "o": "circle",
    ".": "circle",
    "s": "square",
    "^": "triangle-up",
    "v": "triangle-down",
    "x": "x",
    "+": "cross",
    "D": "diamond",
    "d": "diamond",
    "*": "star",
}


def _finite(values: Any) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, float).ravel()]


def _color(c: Any) -> str:
    return to_hex(c, keep_alpha=False)


def _rgba(c: Any, alpha: float | None = None) -> str:
    r, g, b, a = to_rgba(c)
    a = a if alpha is None else alpha
    return f"rgba({round(r * 255)},{round(g * 255)},{round(b * 255)},{a:.3g})"


def _shown_label(label: Any) -> str | None:
    text = str(label or "")
    return None if not text or text.startswith("_") else text


class _Axes:
    """One matplotlib axes as a Plotly x/y axis pair (``x``/``y``, ``x2``/``y2``, …)."""

    def __init__(self, ax: Axes, index: int):
        self.ax = ax
        self.suffix = "" if index == 0 else str(index + 1)

    @property
    def xref(self) -> str:
        return f"x{self.suffix}"

    @property
    def yref(self) -> str:
        return f"y{self.suffix}"

    def to_data(self, artist: Any, xy: np.ndarray) -> np.ndarray:
        """Points in ``artist``'s coordinates → this axes' data coordinates (exact for an
        artist drawn in data coordinates, through the display transform otherwise)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        if artist.get_transform() == self.ax.transData:
            return xy
        display = artist.get_transform().transform(xy)
        return self.ax.transData.inverted().transform(display)


def _line_trace(axes: _Axes, line: Line2D, label: str | None) -> dict[str, Any]:
    xy = axes.to_data(line, np.column_stack([line.get_xdata(), line.get_ydata()]))
    style = str(line.get_linestyle())
    marker = line.get_marker()
    has_line = style in _DASH
    has_marker = marker not in (None, "None", "none", "", " ")
    if has_marker and str(marker) not in _SYMBOL:
        raise ValueError(f"figure_plotly: marker {marker!r} has no Plotly symbol")
    trace: dict[str, Any] = {
        "type": "scatter",
        "mode": "+".join(m for m, on in (("lines", has_line), ("markers", has_marker)) if on)
        or "lines",
        "x": _finite(xy[:, 0]),
        "y": _finite(xy[:, 1]),
        "xaxis": axes.xref,
        "yaxis": axes.yref,
        "name": label or "",
        "showlegend": label is not None,
        "opacity": float(line.get_alpha() if line.get_alpha() is not None else 1.0),
        "line": {
            "color": _color(line.get_color()),
            "width": float(line.get_linewidth()) * PX_PER_PT,
            "dash": _DASH.get(style, "solid"),
        },
    }
    if not has_line:
        trace["line"]["width"] = 0.0
    if has_marker:
        trace["marker"] = {
            "symbol": _SYMBOL[str(marker)],
            "size": float(line.get_markersize()) * PX_PER_PT,
            "color": _color(line.get_markerfacecolor()),
        }
    if not line.get_visible():
        trace["visible"] = False
    return trace


def _vertical(bars: LineCollection) -> bool:
    segs = bars.get_segments()
    return bool(segs) and all(np.isclose(seg[0][0], seg[-1][0]) for seg in segs)


def _error_array(axes: _Axes, trace: dict[str, Any], bars: LineCollection) -> list[float | None]:
    """Half-height of the drawn vertical bar at each point (matched by x; null where none is
    drawn or it is not finite). An asymmetric bar gives its upper half."""
    errs: list[float | None] = [None] * len(trace["x"])
    for seg in bars.get_segments():
        (x0, y0), (_, y1) = axes.to_data(bars, np.asarray(seg))
        for i, (x, y) in enumerate(zip(trace["x"], trace["y"], strict=True)):
            if x is not None and y is not None and math.isclose(x, x0, rel_tol=1e-9, abs_tol=1e-12):
                e = abs(max(y0, y1) - y)
                errs[i] = float(e) if math.isfinite(e) else None
    return errs


def _fill_trace(axes: _Axes, artist: Any, label: str | None) -> dict[str, Any]:
    if isinstance(artist, PolyCollection):
        paths = artist.get_paths()
        face = artist.get_facecolor()
        face = face[0] if len(face) else "none"
        gap = np.full((1, 2), np.nan)  # a null between the polygons: each closes on its own
        parts = [np.vstack([axes.to_data(artist, p.vertices), gap]) for p in paths]
        xy = np.concatenate(parts)[:-1] if parts else np.empty((0, 2))
        alpha = artist.get_alpha()
    else:  # Rectangle / Polygon patch (axvspan, axhspan): its transform maps its unit path
        xy = axes.to_data(artist, artist.get_path().vertices)
        face = artist.get_facecolor()
        alpha = artist.get_alpha()
    xy = np.asarray(xy, float).reshape(-1, 2)
    return {
        "type": "scatter",
        "mode": "lines",
        "x": _finite(xy[:, 0]),
        "y": _finite(xy[:, 1]),
        "xaxis": axes.xref,
        "yaxis": axes.yref,
        "fill": "toself",
        "fillcolor": _rgba(face, alpha),
        "line": {"width": 0.0},
        "hoverinfo": "skip",
        "name": label or "",
        "showlegend": label is not None,
    }


def _text_annotation(axes: _Axes, t: Text, renderer: Any) -> dict[str, Any] | None:
    text = t.get_text()
    if not text or not t.get_visible():
        return None
    box = t.get_window_extent(renderer)
    ((x, y),) = axes.ax.transData.inverted().transform([[box.x0, box.y0]])
    return {
        "text": text,
        "x": float(x),
        "y": float(y),
        "xref": axes.xref,
        "yref": axes.yref,
        "xanchor": "left",
        "yanchor": "bottom",
        "showarrow": False,
        "font": {"size": float(t.get_fontsize()) * PX_PER_PT, "color": _color(t.get_color())},
    }


def _axis(ax: Axes, which: str, domain: tuple[float, float], anchor: str) -> dict[str, Any]:
    scale = ax.get_xscale() if which == "x" else ax.get_yscale()
    if scale not in ("linear", "log"):
        raise ValueError(f"figure_plotly: axis scale {scale!r} is not supported")
    lo, hi = ax.get_xlim() if which == "x" else ax.get_ylim()
    rng = [math.log10(lo), math.log10(hi)] if scale == "log" else [float(lo), float(hi)]
    label = ax.get_xlabel() if which == "x" else ax.get_ylabel()
    out: dict[str, Any] = {
        "domain": [round(domain[0], 4), round(domain[1], 4)],
        "anchor": anchor,
        "range": rng,
        "type": scale,
        "title": {"text": label},
        "showgrid": True,
        "zeroline": False,
    }
    if scale == "log":
        out["dtick"] = 1
        out["exponentformat"] = "power"
    return out


def figure_to_plotly(fig: Figure) -> dict[str, Any]:
    """The drawn ``fig`` as a Plotly figure dict ``{"data": [...], "layout": {...}}``."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # lays the figure out: limits, positions and text extents are final
    renderer = canvas.get_renderer()
    data: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []
    layout: dict[str, Any] = {
        "width": round(fig.get_figwidth() * PX_PER_IN),
        "height": round(fig.get_figheight() * PX_PER_IN),
        "margin": {"l": 8, "r": 8, "t": 8, "b": 8},
        "hovermode": "closest",
        "showlegend": False,
        "legend": {"orientation": "h", "x": 0.0, "y": -0.12, "yanchor": "top"},
    }
    drawn: set[int] = set()
    all_axes = [_Axes(ax, i) for i, ax in enumerate(fig.axes)]
    for axes in all_axes:
        ax = axes.ax
        pos = ax.get_position()
        layout[f"xaxis{axes.suffix}"] = _axis(ax, "x", (pos.x0, pos.x1), axes.yref)
        layout[f"yaxis{axes.suffix}"] = _axis(ax, "y", (pos.y0, pos.y1), axes.xref)
        for other in all_axes:
            if other is not axes and ax.get_shared_x_axes().joined(ax, other.ax):
                if all_axes.index(other) < all_axes.index(axes):
                    layout[f"xaxis{axes.suffix}"]["matches"] = other.xref
                    break
        for container in ax.containers:
            if not isinstance(container, ErrorbarContainer):
                raise ValueError(f"figure_plotly: {type(container).__name__} is not supported")
            line, caps, bars = container.lines
            trace = _line_trace(axes, line, _shown_label(container.get_label()))
            vertical = [b for b in bars if isinstance(b, LineCollection) and _vertical(b)]
            if vertical:
                trace["error_y"] = {
                    "type": "data",
                    "array": _error_array(axes, trace, vertical[0]),
                    "visible": True,
                    "color": trace["line"]["color"],
                    "thickness": trace["line"]["width"] or 1.0,
                }
            data.append(trace)
            drawn.update(id(a) for a in (line, *caps, *bars) if a is not None)
        for line in ax.get_lines():
            if id(line) not in drawn:
                data.append(_line_trace(axes, line, _shown_label(line.get_label())))
        for coll in ax.collections:
            if id(coll) in drawn:
                continue
            if not isinstance(coll, PolyCollection):
                raise ValueError(f"figure_plotly: {type(coll).__name__} is not supported")
            data.insert(0, _fill_trace(axes, coll, _shown_label(coll.get_label())))
        for patch in ax.patches:
            if not isinstance(patch, Rectangle | Polygon):
                raise ValueError(f"figure_plotly: {type(patch).__name__} is not supported")
            data.insert(0, _fill_trace(axes, patch, _shown_label(patch.get_label())))
        for t in ax.texts:
            if not isinstance(t, Annotation | Text):  # pragma: no cover
                raise ValueError(f"figure_plotly: {type(t).__name__} is not supported")
            if (a := _text_annotation(axes, t, renderer)) is not None:
                annotations.append(a)
        title = ax.get_title()
        if title:
            annotations.append(
                {
                    "text": f"<b>{title}</b>",
                    "x": 0.5,
                    "y": 1.0,
                    "xref": f"{axes.xref} domain",
                    "yref": f"{axes.yref} domain",
                    "xanchor": "center",
                    "yanchor": "bottom",
                    "showarrow": False,
                }
            )
    # one legend entry per name (a label repeated over panels is one entry, as matplotlib's
    # figure legend and Plotly's legend groups show it): the first trace of a name shows it
    named: set[str] = set()
    for t in data:
        if t.get("showlegend"):
            t["legendgroup"] = t["name"]
            t["showlegend"] = t["name"] not in named
            named.add(t["name"])
    # a figure-level legend may name proxy entries drawn nowhere: legend-only traces
    for legend in fig.legends:
        for handle, text in zip(legend.legend_handles, legend.get_texts(), strict=False):
            name = text.get_text()
            if name in named or not isinstance(handle, Line2D):
                continue
            proxy = _line_trace(all_axes[0], handle, name) if all_axes else None
            if proxy is not None:
                proxy.update(x=[None], y=[None], hoverinfo="skip", legendgroup=name)
                data.append(proxy)
                named.add(name)
    layout["showlegend"] = bool(named)
    layout["annotations"] = annotations
    return {"data": data, "layout": layout}


def figure_json(fig: Figure) -> bytes:
    """:func:`figure_to_plotly` as UTF-8 JSON bytes (strict JSON: no NaN)."""
    return json.dumps(figure_to_plotly(fig), allow_nan=False, separators=(",", ":")).encode()


__all__ = ["PX_PER_IN", "figure_json", "figure_to_plotly"]
