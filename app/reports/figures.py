"""Report figures as SVG (vector) bytes — or PNG, PDF or Plotly figure JSON (``fmt=``): Fig.
9/10-style plots, allowable drift, CV curve, mismatch overlays. The one figure module: the PDF
report embeds their SVG, the CLI's ``replicate`` writes their PNG (:mod:`app.plots`), the API's
``/figures/`` endpoints serve any of the four (``fmt="plotly"``: the same drawing read back as
Plotly JSON by :mod:`app.reports.figure_plotly`).

Pure: data in, bytes out. Figures are drawn at their printed size (``WIDTH_IN``, the PDF's
text width) with small type so they embed at 1:1. Text is converted to paths (``svg.fonttype``
``"path"``) so the PDF needs no extra fonts; long traces are min/max-decimated to at most
:data:`MAX_POINTS` per line (the extremes survive, so peaks are drawn faithfully).
"""

from __future__ import annotations

import functools
import io
import itertools
import math
import re
import textwrap
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from app.analysis.iso15066 import BodyRegion
from app.reports.data import Trace
from app.reports.figure_plotly import figure_json
from app.reports.formats import EXTENSIONS, FORMATS, MEDIA_TYPES  # noqa: F401 (re-exported)
from app.vocabulary import label

#: Printed width of a full-width figure, inches (the PDF's 180 mm text width).
WIDTH_IN = 180.0 / 25.4
#: Most points drawn per line.
MAX_POINTS = 1200

COLOR_OFF = "#b03a2e"
COLOR_ON = "#1f5fa8"
COLOR_LIMIT = "#222222"
COLOR_GREY = "#7f7f7f"

_RC = {
    "font.family": "DejaVu Sans",
    "font.size": 7.5,
    "axes.titlesize": 8.0,
    "axes.labelsize": 7.5,
    "legend.fontsize": 6.8,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "axes.linewidth": 0.6,
    "lines.linewidth": 0.9,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.35,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "svg.fonttype": "path",
    "svg.hashsalt": "driftguard-report",
    "legend.frameon": False,
    "legend.borderaxespad": 0.3,
}


#: rc_context changes matplotlib's global rcParams: one figure at a time.
_LOCK = threading.Lock()


#: Raster resolution of ``fmt="png"``, dots per inch (at the printed size).
PNG_DPI = 200


