"""The campaign report's overlay section (printed when the report was asked for one:
``report.pdf?overlay_runs=3,5,8&overlay_align=contact``): the runs, from this campaign or
others, on one figure aligned at their start, first contact or stop command. Kept apart from
:mod:`app.reports.pdf`, which calls :func:`render` with its document."""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.reports import figures

if TYPE_CHECKING:
    from app.reports.pdf import _Doc

#: How each alignment is said in the report.
ZERO = {"start": "run start", "contact": "first contact", "stop": "stop command"}


def render(pdf: _Doc, title: str) -> None:
    """Section ``title``: which runs, where each one's time zero lies, the figure."""
    ov = pdf.data.overlay
    assert ov is not None
    zero = ZERO.get(ov["align"], ov["align"])
    pdf.section(title)
    pdf.para(
        f"Runs overlaid with time zero at each run's {zero}: measured joint-1 current, contact "
        "force (with the quasi-static limit of each body region tested) and joint-1 position. "
        "Runs may come from other campaigns than this report's; each is named with its "
        "campaign. The traces are decimated for print (minima and maxima kept).",
        size=8,
    )
    rows = [
        [
            str(r["run_id"]),
            f"{r['campaign_id']} {r['campaign_name']}",
            r["label"].split(": ", 1)[-1],
            f"{r['t_ref_s']:.3f}",
        ]
        for r in ov["runs"]
    ]
    if rows:
        pdf.grid(
            ["Run", "Campaign", "Condition", f"{zero} at (s of the run)"],
            rows,
            [14, 58, 78, 30],
            align=["RIGHT", "LEFT", "LEFT", "RIGHT"],
            size=7,
        )
    for u in ov["unaligned"]:
        pdf.para(f"Run {u['run_id']} is not drawn: {u['reason']}.", size=8)
    if ov["runs"]:
        pdf.figure(
            figures.overlay_svg(ov),
            f"Runs {', '.join(str(r['run_id']) for r in ov['runs'])} overlaid, time from each "
            f"run's {zero} (s).",
        )
