"""PDF compliance export: gather a campaign's or a run's data, render it to PDF.

:func:`campaign_report_pdf` / :func:`run_report_pdf` are the whole pipeline;
:mod:`app.reports.gather` reads the store, :mod:`app.reports.pdf` is pure (data in, bytes out).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

from app.reports.data import ReportData
from app.reports.gather import campaign_report_data, git_commit, run_report_data


def __getattr__(name: str) -> Any:
    # the renderer (fpdf2, matplotlib: ≈ 1 s to import) loads when a PDF is first drawn, not
    # when the web app or the CLI starts
    if name == "render_pdf":
        from app.reports.pdf import render_pdf

        return render_pdf
    raise AttributeError(f"module 'app.reports' has no attribute {name!r}")


__all__ = [
    "ReportData",
    "campaign_report_data",
    "campaign_report_pdf",
    "git_commit",
    "render_pdf",
    "run_report_data",
    "run_report_pdf",
]


def campaign_report_pdf(
    session: Session,
    campaign_id: int,
    *,
    generated_at: datetime | None = None,
    compare_with: int | None = None,
    overlay_runs: list[int] | None = None,
    overlay_align: str = "contact",
) -> tuple[ReportData, bytes]:
    """The campaign's report data and PDF bytes (NotFoundError for an unknown id); with
    ``compare_with`` a section compares this campaign against that one, with ``overlay_runs``
    a section overlays those runs at ``overlay_align`` (OverlayError for a bad alignment)."""
    data = campaign_report_data(
        session,
        campaign_id,
        generated_at=generated_at,
        compare_with=compare_with,
        overlay_runs=overlay_runs,
        overlay_align=overlay_align,
    )
    from app.reports.pdf import render_pdf

    return data, render_pdf(data)


def run_report_pdf(
    session: Session, run_id: int, *, generated_at: datetime | None = None
) -> tuple[ReportData, bytes]:
    """The run's report data and PDF bytes (NotFoundError for an unknown id)."""
    from app.reports.pdf import render_pdf

    data = run_report_data(session, run_id, generated_at=generated_at)
    return data, render_pdf(data)