def _locked(fn: Callable[..., Figure]) -> Callable[..., bytes]:
    """A figure function: draws a :class:`Figure` under the report style, one at a time
    (rc_context is global), and encodes it as ``fmt`` (:data:`FORMATS`, default ``svg``)."""

    @functools.wraps(fn)
    def wrapper(*args, fmt: str = "svg", **kwargs) -> bytes:
        if fmt not in FORMATS:
            raise ValueError(f"figure format must be one of {FORMATS}, got {fmt!r}")
        with _LOCK, rc_context(_RC):
            return _encode(fn(*args, **kwargs), fmt)

    return wrapper


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, ...]:
    """Min/max decimation to at most ``max_points`` points (pairs per bucket, in time order);
    non-finite values are dropped first."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size <= max_points:
        return t, y
    buckets = max(1, max_points // 2)
    edges = np.linspace(0, t.size, buckets + 1).astype(int)
    idx: list[int] = []
    for a, b in itertools.pairwise(edges):
        if b <= a:
            continue
        seg = y[a:b]
        i_min, i_max = a + int(np.argmin(seg)), a + int(np.argmax(seg))
        idx.extend(sorted({i_min, i_max}))
    sel = np.asarray(idx, dtype=int)
    return t[sel], y[sel]


def _svg(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    text = buf.getvalue().decode("utf-8")
    # fpdf2 ignores <metadata> with a warning; the PDF has its own metadata.
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)
    return text.encode("utf-8")


def _encode(fig: Figure, fmt: str) -> bytes:
    if fmt == "svg":
        return _svg(fig)
    if fmt == "plotly":
        return figure_json(fig)
    buf = io.BytesIO()
    meta = {"Software": None} if fmt == "png" else {"Creator": None, "CreationDate": None}
    fig.savefig(buf, format=fmt, dpi=PNG_DPI, metadata=meta)
    return buf.getvalue()


def _finish(fig: Figure) -> Figure:
    fig.align_ylabels()
    return fig


def _label(comp: bool) -> str:
    return "compensation on" if comp else "compensation off"


def _nan(value: Any) -> float:
    return float("nan") if value is None else float(value)


@_locked
def fig10_svg(conditions: Sequence[dict[str, Any]], region: BodyRegion) -> Figure:
    """Fig. 10 style: steady-state force (N) and deformation (mm) vs drift rate (mA/s),
    compensation off/on, mean ± 1 SD; the quasi-static limit is noted in the title."""
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 2.6), layout="constrained")
        ax_f, ax_d = fig.subplots(1, 2)
        for comp, color, marker in ((False, COLOR_OFF, "o"), (True, COLOR_ON, "s")):
            rows = sorted(  # a condition whose runs are all invalid has no mean to plot
                (
                    c
                    for c in conditions
                    if bool(c["compensation"]) == comp and c.get("force_mean_n") is not None
                ),
                key=lambda c: (c["speed_deg_s"], c["drift_ma_s"]),
            )
            if not rows:
                continue
            for speed in sorted({r["speed_deg_s"] for r in rows}):
                rs = [r for r in rows if r["speed_deg_s"] == speed]
                d = [r["drift_ma_s"] for r in rs]
                label = _label(comp)
                if len({r["speed_deg_s"] for r in rows}) > 1:
                    label += f", {speed:g} °/s"
                kw = {"marker": marker, "ms": 3.5, "capsize": 3, "color": color, "label": label}
                ax_f.errorbar(
                    d, [r["force_mean_n"] for r in rs], [r["force_sd_n"] for r in rs], **kw
                )
                ax_d.errorbar(
                    d,
                    [r["deformation_mean_mm"] for r in rs],
                    [r["deformation_sd_mm"] for r in rs],
                    **kw,
                )
        ax_f.set_ylabel("steady-state force (N)")
        ax_d.set_ylabel("steady-state deformation (mm)")
        limit = region.force_quasi_static_n
        top = max(
            (
                c["force_mean_n"] + (c["force_sd_n"] or 0.0)
                for c in conditions
                if c.get("force_mean_n") is not None
            ),
            default=0.0,
        )
        if top >= 0.6 * limit:
            ax_f.axhline(limit, color=COLOR_LIMIT, ls="--", lw=0.8, label=f"limit {limit:g} N")
            ax_f.set_title(f"Steady-state force (quasi-static limit {limit:g} N)")
        else:
            ax_f.set_title(f"Steady-state force (quasi-static limit {limit:g} N, above the range)")
        ax_d.set_title("Deformation of the surrogate")
        for ax in (ax_f, ax_d):
            ax.set_xlabel("injected current drift rate (mA/s)")
            ax.grid(True)
            ax.legend(loc="best")
        return _finish(fig)


@_locked
def fig9_svg(traces: Sequence[Trace], region: BodyRegion) -> Figure:
    """Fig. 9 style: filtered current (top) and sensor force (bottom) vs time, one column per
    drift rate, compensation off/on overlaid; stop threshold and stop commands marked."""
    drifts = sorted({tr.drift_ma_s for tr in traces})
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 3.9), layout="constrained")
        axes = np.atleast_2d(fig.subplots(2, max(1, len(drifts)), sharex=True, squeeze=False))
        for col, drift in enumerate(drifts):
            ax_i, ax_f = axes[0, col], axes[1, col]
            threshold = None
            for tr in (t for t in traces if t.drift_ma_s == drift):
                color = COLOR_ON if tr.compensation else COLOR_OFF
                ax_i.plot(
                    *decimate(tr.t_s, tr.current_filt_a), color=color, label=_label(tr.compensation)
                )
                ax_f.plot(
                    *decimate(tr.sensor_t_s, tr.force_n), color=color, label=_label(tr.compensation)
                )
                threshold = tr.stop_current_a
                if tr.stop_time_s is not None and math.isfinite(tr.stop_time_s):
                    for ax in (ax_i, ax_f):
                        ax.axvline(tr.stop_time_s, color=color, ls=":", lw=0.7)
            if threshold is not None:
                ax_i.axhline(
                    threshold,
                    color=COLOR_LIMIT,
                    ls="--",
                    lw=0.7,
                    label=f"stop threshold {threshold:g} A",
                )
            ax_i.set_title(f"drift {drift:g} mA/s")
            ax_f.set_xlabel("time from run start (s)")
            for ax in (ax_i, ax_f):
                ax.grid(True)
        axes[0, 0].set_ylabel("filtered joint-1 current (A)")
        axes[1, 0].set_ylabel("sensor force (N)")
        handles = [
            Line2D([], [], color=COLOR_OFF, label=_label(False)),
            Line2D([], [], color=COLOR_ON, label=_label(True)),
            Line2D([], [], color=COLOR_LIMIT, ls="--", lw=0.7, label="stop threshold"),
            Line2D([], [], color=COLOR_GREY, ls=":", lw=0.8, label="stop command"),
        ]
        fig.legend(handles=handles, loc="outside upper center", ncols=4)
        del region
        return _finish(fig)


@_locked
def run_traces_svg(tr: Trace, region: BodyRegion, transient_window_s: float) -> Figure:
    """One run: currents, velocities, force (with the body-region limits and the transient
    window) and deformation vs time."""
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 6.4), layout="constrained")
        ax_i, ax_v, ax_f, ax_d = fig.subplots(4, 1, sharex=True)
        ax_i.plot(
            *decimate(tr.t_s, tr.current_raw_a),
            color="#bbbbbb",
            lw=0.6,
            label=label("robot.actual_current_0"),
        )
        ax_i.plot(
            *decimate(tr.t_s, tr.current_meas_a),
            color="#7a4fa3",
            lw=0.7,
            label=label("controller.current_meas_a"),
        )
        ax_i.plot(
            *decimate(tr.t_s, tr.current_filt_a),
            color=COLOR_OFF,
            label=label("controller.current_filtered_a"),
        )
        ax_i.axhline(
            tr.stop_current_a,
            color=COLOR_LIMIT,
            ls="--",
            lw=0.7,
            label=f"stop threshold {tr.stop_current_a:g} A ({tr.stop_signal} signal)",
        )
        ax_i.set_ylabel("joint-1 current (A)")
        ax_v.plot(
            *decimate(tr.t_s, tr.v_cmd_deg_s),
            color=COLOR_GREY,
            lw=0.7,
            label=label("controller.v_cmd_deg_s"),
        )
        ax_v.plot(
            *decimate(tr.t_s, tr.v_meas_deg_s), color=COLOR_ON, label=label("robot.actual_qd_0")
        )
        if np.isfinite(tr.v_pred_deg_s).any():
            ax_v.plot(
                *decimate(tr.t_s, tr.v_pred_deg_s),
                color="#2e8b57",
                lw=0.8,
                ls="-.",
                label=label("controller.v_pred_deg_s"),
            )
        ax_v.set_ylabel("joint-1 speed (°/s)")
        ax_f.plot(
            *decimate(tr.sensor_t_s, tr.force_n), color="#222222", label=label("derived.force_n")
        )
        fmax = float(np.nanmax(tr.force_n)) if tr.force_n.size else 0.0
        if region.force_quasi_static_n <= 1.6 * max(fmax, 1.0):
            ax_f.axhline(
                region.force_quasi_static_n,
                color=COLOR_OFF,
                ls="--",
                lw=0.8,
                label=f"quasi-static limit {region.force_quasi_static_n:g} N",
            )
        ax_f.set_title(
            f"{region.name}: quasi-static limit {region.force_quasi_static_n:g} N"
            + (
                f", transient limit {region.force_transient_n:g} N"
                if region.force_transient_n
                else ", transient contact not permissible"
            ),
            loc="left",
        )
        if tr.contact_time_s is not None and math.isfinite(tr.contact_time_s):
            ax_f.axvspan(
                tr.contact_time_s,
                tr.contact_time_s + transient_window_s,
                color="#f0c36d",
                alpha=0.35,
                lw=0,
                label=f"transient window {transient_window_s:g} s",
            )
        ax_f.set_ylabel("force (N)")
        ax_d.plot(
            *decimate(tr.sensor_t_s, tr.deformation_mm),
            color="#555555",
            label=label("derived.deformation_mm"),
        )
        ax_d.set_ylabel("deformation (mm)")
        ax_d.set_xlabel("time from run start (s)")
        for ax in (ax_i, ax_v, ax_f, ax_d):
            if tr.stop_time_s is not None and math.isfinite(tr.stop_time_s):
                ax.axvline(tr.stop_time_s, color=COLOR_OFF, ls=":", lw=0.8)
            ax.grid(True)
            ax.legend(loc="best", ncols=2, frameon=True, framealpha=0.9, edgecolor="none")
        if tr.stop_time_s is not None and math.isfinite(tr.stop_time_s):
            ax_i.annotate(
                f"stop command {tr.stop_time_s:.2f} s",
                (tr.stop_time_s, tr.stop_current_a),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=6.3,
                color=COLOR_OFF,
            )
        return _finish(fig)


@_locked
def allowable_drift_svg(result: dict[str, Any]) -> Figure:
    """Steady-state current vs steady-state force of the uncompensated runs, the OLS fit
    extrapolated to the limit, the 95 % prediction band and the currents at the limit."""
    pts = result.get("points", [])
    f = np.array([p["force_n"] for p in pts], dtype=float)
    cur = np.array([p["current_a"] for p in pts], dtype=float)
    slope, intercept = float(result["slope_a_per_n"]), float(result["intercept_a"])
    limit = float(result["limit_n"])
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 2.8), layout="constrained")
        ax = fig.subplots()
        x = np.linspace(min(float(f.min()) if f.size else 0.0, limit) * 0.9, limit * 1.05, 200)
        if f.size > 2:
            n = f.size
            resid = cur - (slope * f + intercept)
            s = math.sqrt(float(np.sum(resid**2)) / (n - 2))
            sxx = float(np.sum((f - f.mean()) ** 2))
            from scipy import stats

            tq = float(stats.t.ppf(0.5 + float(result.get("confidence", 0.95)) / 2, n - 2))
            hw = tq * s * np.sqrt(1 + 1 / n + (x - f.mean()) ** 2 / sxx)
            ax.fill_between(
                x,
                slope * x + intercept - hw,
                slope * x + intercept + hw,
                color=COLOR_ON,
                alpha=0.12,
                lw=0,
                label=f"{100 * float(result.get('confidence', 0.95)):g} % prediction band",
            )
        ax.plot(
            x,
            slope * x + intercept,
            color=COLOR_ON,
            label=f"fit I = {slope:.4f}·F + {intercept:.3f} A (R² {_nan(result.get('r2')):.3f})",
        )
        drifts = sorted({p["drift_ma_s"] for p in pts})
        cmap = ["#b03a2e", "#d35400", "#7d3c98", "#117a65", "#2e4053", "#b7950b"]
        for i, d in enumerate(drifts):
            sel = [j for j, p in enumerate(pts) if p["drift_ma_s"] == d]
            ax.plot(
                f[sel],
                cur[sel],
                "o",
                ms=3.5,
                color=cmap[i % len(cmap)],
                label=f"runs at {d:g} mA/s",
            )
        ax.axvline(limit, color=COLOR_LIMIT, ls="--", lw=0.8, label=f"limit {limit:g} N")
        i0 = _nan(result.get("i_ss0_a"))
        ax.axhline(i0, color=COLOR_GREY, ls=":", lw=0.8, label=f"I_ss(0) = {i0:.3f} A")
        ax.plot(
            [limit], [float(result["current_at_limit_a"])], "x", color=COLOR_LIMIT, ms=6, mew=1.2
        )
        cons = result.get("conservative_current_at_limit_a")
        if cons is not None:
            ax.plot(
                [limit],
                [float(cons)],
                "+",
                color=COLOR_OFF,
                ms=8,
                mew=1.2,
                label="conservative current at limit",
            )
        ax.set_xlabel("steady-state contact force F (N)")
        ax.set_ylabel("steady-state measured current I_ss (A)")
        ax.grid(True)
        ax.legend(loc="lower left", ncols=2)
        return _finish(fig)


@_locked
def comparison_svg(cmp: dict[str, Any]) -> Figure:
    """Campaign against campaign: steady-state force (N, mean ± 1 SD) against drift rate
    (mA/s) per compensation mode, campaign A dashed, B solid, with each side's region limit."""
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 2.6), layout="constrained")
        ax = fig.subplots()
        for side, ls, marker in (("a", "--", "o"), ("b", "-", "s")):
            for comp, color in ((False, COLOR_OFF), (True, COLOR_ON)):
                pts = sorted(
                    (r["drift_ma_s"], r[side]["force_mean_n"], r[side]["force_sd_n"] or 0.0)
                    for r in cmp["conditions"]
                    if r["compensation"] == comp
                    and r[side] is not None
                    and r[side]["force_mean_n"] is not None
                )
                if not pts:
                    continue
                d, f, sd = zip(*pts, strict=True)
                ax.errorbar(
                    d,
                    f,
                    sd,
                    ls=ls,
                    marker=marker,
                    ms=3.5,
                    capsize=3,
                    color=color,
                    label=f"{side.upper()}: campaign {cmp[side]['campaign_id']}, {_label(comp)}",
                )
        limits = {
            cmp[side]["force_limit_n"]: cmp[side]["force_limit_label"]
            for side in ("a", "b")
            if cmp[side].get("force_limit_n") is not None
        }
        for value, text in sorted(limits.items()):
            ax.axhline(value, color=COLOR_LIMIT, ls="--", lw=0.8, label=text)
        ax.set_xlabel("injected current drift rate (mA/s)")
        ax.set_ylabel("steady-state force (N)")
        ax.grid(True)
        ax.legend(loc="best")
        return _finish(fig)


