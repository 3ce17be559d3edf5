"""The replication's figures as files (paper Fig. 8, 9 and 10 equivalents).

Drawn by the report's figure module (:mod:`app.reports.figures`), so ``replicate``'s files and
the PDF report show the same figures; the format follows the file's extension (``.png``,
``.svg``, ``.pdf`` or ``.json`` for Plotly JSON). Every axis is labelled with units.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .analysis.iso15066 import DEFAULT_REGION, get_region
from .campaigns import EVALUATION_SPEED_DEG_S, CampaignResult
from .nn.cv import CVResult
from .reports import figures
from .reports.data import Trace


def _write(data: bytes, path: Path) -> Path:
    path = Path(path)
    path.write_bytes(data)
    return path


def _fmt(path: Path) -> str:
    ext = Path(path).suffix.lstrip(".").lower()
    by_ext = {e: f for f, e in figures.EXTENSIONS.items()}
    if ext not in by_ext:
        raise ValueError(f"{path}: a figure file ends in one of {tuple(by_ext)}")
    return by_ext[ext]


def plot_fig8(cv: CVResult, path: Path) -> Path:
    """Cross-validated MSE ((°/s)², log scale) vs L-BFGS iteration."""
    return _write(figures.cv_curve_svg(cv.to_dict(), fmt=_fmt(path)), path)


def campaign_traces(ev: CampaignResult, drifts: Sequence[float] = (0.0, 30.0, 90.0)) -> list[Trace]:
    """The first repetition of each of ``drifts`` (mA/s), compensation off and on."""
    out = []
    for i, (spec, rec, m) in enumerate(zip(ev.specs, ev.recordings, ev.metrics, strict=True)):
        if spec.drift_ma_s not in drifts or spec.repetition != 0:
            continue
        out.append(
            Trace.of_recording(
                rec,
                run_id=i,
                speed_deg_s=spec.speed_deg_s,
                drift_ma_s=spec.drift_ma_s,
                compensation=spec.compensation,
                stop_current_a=spec.stop_current_a,
                stop_signal=spec.stop_signal,
                stop_time_s=rec.stop_time_s,
                contact_time_s=m.contact_time_s,
            )
        )
    return out


def plot_fig9(ev: CampaignResult, path: Path, drifts=(0.0, 30.0, 90.0)) -> Path:
    """Representative traces: filtered current (top) and sensor force (bottom), comp off/on."""
    region = get_region(DEFAULT_REGION)
    return _write(figures.fig9_svg(campaign_traces(ev, drifts), region, fmt=_fmt(path)), path)


def plot_fig10(conditions: list[dict], path: Path, region_id: str = DEFAULT_REGION) -> Path:
    """Steady-state force and deformation vs drift rate, ±1 SD error bars, with the region's
    quasi-static limit when the forces come near it."""
    rows = [{"speed_deg_s": EVALUATION_SPEED_DEG_S, **c} for c in conditions]
    fig = figures.fig10_svg(rows, get_region(region_id), fmt=_fmt(path))
    return _write(fig, path)
