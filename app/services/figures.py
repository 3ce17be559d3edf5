"""The "give me that figure" use case: a campaign's report figures in any format of the figure
module (SVG, PNG, PDF or Plotly JSON), drawn from the same data as the PDF report's.

``fig10`` (steady-state force and deformation vs drift rate), ``allowable-drift`` (current vs
force with the fit, its band and the currents at the limit) and ``fig9`` (representative
current and force traces) — the report's Figures 1–3 — read only stored results (run metrics
and the representative runs' series), so they are drawn inside the request.
"""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy.orm import Session

from app.analysis.iso15066 import DEFAULT_REGION, get_region
from app.jobs import campaigns as cj
from app.reports import formats
from app.services import summaries
from app.storage import repository as repo

#: Campaign figure names, as the API spells them.
CAMPAIGN_FIGURES = ("fig10", "allowable-drift", "fig9")


class FigureUnavailable(ValueError):
    """The campaign has no data for this figure yet (e.g. no done run); says why."""


def campaign_figure(session: Session, campaign_id: int, name: str, fmt: str) -> bytes:
    """The campaign's figure ``name`` (:data:`CAMPAIGN_FIGURES`) as ``fmt``
    (:data:`app.reports.formats.FORMATS`). NotFoundError for an unknown campaign; ValueError
    for an unknown name or format; :class:`FigureUnavailable` when there is nothing to draw."""
    if name not in CAMPAIGN_FIGURES:
        raise ValueError(f"figure must be one of {CAMPAIGN_FIGURES}, got {name!r}")
    if fmt not in formats.FORMATS:
        raise ValueError(f"format must be one of {formats.FORMATS}, got {fmt!r}")
    campaign = repo.get_campaign(session, campaign_id)
    runs = cj.latest_attempts(cj.all_runs(session, campaign_id))
    region = get_region(campaign.body_region or DEFAULT_REGION)
    draw: dict[str, Callable[[], bytes]] = {
        "fig10": lambda: _fig10(runs, region, fmt),
        "allowable-drift": lambda: _allowable(runs, region.region_id, fmt),
        "fig9": lambda: _fig9(session, runs, region, fmt),
    }
    try:
        return draw[name]()
    except FigureUnavailable:
        raise
    except (ValueError, FloatingPointError) as exc:  # data the figure cannot show: say so
        raise FigureUnavailable(f"{name} cannot be drawn from these runs: {exc}") from exc


def _fig10(runs, region, fmt: str) -> bytes:
    from app.reports import figures  # matplotlib: loaded when a figure is first drawn

    rows = summaries.condition_table(runs, region.region_id)
    if not any(r.get("force_mean_n") is not None for r in rows):
        raise FigureUnavailable("no condition has a valid done run yet")
    return figures.fig10_svg(rows, region, fmt=fmt)


def _allowable(runs, region_id: str, fmt: str) -> bytes:
    from app.reports import figures

    try:
        result = summaries.allowable_drift(runs, region_id)
    except (ValueError, ZeroDivisionError, FloatingPointError) as exc:
        raise FigureUnavailable(f"no allowable-drift fit: {exc}") from None
    return figures.allowable_drift_svg(result, fmt=fmt)


def _fig9(session: Session, runs, region, fmt: str) -> bytes:
    from app.reports import figures
    from app.reports.gather import representative_runs, trace_of

    traces = [t for t in (trace_of(session, r) for r in representative_runs(runs)) if t]
    if not traces:
        raise FigureUnavailable("no done run with a recording yet")
    return figures.fig9_svg(traces, region, fmt=fmt)


__all__ = ["CAMPAIGN_FIGURES", "FigureUnavailable", "campaign_figure"]