#: Line colours of overlaid runs (one per run, in the order asked; as the web overlay).
OVERLAY_COLORS = (
    "#1f5fa8",
    "#d9730d",
    "#2e8540",
    "#b03a2e",
    "#6f42c1",
    "#138d90",
    "#7f7f7f",
    "#222222",
)
_ZERO = {"start": "run start", "contact": "first contact", "stop": "stop command"}


@_locked
def overlay_svg(overlay: dict[str, Any]) -> Figure:
    """Runs overlaid (:func:`app.services.compare.run_overlay`): measured current (A), contact
    force (N, with each tested region's quasi-static limit) and joint-1 position (°) against
    time (s) from each run's start, first contact or stop command; one colour per run."""
    rows = ("current", "force", "position")
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 5.2), layout="constrained")
        axes = fig.subplots(3, 1, sharex=True)
        for i, run in enumerate(overlay["runs"]):
            color = OVERLAY_COLORS[i % len(OVERLAY_COLORS)]
            for ax, ch in zip(axes, rows, strict=True):
                d = run["channels"][ch]
                ax.plot(
                    *decimate(np.asarray(d["t_s"], float), [_nan(v) for v in d["values"]]),
                    color=color,
                    lw=0.9,
                    label=f"run {run['run_id']}" if ch == "current" else None,
                )
        for limit in overlay.get("force_limits") or []:
            axes[1].axhline(limit["force_n"], color=COLOR_LIMIT, ls="--", lw=0.7)
            axes[1].annotate(
                limit["label"],
                (1.0, limit["force_n"]),
                xycoords=("axes fraction", "data"),
                ha="right",
                va="bottom",
                fontsize=6,
            )
        units = overlay["units"]
        for ax, ch in zip(axes, rows, strict=True):
            ax.set_ylabel(textwrap.fill(f"{overlay['labels'][ch]} ({units[ch]})", 24))
            ax.grid(True)
        fig.align_ylabels(axes)
        axes[-1].set_xlabel(f"time from {_ZERO.get(overlay['align'], overlay['align'])} (s)")
        if overlay["runs"]:
            fig.legend(loc="outside upper center", ncols=min(8, len(overlay["runs"])))
        return _finish(fig)


@_locked
def cv_curve_svg(cv: dict[str, Any]) -> Figure:
    """Fig. 8 style: cross-validated MSE ((°/s)², log scale) vs L-BFGS iteration."""
    it = np.asarray(cv.get("curve_iterations", []), dtype=float)
    mse = np.asarray(cv.get("curve_mse_deg2_s2", []), dtype=float)
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN * 0.62, 2.1), layout="constrained")
        ax = fig.subplots()
        ok = np.isfinite(mse) & (mse > 0)
        ax.semilogy(it[ok], mse[ok], color=COLOR_ON)
        ax.set_xlabel("L-BFGS iteration")
        ax.set_ylabel("CV MSE ((°/s)²)")
        ax.set_title(f"{int(cv.get('n_splits', 0))}-fold cross-validation ({cv.get('split', '')})")
        ax.grid(True, which="both")
        return _finish(fig)


_PHASE_SHADES = ("#ffffff", "#fdf0dc", "#fbe2c2", "#e4eff9", "#ebf6e7")


@_locked
def mismatch_overlay_svg(
    overlay: dict[str, Any],
    noise_floor: dict[str, float],
    units: dict[str, str],
    phases: dict[str, float] | None = None,
    channels: Sequence[str] = ("current", "sensor"),
) -> Figure:
    """Sim-vs-real mismatch of one run: per channel, the recording with the baseline twin and
    the twin with the named effects, and below it the residuals before/after in units of the
    noise σ (phases P2–P5 shaded)."""
    chans = [ch for ch in channels if isinstance(overlay.get(ch), dict)]
    with rc_context(_RC):
        fig = Figure(figsize=(WIDTH_IN, 1.9 * len(chans) + 0.4), layout="constrained")
        axes = fig.subplots(
            2 * len(chans), 1, sharex=True, gridspec_kw={"height_ratios": [2, 1] * len(chans)}
        )
        axes = np.atleast_1d(axes)
        bounds = None
        if phases:
            keys = ("t_P1", "t_P2", "t_P3", "t_P4", "t_P5", "t_end")
            if all(phases.get(k) is not None for k in keys):
                bounds = [float(phases[k]) for k in keys]
        for i, ch in enumerate(chans):
            d = overlay[ch]
            ax, axr = axes[2 * i], axes[2 * i + 1]
            t = np.asarray([_nan(v) for v in d["t_s"]])
            unit = units.get(ch, "")
            sigma = float(noise_floor.get(ch) or 1.0)
            for a in (ax, axr):
                if bounds:
                    for p in range(1, 5):
                        a.axvspan(bounds[p], bounds[p + 1], color=_PHASE_SHADES[p], lw=0)
                a.grid(True)
            ax.plot(
                *decimate(t, [_nan(v) for v in d["recorded"]]),
                color=COLOR_GREY,
                lw=0.7,
                label="recording",
            )
            ax.plot(
                *decimate(t, [_nan(v) for v in d["baseline"]]),
                color=COLOR_OFF,
                ls="--",
                label="baseline twin",
            )
            ax.plot(
                *decimate(t, [_nan(v) for v in d["final"]]), color=COLOR_ON, label="twin + effects"
            )
            ax.set_ylabel(f"{ch} ({unit})")
            ax.legend(loc="best", ncols=3, frameon=True, framealpha=0.9, edgecolor="none")
            rb = np.asarray([_nan(v) for v in d["residual_baseline"]]) / sigma
            rf = np.asarray([_nan(v) for v in d["residual_final"]]) / sigma
            axr.plot(*decimate(t, rb), color=COLOR_OFF, lw=0.6, label="before")
            axr.plot(*decimate(t, rf), color=COLOR_ON, lw=0.6, label="after")
            for y in (-3.0, 3.0):
                axr.axhline(y, color=COLOR_LIMIT, ls=":", lw=0.5)
            axr.set_ylabel("residual / σ")
            axr.legend(loc="best", ncols=2, frameon=True, framealpha=0.9, edgecolor="none")
        axes[-1].set_xlabel("time from run start (s)")
        return _finish(fig)
