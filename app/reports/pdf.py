"""PDF compliance report renderer (fpdf2): :class:`~app.reports.data.ReportData` in, bytes out.

Pure: no database, no HTTP, no clock, no git — everything printed comes from the data (the
gatherer in :mod:`app.reports.gather` fills it). Layout: A4 portrait, DejaVu Sans from
matplotlib's package data (so °, ±, ², Δ, μ print), numbered sections that are also PDF
bookmarks, a running header with the document id and a footer with the generation time and
"Page X of Y". Plots are SVG drawn by matplotlib and embedded as vector paths
(:mod:`app.reports.figures`), never as raster images.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import matplotlib
from fpdf import FPDF
from fpdf.enums import XPos, YPos
from fpdf.fonts import FontFace

from app.analysis.iso15066 import (
    FIELD_FORCE_QS,
    FIELD_FORCE_TR,
    FIELD_PRESSURES_QS,
    LIMIT_TABLE,
    BodyRegion,
)
from app.reports import compare_section, figures, overlay_section
from app.reports.data import CalibrationInfo, DeviceInfo, MismatchInfo, ReportData, RunSummary

_FONT_DIR = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
SANS = "DejaVu"
MONO = "DejaVuMono"

PAGE_W, MARGIN_L, MARGIN_R, MARGIN_T, MARGIN_B = 210.0, 15.0, 15.0, 20.0, 17.0
TEXT_W = PAGE_W - MARGIN_L - MARGIN_R

INK = (25, 25, 30)
MUTED = (105, 110, 120)
RULE = (170, 175, 185)
ACCENT = (22, 50, 92)
HEAD_FILL = (232, 236, 243)
ZEBRA = (247, 248, 250)
PASS_C = (0, 110, 55)
FAIL_C = (175, 20, 25)
WARN_C = (170, 95, 0)
WARN_FILL = (253, 243, 224)
NOTE_FILL = (238, 242, 248)

#: Section headings, in order (numbers are part of the heading text).
CAMPAIGN_SECTIONS: tuple[str, ...] = (
    "1 System under test",
    "2 Biofidelic measuring device and calibration",
    "3 Body region and ISO/TS 15066 limits",
    "4 Test protocol",
    "5 Results, verdicts and margins",
    "6 Force and current plots",
    "7 Allowable drift",
    "8 Velocity network model card",
    "9 Data integrity",
    "10 Sign-off",
)
#: The optional section printed (after the model card) when a mismatch analysis is stored.
MISMATCH_SECTION = "Sim-vs-real mismatch"
#: The optional section printed (before the data integrity) when runs are overlaid.
OVERLAY_SECTION = "Overlaid runs"


def sections_for(data: ReportData) -> tuple[str, ...]:
    """The numbered headings of ``data``'s report: :data:`CAMPAIGN_SECTIONS`, with
    ":data:`MISMATCH_SECTION`" inserted as section 9 when a mismatch analysis is stored, and a
    comparison section before the data integrity when the report compares two campaigns, and
    an overlay section after it when the report overlays runs."""
    if data.mismatch is None and data.comparison is None and data.overlay is None:
        return CAMPAIGN_SECTIONS
    titles = [t.split(" ", 1)[1] for t in CAMPAIGN_SECTIONS]
    extra = [] if data.mismatch is None else [MISMATCH_SECTION]
    if data.comparison is not None:
        extra.append(f"Comparison with campaign {data.comparison['a']['campaign_id']}")
    if data.overlay is not None:
        extra.append(OVERLAY_SECTION)
    titles = [*titles[:8], *extra, *titles[8:]]
    return tuple(f"{i + 1} {t}" for i, t in enumerate(titles))


# --- formatting ------------------------------------------------------------------------------

DASH = "—"


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def num(value: Any, digits: int = 1, unit: str = "", *, signed: bool = False) -> str:
    """A number with ``digits`` decimals and its unit, or a dash when not recorded."""
    if not _finite(value):
        return DASH
    text = f"{float(value):+.{digits}f}" if signed else f"{float(value):.{digits}f}"
    text = text.replace("-", "−")
    return f"{text} {unit}".rstrip()


def sci(value: Any, digits: int = 4, unit: str = "") -> str:
    """A number in engineering-friendly scientific notation (4 significant digits)."""
    if not _finite(value):
        return DASH
    text = f"{float(value):.{digits}g}".replace("-", "−")
    return f"{text} {unit}".rstrip()


def values(items: Iterable[Any], digits: int = 1, unit: str = "") -> str:
    """Distinct values as a comma list with one unit, e.g. ``0, 30, 60 mA/s``."""
    out = []
    for v in items:
        if isinstance(v, bool):
            out.append("on" if v else "off")
        elif _finite(v):
            f = float(v)
            out.append(f"{f:g}" if digits < 0 else f"{f:.{digits}f}")
        else:
            out.append(str(v))
    if not out:
        return "not recorded"
    return (", ".join(out) + (f" {unit}" if unit else "")).replace("-", "−")


def utc(ts: float | datetime | None) -> str:
    """Epoch seconds or a datetime as ``YYYY-MM-DD HH:MM:SS UTC``."""
    if ts is None:
        return DASH
    dt = ts if isinstance(ts, datetime) else datetime.fromtimestamp(float(ts), UTC)
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return dt.astimezone(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def pct(margin_n: Any, limit_n: Any) -> float | None:
    """Margin as % of the limit."""
    if not (_finite(margin_n) and _finite(limit_n)) or float(limit_n) == 0.0:
        return None
    return float(margin_n) / float(limit_n) * 100.0


def _svg_size_pt(svg: bytes) -> tuple[float, float]:
    head = svg[:2000].decode("utf-8", "replace")
    w = re.search(r'width="([\d.]+)pt"', head)
    h = re.search(r'height="([\d.]+)pt"', head)
    if not (w and h):
        return 1.0, 0.6
    return float(w.group(1)), float(h.group(1))


# --- the document ----------------------------------------------------------------------------


class _Doc(FPDF):
    """FPDF with the report's header, footer and building blocks."""

    def __init__(self, data: ReportData) -> None:
        super().__init__(orientation="P", unit="mm", format="A4")
        self.data = data
        self.sections = sections_for(data)
        self.set_margins(MARGIN_L, MARGIN_T, MARGIN_R)
        self.set_auto_page_break(True, MARGIN_B)
        self.add_font(SANS, "", _FONT_DIR / "DejaVuSans.ttf")
        self.add_font(SANS, "B", _FONT_DIR / "DejaVuSans-Bold.ttf")
        self.add_font(SANS, "I", _FONT_DIR / "DejaVuSans-Oblique.ttf")
        self.add_font(MONO, "", _FONT_DIR / "DejaVuSansMono.ttf")
        self.alias_nb_pages("{nb}")
        self.set_text_color(*INK)
        self.set_draw_color(*RULE)

    # running header / footer
    def header(self) -> None:
        if self.page_no() == 1:
            return
        self.set_y(9)
        self.set_font(SANS, "", 7.5)
        self.set_text_color(*MUTED)
        kind = "Campaign" if self.data.kind == "campaign" else "Run"
        self.cell(TEXT_W / 2, 4, f"DriftGuard · ISO/TS 15066 collision test report · {kind}")
        self.cell(TEXT_W / 2, 4, f"Document {self.data.document_id}", align="R")
        self.set_draw_color(*RULE)
        self.set_line_width(0.2)
        self.line(MARGIN_L, 14, PAGE_W - MARGIN_R, 14)
        self.set_text_color(*INK)
        self.set_y(MARGIN_T)

    def footer(self) -> None:
        self.set_y(-12)
        self.set_draw_color(*RULE)
        self.set_line_width(0.2)
        self.line(MARGIN_L, self.get_y() - 1.5, PAGE_W - MARGIN_R, self.get_y() - 1.5)
        self.set_font(SANS, "", 7)
        self.set_text_color(*MUTED)
        d = self.data
        left = (
            f"{d.document_id} · generated {utc(d.generated_at)} · DriftGuard "
            f"{d.software_version} (commit {d.git_commit[:12]})"
        )
        self.cell(TEXT_W * 0.8, 4, left)
        self.cell(TEXT_W * 0.2, 4, f"Page {self.page_no()} of {{nb}}", align="R")
        self.set_text_color(*INK)

    # blocks
    def section(self, title: str, keep: float = 30.0) -> None:
        """A numbered section heading; starts a new page unless ``keep`` mm fit below it."""
        if self.will_page_break(keep + 12):
            self.add_page()
        self.ln(3)
        self.start_section(title, level=0)
        self.set_font(SANS, "B", 12.5)
        self.set_text_color(*ACCENT)
        self.cell(0, 7, title, new_x=XPos.LMARGIN, new_y=YPos.NEXT)
        self.set_draw_color(*ACCENT)
        self.set_line_width(0.35)
        self.line(MARGIN_L, self.get_y(), PAGE_W - MARGIN_R, self.get_y())
        self.set_text_color(*INK)
        self.set_draw_color(*RULE)
        self.ln(2.5)

    def subsection(self, title: str, keep: float = 22.0) -> None:
        if self.will_page_break(keep):
            self.add_page()
        self.ln(1.5)
        self.start_section(title, level=1)
        self.set_font(SANS, "B", 9.5)
        self.set_text_color(*ACCENT)
        self.cell(0, 5.5, title, new_x=XPos.LMARGIN, new_y=YPos.NEXT)
        self.set_text_color(*INK)
        self.ln(0.5)

    def para(self, text: str, size: float = 8.5, style: str = "", color=INK) -> None:
        self.set_font(SANS, style, size)
        self.set_text_color(*color)
        self.multi_cell(0, size * 0.47, text, align="L", new_x=XPos.LMARGIN, new_y=YPos.NEXT)
        self.set_text_color(*INK)
        self.ln(1)

    def box(self, text: str, *, fill=NOTE_FILL, color=INK, title: str | None = None) -> None:
        self.set_font(SANS, "", 8)
        lines = self.multi_cell(TEXT_W - 6, 3.9, text, align="L", dry_run=True, output="LINES")
        h = 3.9 * len(lines) + 4 + (4.5 if title else 0)
        if self.will_page_break(h):
            self.add_page()
        x, y = self.get_x(), self.get_y()
        self.set_fill_color(*fill)
        self.set_draw_color(*color)
        self.set_line_width(0.25)
        self.rect(x, y, TEXT_W, h, style="DF")
        self.set_xy(x + 3, y + 2)
        if title:
            self.set_font(SANS, "B", 8.5)
            self.set_text_color(*color)
            self.cell(TEXT_W - 6, 4.5, title, new_x=XPos.LEFT, new_y=YPos.NEXT)
        self.set_font(SANS, "", 8)
        self.set_text_color(*INK)
        self.multi_cell(TEXT_W - 6, 3.9, text, align="L", new_x=XPos.LMARGIN, new_y=YPos.NEXT)
        self.set_draw_color(*RULE)
        self.set_y(y + h + 2)

    def kv(self, rows: Sequence[tuple[str, Any]], *, label_w: float = 0.32) -> None:
        """Two-column label/value table; a value may be ``(text, FontFace)``."""
        self.set_font(SANS, "", 8.3)
        self.set_fill_color(255, 255, 255)  # fpdf2 tables fill with the current fill colour
        with self.table(
            col_widths=(label_w, 1 - label_w),
            width=TEXT_W,
            first_row_as_headings=False,
            borders_layout="HORIZONTAL_LINES",
            text_align=("LEFT", "LEFT"),
            line_height=4.1,
            padding=(0.9, 1.2),
            align="LEFT",
        ) as table:
            for label, value in rows:
                row = table.row()
                row.cell(label, style=FontFace(color=MUTED, emphasis="B"))
                if isinstance(value, tuple):
                    row.cell(value[0], style=value[1])
                else:
                    row.cell(str(value))
        self.ln(2)

    def grid(
        self,
        headings: Sequence[str],
        rows: Sequence[Sequence[Any]],
        widths: Sequence[float],
        *,
        align: Sequence[str] | None = None,
        size: float = 7.0,
        mono_cols: Sequence[int] = (),
        font_size_mono: float = 6.0,
        padding: tuple[float, float] = (0.7, 0.9),
    ) -> None:
        """A data table with a shaded heading row (repeated after page breaks) and zebra
        rows. A cell may be ``(text, FontFace)``."""
        self.set_font(SANS, "", size)
        self.set_fill_color(255, 255, 255)
        align = align or ["LEFT"] * len(headings)
        with self.table(
            col_widths=tuple(widths),
            width=TEXT_W,
            headings_style=FontFace(
                emphasis="B", fill_color=HEAD_FILL, color=ACCENT, size_pt=size - 0.4
            ),
            borders_layout="HORIZONTAL_LINES",
            cell_fill_color=ZEBRA,
            cell_fill_mode="ROWS",
            text_align=tuple(align),
            line_height=size * 0.5,
            padding=padding,
            align="LEFT",
            repeat_headings=1,
        ) as table:
            head = table.row()
            for h in headings:
                head.cell(h)
            for values_ in rows:
                row = table.row()
                for i, v in enumerate(values_):
                    if isinstance(v, tuple):
                        row.cell(v[0], style=v[1])
                    elif i in mono_cols:
                        row.cell(str(v), style=FontFace(family=MONO, size_pt=font_size_mono))
                    else:
                        row.cell(str(v))
        self.ln(2)

    @staticmethod
    def figure_height(svg: bytes, width: float = TEXT_W) -> float:
        """Printed height (mm) of an SVG figure at ``width`` mm, caption excluded."""
        w_pt, h_pt = _svg_size_pt(svg)
        return width * h_pt / w_pt

    def figure(self, svg: bytes, caption: str, width: float = TEXT_W) -> None:
        h = self.figure_height(svg, width)
        if self.will_page_break(h + 9):
            self.add_page()
        x = MARGIN_L + (TEXT_W - width) / 2
        y = self.get_y()
        # SVG's default fill is black; fpdf2 leaves unfilled shapes (matplotlib's glyphs) with
        # the current fill colour.
        self.set_fill_color(0, 0, 0)
        self.set_draw_color(0, 0, 0)
        self.image(io.BytesIO(svg), x=x, y=y, w=width, h=h)
        self.set_fill_color(255, 255, 255)
        self.set_draw_color(*RULE)
        self.set_y(y + h + 1)
        self.set_font(SANS, "I", 7.5)
        self.set_text_color(*MUTED)
        self.multi_cell(0, 3.6, caption, align="L", new_x=XPos.LMARGIN, new_y=YPos.NEXT)
        self.set_text_color(*INK)
        self.ln(2)


def _verdict_cell(label: str | None) -> tuple[str, FontFace]:
    if label == "pass":
        return "PASS", FontFace(emphasis="B", color=PASS_C)
    if label == "fail":
        return "FAIL", FontFace(emphasis="B", color=FAIL_C)
    if label == "invalid":
        return "INVALID", FontFace(emphasis="B", color=WARN_C)
    if label == "inconclusive":
        return "INCONCLUSIVE", FontFace(emphasis="B", color=WARN_C)
    return (label or "not judged").upper(), FontFace(emphasis="B", color=WARN_C)


def _u_text(v: dict[str, Any], key: str) -> str:
    """`` ± U (k = 2)`` of one judged force, or nothing when not assessed."""
    u = ((v.get("uncertainty") or {}).get(key) or {}).get("expanded_n")
    return "" if u is None else f" ± {num(u, 2, 'N')} (k = 2)"


def _u_short(v: dict[str, Any], key: str) -> str:
    u = ((v.get("uncertainty") or {}).get(key) or {}).get("expanded_n")
    return "" if u is None or v.get("label") == "invalid" else f" ±{num(u, 1)}"


def _u_note(v: dict[str, Any]) -> str:
    unc = v.get("uncertainty")
    if not unc:
        return "not assessed (scored before measurement uncertainty was evaluated)"
    return (
        "pass if F + U <= limit, fail if F - U > limit, else inconclusive; U = 2 u_c (GUM) "
        f"from the calibration fit ({unc.get('calibration_covariance')}), the sensor noise and "
        f"the repeatability ({(unc.get('repeatability') or {}).get('note', 'not evaluated')})"
    )


def _flag(text: str) -> tuple[str, FontFace]:
    return text, FontFace(emphasis="B", color=WARN_C)


def _margin_cell(margin_n: Any, limit_n: Any, *, units: bool = False) -> tuple[str, str]:
    """Margin in N and in % of the limit (signed; units only where no heading names them)."""
    return (
        num(margin_n, 1, "N" if units else "", signed=True),
        num(pct(margin_n, limit_n), 1, "%" if units else "", signed=True),
    )


# --- overall result --------------------------------------------------------------------------


def _label(r: RunSummary) -> str:
    return str((r.verdict or {}).get("label", ""))


def invalid_runs(data: ReportData) -> list[RunSummary]:
    """Done evaluation runs whose verdict is ``invalid`` (excluded from the result)."""
    return [
        r
        for r in data.runs
        if r.status == "done" and r.phase != "calibration" and _label(r) == "invalid"
    ]


def evaluated_runs(data: ReportData) -> list[RunSummary]:
    """Runs whose verdict counts for the result (done, outside the calibration phase, valid:
    an invalid run is neither a pass nor a fail)."""
    return [
        r
        for r in data.runs
        if r.status == "done" and r.verdict and r.phase != "calibration" and _label(r) != "invalid"
    ]


def _excluded_text(data: ReportData) -> str:
    bad = invalid_runs(data)
    if not bad:
        return ""
    ids = ", ".join(str(r.run_id) for r in bad[:12]) + (" …" if len(bad) > 12 else "")
    why = sorted(
        {
            x.get("id", "")
            for r in bad
            for x in (r.verdict or {}).get("validity", {}).get("reasons", [])
        }
    )
    return (
        f" {len(bad)} invalid run(s) excluded from the evaluation (runs {ids}: "
        f"{', '.join(why)}); they are neither passes nor fails."
    )


def overall_result(data: ReportData) -> tuple[str, str]:
    """(``PASS`` | ``FAIL`` | ``INVALID`` | ``INCOMPLETE``, explanation); invalid runs are
    excluded and counted."""
    result, why = _overall(data)
    why += _excluded_text(data)
    calib_fail = [r for r in data.runs if r.phase == "calibration" and _label(r) == "fail"]
    if calib_fail:
        ids = ", ".join(str(r.run_id) for r in calib_fail[:12])
        why += (
            f" {len(calib_fail)} calibration-phase run(s) (velocity-net training data, not part "
            f"of the evaluation) exceed a limit: run(s) {ids}."
        )
    return result, why


def _overall(data: ReportData) -> tuple[str, str]:
    """The campaign verdict rule (:mod:`app.analysis.campaign_verdict`): PASS only if every
    evaluation run is done, valid and passes; FAIL if any valid run fails; else INCONCLUSIVE
    (or INCOMPLETE while runs are not done, INVALID when no run is valid)."""
    judged = evaluated_runs(data)
    pending = [r for r in data.runs if r.status != "done"]
    failed = [r for r in judged if _label(r) == "fail"]
    unsure = [r for r in judged if _label(r) == "inconclusive"]
    invalid = invalid_runs(data)
    if failed:
        ids = ", ".join(str(r.run_id) for r in failed[:12])
        more = " …" if len(failed) > 12 else ""
        return (
            "FAIL",
            f"{len(failed)} of {len(judged)} judged runs exceed a limit by more than their "
            f"expanded uncertainty (runs {ids}{more}).",
        )
    if not judged and invalid:
        return "INVALID", "No valid run: nothing was judged against the limits."
    if not judged:
        return "INCOMPLETE", "No run has a verdict yet."
    if unsure:
        ids = ", ".join(str(r.run_id) for r in unsure[:12])
        return (
            "INCONCLUSIVE",
            f"{len(unsure)} of {len(judged)} judged runs lie within their expanded uncertainty "
            f"(k = 2) of a limit (runs {ids}): neither a pass nor a fail can be stated.",
        )
    if pending:
        return (
            "INCOMPLETE",
            f"All {len(judged)} judged runs are within the limits, but {len(pending)} runs are "
            "not done (see section 5).",
        )
    if invalid:
        return (
            "INCONCLUSIVE",
            f"All {len(judged)} valid runs are within the limits, but {len(invalid)} evaluation "
            "run(s) are invalid: a campaign passes only if every evaluation run is valid.",
        )
    if len(judged) == 1:
        return "PASS", "The run is within the quasi-static and transient limits."
    return (
        "PASS",
        f"All {len(judged)} judged runs are within the quasi-static and transient limits.",
    )


# --- sections --------------------------------------------------------------------------------


def _cover(pdf: _Doc) -> None:
    d = pdf.data
    pdf.add_page()
    pdf.set_y(24)
    pdf.set_font(SANS, "B", 8)
    pdf.set_text_color(*MUTED)
    pdf.cell(0, 5, "DRIFTGUARD · COLLISION TEST REPORT", new_x=XPos.LMARGIN, new_y=YPos.NEXT)
    pdf.set_font(SANS, "B", 19)
    pdf.set_text_color(*ACCENT)
    pdf.multi_cell(
        0,
        9,
        "Power and force limiting: ISO/TS 15066 compliance test report",
        align="L",
        new_x=XPos.LMARGIN,
        new_y=YPos.NEXT,
    )
    pdf.set_font(SANS, "", 11)
    pdf.set_text_color(*INK)
    pdf.multi_cell(0, 6, d.subject, align="L", new_x=XPos.LMARGIN, new_y=YPos.NEXT)
    pdf.ln(4)

    result, why = overall_result(d)
    color = {"PASS": PASS_C, "FAIL": FAIL_C}.get(result, WARN_C)
    y = pdf.get_y()
    pdf.set_font(SANS, "", 8.5)
    text = f"{why} Body region: {d.region.name}. Limits: {LIMIT_TABLE['name']}."
    n_lines = len(pdf.multi_cell(TEXT_W - 50, 4.2, text, dry_run=True, output="LINES"))
    box_h = max(17.0, 4.2 * n_lines + 6.5)
    pdf.set_draw_color(*color)
    pdf.set_line_width(0.6)
    pdf.rect(MARGIN_L, y, TEXT_W, box_h)
    pdf.set_xy(MARGIN_L + 4, y + 2.5)
    pdf.set_font(SANS, "B", 8)
    pdf.set_text_color(*MUTED)
    pdf.cell(40, 4, "OVERALL RESULT", new_x=XPos.LEFT, new_y=YPos.NEXT)
    pdf.set_font(SANS, "B", 16)
    pdf.set_text_color(*color)
    pdf.cell(40, 8, result)
    pdf.set_xy(MARGIN_L + 46, y + 3.2)
    pdf.set_font(SANS, "", 8.5)
    pdf.set_text_color(*INK)
    pdf.multi_cell(TEXT_W - 50, 4.2, text, align="L")
    pdf.set_draw_color(*RULE)
    pdf.set_y(y + box_h + 4)

    rows: list[tuple[str, Any]] = [
        ("Document id", d.document_id),
        ("Report type", "Campaign report" if d.kind == "campaign" else "Single-run report"),
        ("Campaign", f"{d.campaign_id} — {d.campaign_name} (status {d.campaign_status})"),
    ]
    if d.kind == "run" and d.run_id is not None:
        rows.append(("Run", str(d.run_id)))
    rows += [
        ("Campaign created", utc(d.campaign_created_at)),
        ("Generated at", utc(d.generated_at)),
        ("Generated by", f"DriftGuard {d.software_version}, git commit {d.git_commit}"),
        ("Robot", d.robot.model or d.robot.name),
        ("Measuring device", d.sensor.model or d.sensor.name),
        ("Body region", f"{d.region.name} ({d.region.region_id})"),
        (
            "Runs reported",
            f"{len(d.runs)} ("
            + ", ".join(f"{k} {v}" for k, v in d.protocol.run_counts.items() if v)
            + ")",
        ),
    ]
    pdf.kv(rows)

    if d.notices:
        pdf.box(
            "\n".join(f"• {n}" for n in d.notices), fill=WARN_FILL, color=WARN_C, title="Notices"
        )

    pdf.ln(1)
    pdf.insert_toc_placeholder(_render_toc, pages=1, reset_page_indices=False)


def _render_toc(pdf: FPDF, outline: list[Any]) -> None:
    """Contents with page numbers (filled in once every page exists); entries are links."""
    pdf.set_x(MARGIN_L)
    pdf.set_font(SANS, "B", 9)
    pdf.set_text_color(*ACCENT)
    pdf.cell(0, 5, "Contents", new_x=XPos.LMARGIN, new_y=YPos.NEXT)
    pdf.set_text_color(*INK)
    for section in outline:
        if section.level != 0:
            continue
        link = pdf.add_link(page=section.page_number)
        pdf.set_font(SANS, "", 8.5)
        pdf.cell(TEXT_W - 15, 4.6, section.name, link=link)
        pdf.cell(15, 4.6, str(section.page_number), align="R", link=link)
        pdf.ln(4.6)


def _device_rows(dev: DeviceInfo) -> list[tuple[str, Any]]:
    nr = "not recorded"
    rows: list[tuple[str, Any]] = [
        ("Name", dev.name),
        ("Device id", str(dev.device_id) if dev.device_id is not None else "none (no device row)"),
        ("Model", dev.model or _flag(nr)),
        ("Serial number", dev.serial or _flag(nr)),
        ("Backend", dev.backend),
    ]
    if dev.role == "robot":
        rows.append(("Controller version", dev.controller_version or _flag(nr)))
    rows += list(dev.details)
    return rows


def _system(pdf: _Doc) -> None:
    d = pdf.data
    pdf.section(CAMPAIGN_SECTIONS[0])
    pdf.subsection("Robot")
    pdf.kv(_device_rows(d.robot))
    pdf.subsection("Software")
    pdf.kv(
        [
            ("DriftGuard version", d.software_version),
            ("Git commit", (d.git_commit, FontFace(family=MONO, size_pt=7.5))),
            ("Report generated", utc(d.generated_at)),
        ]
    )


def _calibration_rows(c: CalibrationInfo) -> list[tuple[str, Any]]:
    def r2(v: Any) -> Any:
        return num(v, 4) if _finite(v) else _flag("unknown (not recorded)")

    rows: list[tuple[str, Any]] = [
        ("Calibration", f"{c.name}" + (f" (id {c.calibration_id})" if c.calibration_id else "")),
        (
            "Force fit",
            f"F = {sci(c.force_slope_n_per_count, 5)} N/count · Δcounts "
            f"{'+' if c.force_intercept_n >= 0 else '−'} {sci(abs(c.force_intercept_n), 5)} N",
        ),
        ("Force fit R²", r2(c.force_r2)),
        (
            "Deformation fit",
            f"x = {sci(c.deformation_slope_mm_per_count, 5)} mm/count · Δcounts "
            f"{'+' if c.deformation_intercept_mm >= 0 else '−'} "
            f"{sci(abs(c.deformation_intercept_mm), 5)} mm",
        ),
        ("Deformation fit R²", r2(c.deformation_r2)),
        (
            "Fitted force range",
            f"{c.force_range_n[0]:g}–{c.force_range_n[1]:g} N (forces outside it are "
            "extrapolated and flagged per run)"
            if c.force_range_n
            else _flag("not recorded: every force is flagged as possibly extrapolated"),
        ),
        (
            "Deformation",
            "from contact: 0 mm at no load; the fit inside its range, the chord from 0 N to "
            "the range's bottom below it (the fit's intercept is not a deformation)"
            if c.force_range_n
            else "from contact: the fit minus its value at zero force, 0 mm at no load",
        ),
        ("Calibration date", c.date or _flag("not recorded")),
        ("Source", c.source or DASH),
    ]
    if c.run_ids:
        rows.append(("Used by runs", _id_ranges(c.run_ids)))
    return rows


def _id_ranges(ids: Sequence[int]) -> str:
    ids = sorted(set(ids))
    out: list[str] = []
    start = prev = None
    for i in ids:
        if start is None:
            start = prev = i
        elif i == prev + 1:  # type: ignore[operator]
            prev = i
        else:
            out.append(f"{start}–{prev}" if start != prev else f"{start}")
            start = prev = i
    if start is not None:
        out.append(f"{start}–{prev}" if start != prev else f"{start}")
    return ", ".join(out)


def _detail_true(dev: DeviceInfo, key: str) -> bool:
    """Whether the device's config (``details`` rows ``"Config: <key>"``) sets ``key`` true."""
    names = (key, f"Config: {key}")
    return any(
        k in names and str(v).strip().lower() in ("true", "yes", "1") for k, v in dev.details
    )


def _pas_5672_statement(dev: DeviceInfo) -> Any:
    """What the measuring device is, by its record (config key ``iso_pas_5672``)."""
    if _detail_true(dev, "iso_pas_5672"):
        return "the device record states an ISO/PAS 5672:2023 pressure/force measuring device"
    return _flag(
        "NOT an ISO/PAS 5672 measuring device: the capacitive surrogate is not a standard "
        "PFMD (its record does not say otherwise); force values carry its calibration's "
        "uncertainty"
    )


def _assessed_statement(dev: DeviceInfo) -> Any:
    """Force only, unless the device record says it measures pressure (``measures_pressure``)."""
    if _detail_true(dev, "measures_pressure"):
        return "force and pressure"
    return _flag("force only — pressure not assessed (force-only device, no pressure film)")


def _device(pdf: _Doc) -> None:
    d = pdf.data
    pdf.section(CAMPAIGN_SECTIONS[1])
    pdf.subsection("Pressure/force measuring device (biofidelic surrogate)")
    pdf.kv(
        [
            *_device_rows(d.sensor),
            ("ISO/PAS 5672", _pas_5672_statement(d.sensor)),
            ("Assessed", _assessed_statement(d.sensor)),
        ]
    )
    pdf.subsection("Calibration (fits against Δcounts from each run's first sample)")
    if not d.calibrations:
        pdf.box("No calibration is recorded for these runs.", fill=WARN_FILL, color=WARN_C)
    for c in d.calibrations:
        pdf.kv(_calibration_rows(c))


def _limit_text(value: float | None, unconfirmed: bool, unit: str) -> Any:
    if value is None:
        return "not permissible (no transient contact)"
    text = f"{value:g} {unit}"
    return _flag(text + " UNCONFIRMED") if unconfirmed else text


def _region(pdf: _Doc) -> None:
    d = pdf.data
    reg: BodyRegion = d.region
    unc = set(reg.unconfirmed_fields)
    pdf.section(CAMPAIGN_SECTIONS[2])
    pdf.kv(
        [
            (
                "Limit table",
                f"{LIMIT_TABLE['name']} (table {LIMIT_TABLE['id']}, version "
                f"{LIMIT_TABLE['version']})",
            ),
            ("Body region", f"{reg.name} ({reg.region_id})"),
            (
                "Quasi-static force limit",
                _limit_text(reg.force_quasi_static_n, FIELD_FORCE_QS in unc, "N"),
            ),
            (
                "Transient force limit",
                _limit_text(reg.force_transient_n, FIELD_FORCE_TR in unc, "N"),
            ),
            ("Effective mass m_H", f"{reg.effective_mass_kg:g} kg"),
            ("Effective spring constant K", f"{reg.spring_constant_n_per_mm:g} N/mm"),
        ]
    )
    pdf.subsection("Pressure limits", keep=14 + 5.2 * len(reg.pressures_quasi_static_n_cm2))
    p_unc = FIELD_PRESSURES_QS in unc
    tr = reg.pressures_transient_n_cm2
    rows = []
    for loc, p in reg.pressures_quasi_static_n_cm2.items():
        qs = f"{p:g}"
        trv = DASH if tr is None else f"{tr[loc]:g}"
        rows.append(
            [
                loc.replace("_", " "),
                _flag(qs + " UNCONFIRMED") if p_unc else qs,
                _flag(trv + " UNCONFIRMED") if p_unc and tr is not None else trv,
            ]
        )
    pdf.grid(
        ["Body location", "Quasi-static pressure (N/cm²)", "Transient pressure (N/cm²)"],
        rows,
        (0.4, 0.3, 0.3),
        align=("LEFT", "RIGHT", "RIGHT"),
        size=7.5,
    )
    if reg.unconfirmed:
        pdf.box(
            "Values marked UNCONFIRMED were not checked against a primary source of ISO/TS 15066. "
            "Verdicts that rely on them must be confirmed before this report supports a "
            "conformity decision.",
            fill=WARN_FILL,
            color=WARN_C,
            title="Unconfirmed limit values",
        )
    pdf.para(
        "Transient limits are 2 × the quasi-static limits (force and pressure); skull/forehead "
        "and face have no transient value. Pressures are listed for completeness: this test "
        "measures force only (no pressure film), so verdicts are on force and pressure is not "
        "assessed. The standard's text "
        "is copyrighted; only its numbers are used.",
        size=7.5,
        color=MUTED,
    )


def _protocol(pdf: _Doc) -> None:
    p = pdf.data.protocol
    pdf.section(CAMPAIGN_SECTIONS[3])
    gains = ", ".join(f"{k} = {v:g}" for k, v in p.gains.items()) if p.gains else "not recorded"
    rows: list[tuple[str, Any]] = [
        ("Preset", p.preset or DASH),
        ("Stages", " → ".join(p.stages) if p.stages else DASH),
        ("Execution backend", values(p.backends)),
        ("Set speeds (joint 1)", values(p.speeds_deg_s, -1, "°/s")),
        ("Injected current drift rates", values(p.drifts_ma_s, -1, "mA/s")),
        ("Drift compensation (NN + PID)", values(p.compensation)),
        ("PID gains", gains),
        (
            "Compensator record",
            "the paper's NN + PID (this campaign's compensator) meets a 10 % force spread over "
            "0-90 mA/s with the no-drift force within 10 % on 5 of 10 twin seeds (3 "
            "repetitions; README, Compensator); the drift-observer variant on 10 of 10 "
            "(10 repetitions)",
        ),
        (
            (
                "Repetition of this run",
                f"{pdf.data.runs[0].repetition + 1} of {p.repetitions or '?'}",
            )
            if pdf.data.kind == "run" and pdf.data.runs
            else ("Repetitions per condition", str(p.repetitions) if p.repetitions else DASH)
        ),
        ("Hold after stop", values(p.hold_s, -1, "s")),
        ("Stop signal", values(p.stop_signal)),
        ("Stop threshold", values(p.stop_current_a, -1, "A")),
        ("Median filter window", values(p.median_window_samples, -1, "samples")),
        (
            "Robot sample rate",
            values([1.0 / c for c in p.robot_cycle_s if c], -1, "Hz")
            + f" (cycle {values(p.robot_cycle_s, -1, 's')})",
        ),
        ("Sensor sample rate", values(p.sensor_rate_hz, -1, "Hz")),
        ("Contact detection", f"sensor force > {p.contact_force_n:g} N"),
        (
            "Transient window",
            values(p.transient_window_s, -1, "s")
            + " after first contact; peak compared with the transient limit",
        ),
        (
            "Settle window (steady state)",
            f"mean over the last {p.settle_window_s:g} s of the run; compared with the "
            "quasi-static limit",
        ),
        ("At-rest criterion", f"|q̇| < {p.rest_speed_rad_s:g} rad/s"),
        ("Seed (simulated noise)", str(p.seed) if p.seed is not None else DASH),
    ]
    if p.pose_deg:
        rows.append((f"Robot pose (joints 1–{len(p.pose_deg)})", values(p.pose_deg, -1, "°")))
    counts = ", ".join(f"{k} {v}" for k, v in p.run_counts.items() if v) or "none"
    rows.append(("Runs (latest attempts)", counts))
    if p.superseded_runs:
        rows.append(("Superseded attempts", f"{p.superseded_runs} (re-queued; not reported)"))
    pdf.kv(rows, label_w=0.34)
    pdf.para(
        "The transient/quasi-static split (first 0.5 s after contact vs. sustained force) follows "
        "common practice that is itself unconfirmed against ISO/PAS 5672; the window and filter "
        "settings above are therefore stated explicitly.",
        size=7.5,
        color=MUTED,
    )


def _results(pdf: _Doc) -> None:
    d = pdf.data
    pdf.section(CAMPAIGN_SECTIONS[4])
    reg = d.region
    if d.kind == "campaign":
        pdf.subsection("5.1 Per condition (mean ± 1 SD over repetitions; worst margins)")
        if d.conditions:
            rows = []
            for c in d.conditions:
                qs_n, qs_p = _margin_cell(
                    c.get("quasi_static_margin_min_n"), c.get("quasi_static_limit_n")
                )
                tr_n, tr_p = _margin_cell(
                    c.get("transient_margin_min_n"), c.get("transient_limit_n")
                )
                rows.append(
                    [
                        f"{c['speed_deg_s']:g}",
                        f"{c['drift_ma_s']:g}",
                        "on" if c["compensation"] else "off",
                        str(c["n_runs"])
                        + (
                            f" +{c['n_invalid_excluded']} inv."
                            if c.get("n_invalid_excluded")
                            else ""
                        ),
                        f"{num(c['force_mean_n'], 1)} ± {num(c['force_sd_n'], 1)}",
                        f"{num(c['deformation_mean_mm'], 2)} ± {num(c['deformation_sd_mm'], 2)}",
                        num(c["current_ss_mean_a"], 3),
                        num(c["peak_force_max_n"], 1),
                        qs_n,
                        qs_p,
                        tr_n,
                        tr_p,
                        _verdict_cell(c.get("verdict")),
                    ]
                )
            pdf.grid(
                [
                    "Speed\n(°/s)",
                    "Drift\n(mA/s)",
                    "Comp",
                    "n",
                    "F_ss (N)",
                    "Deformation\n(mm)",
                    "I_ss (A)",
                    "Peak F\n(N)",
                    "QS\nmargin\n(N)",
                    "QS\nmargin\n(%)",
                    "TR\nmargin\n(N)",
                    "TR\nmargin\n(%)",
                    "Verdict",
                ],
                rows,
                (11, 11, 9, 6, 22, 24, 12, 12, 13, 12, 13, 12, 14),
                align=(
                    "RIGHT",
                    "RIGHT",
                    "CENTER",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "RIGHT",
                    "CENTER",
                ),
            )
        else:
            pdf.box("No evaluated run is done yet.", fill=WARN_FILL, color=WARN_C)
        pdf.para(
            f"F_ss: steady-state (quasi-static) force; I_ss: steady-state measured current; QS: "
            f"quasi-static limit {reg.force_quasi_static_n:g} N; TR: transient limit "
            f"{num(reg.force_transient_n, 0, 'N') if reg.force_transient_n else 'none'}. Margin = "
            "limit − value (negative: exceeded); % of the limit. A condition passes when every "
            "valid run in it passes; invalid runs (no contact, no stop, no steady state, sensor "
            "or drift faults) are excluded and counted in n as '+k inv.'. Calibration-phase "
            "runs (velocity-net training data) are listed below but not part of the conditions.",
            size=7,
            color=MUTED,
        )
        pdf.subsection("5.2 Per run")
    _run_table(pdf, d.runs)
    if d.kind == "run" and d.runs:
        _run_detail(pdf, d.runs[0])


def _run_table(pdf: _Doc, runs: Sequence[RunSummary]) -> None:
    rows = []
    for r in runs:
        v = r.verdict or {}
        m = r.metrics or {}
        qs_n, qs_p = _margin_cell(v.get("quasi_static_margin_n"), v.get("quasi_static_limit_n"))
        tr_n, tr_p = _margin_cell(v.get("transient_margin_n"), v.get("transient_limit_n"))
        if v.get("label") == "invalid":  # neither pass nor fail: no margins either
            qs_n = qs_p = tr_n = tr_p = DASH
        status = r.status if r.status == "done" else _flag(r.status)
        rows.append(
            [
                str(r.run_id),
                r.phase or DASH,
                f"{r.speed_deg_s:g}",
                f"{r.drift_ma_s:g}",
                "on" if r.compensation else "off",
                str(r.repetition + 1),
                status,
                num(v.get("quasi_static_force_n", m.get("steady_state_force_n")), 1)
                + _u_short(v, "quasi_static"),
                num(v.get("peak_transient_force_n"), 1),
                qs_n,
                qs_p,
                tr_n,
                tr_p,
                num(r.stop_time_s, 2),
                _verdict_cell(v.get("label")) if v else _verdict_cell(None),
            ]
        )
    pdf.grid(
        [
            "Run",
            "Phase",
            "Speed\n(°/s)",
            "Drift\n(mA/s)",
            "Comp",
            "Rep",
            "Status",
            "F_ss ± U\n(N, k=2)",
            "Peak TR\nF (N)",
            "QS\nmargin\n(N)",
            "QS\nmargin\n(%)",
            "TR\nmargin\n(N)",
            "TR\nmargin\n(%)",
            "Stop\n(s)",
            "Verdict",
        ],
        rows,
        (8, 16, 10, 10, 8, 6, 11, 15, 12, 12, 11, 12, 11, 10, 16),
        align=(
            "RIGHT",
            "LEFT",
            "RIGHT",
            "RIGHT",
            "CENTER",
            "RIGHT",
            "LEFT",
            "RIGHT",
            "RIGHT",
            "RIGHT",
            "RIGHT",
            "RIGHT",
            "RIGHT",
            "RIGHT",
            "CENTER",
        ),
    )


def _executor_detail(pdf: _Doc, r: RunSummary) -> None:
    ex = r.executor or {}
    rt = ex.get("realtime") or {}
    if rt.get("fifo"):
        sched = f"SCHED_FIFO, priority {rt.get('priority')}"
    elif rt:
        sched = f"requested, not granted ({rt.get('message', '')})"
    else:
        sched = "normal scheduling"
    stop = ex.get("stop_reason") or "none"
    if ex.get("message"):
        stop += f" ({ex['message']})"
    pdf.subsection("Real-time execution on the cell")
    pdf.kv(
        [
            ("Executor stop", stop),
            ("Cycle", f"{num(ex.get('cycle_ms'), 1, 'ms')} × {ex.get('cycles', DASH)} cycles"),
            ("Deadline misses", str(r.deadline_misses)),
            (
                "State jitter p50 / p99 / max",
                f"{num(ex.get('jitter_p50_ms'), 3)} / {num(ex.get('jitter_p99_ms'), 3)} / "
                f"{num(ex.get('jitter_max_ms'), 3, 'ms')}",
            ),
            (
                "Processing p99 / max",
                f"{num(ex.get('processing_p99_ms'), 3)} / "
                f"{num(ex.get('processing_max_ms'), 3, 'ms')}",
            ),
            ("Speed commands clamped by the driver", str(ex.get("commands_clamped", DASH))),
            ("Scheduling", sched),
        ]
    )


def _run_detail(pdf: _Doc, r: RunSummary) -> None:
    m = r.metrics or {}
    v = r.verdict or {}
    pdf.subsection("Metrics of this run")
    pdf.kv(
        [
            ("Status", r.status),
            ("Started / finished", f"{utc(r.started_at)} / {utc(r.finished_at)}"),
            ("First contact", num(m.get("contact_time_s"), 3, "s")),
            (
                "Stop command",
                f"{num(r.stop_time_s, 3, 's')} ({r.stop_reason or 'no reason recorded'})",
            ),
            ("Force at stop command", num(m.get("force_at_stop_n"), 2, "N")),
            ("Force overshoot after stop", num(m.get("force_overshoot_n"), 2, "N")),
            (
                "Travel after stop",
                f"{num(m.get('travel_after_stop_mm'), 2, 'mm')} of arc at the contact",
            ),
            ("Peak force (whole run)", num(m.get("peak_force_n"), 2, "N")),
            ("Peak transient force", num(v.get("peak_transient_force_n"), 2, "N")),
            ("Steady-state force F_ss", num(m.get("steady_state_force_n"), 2, "N")),
            ("Steady-state deformation", num(m.get("steady_state_deformation_mm"), 3, "mm")),
            ("Steady-state current (measured)", num(m.get("steady_state_current_a"), 4, "A")),
            (
                "Steady-state current (filtered)",
                num(m.get("steady_state_current_filtered_a"), 4, "A"),
            ),
            ("Joint at rest at the end", "yes" if m.get("at_rest") else "no"),
            ("Run duration", num(m.get("run_duration_s"), 2, "s")),
        ]
    )
    if r.executor:
        _executor_detail(pdf, r)
    pdf.subsection("Verdict")
    validity = v.get("validity") or {}
    flags = [_flag(f"{f.get('id')}: {f.get('message')}") for f in validity.get("flags") or []]
    table = v.get("limit_table") or LIMIT_TABLE
    common: list[tuple[str, Any]] = [
        *(("Flag", f) for f in flags),
        ("Limit table", f"{table.get('name')} (version {table.get('version', DASH)})"),
        ("Assessed", (v.get("assessed") or {}).get("note") or "force only; pressure not assessed"),
    ]
    if v.get("label") == "invalid":
        reasons = validity.get("reasons") or []
        pdf.kv(
            [
                ("Verdict", _verdict_cell("invalid")),
                ("Validity", "invalid: " + ", ".join(str(x.get("id")) for x in reasons)),
                *((f"Why ({x.get('id')})", str(x.get("message"))) for x in reasons),
                ("Limits", "not judged: an invalid run is neither a pass nor a fail"),
                *common,
            ]
        )
    else:
        qs_n, qs_p = _margin_cell(
            v.get("quasi_static_margin_n"), v.get("quasi_static_limit_n"), units=True
        )
        tr_n, tr_p = _margin_cell(
            v.get("transient_margin_n"), v.get("transient_limit_n"), units=True
        )
        checked = validity.get("checked", "recording")
        pdf.kv(
            [
                ("Verdict", _verdict_cell(v.get("label")) if v else _verdict_cell(None)),
                (
                    "Validity",
                    "valid (contact, stop rule, steady state, sensor and drift checked)"
                    if checked == "recording"
                    else f"valid ({checked})",
                ),
                (
                    "Quasi-static",
                    f"{num(v.get('quasi_static_force_n'), 2, 'N')}{_u_text(v, 'quasi_static')} vs "
                    f"limit {num(v.get('quasi_static_limit_n'), 0, 'N')}: margin {qs_n} ({qs_p})",
                ),
                (
                    "Transient",
                    f"{num(v.get('peak_transient_force_n'), 2, 'N')}{_u_text(v, 'transient')} vs "
                    f"limit {num(v.get('transient_limit_n'), 0, 'N')}: margin {tr_n} ({tr_p})",
                ),
                ("Uncertainty", _u_note(v)),
                ("Reasons", "; ".join(v.get("reasons") or []) or "none (within all limits)"),
                *common,
            ]
        )
    if r.error:
        pdf.box(r.error, fill=WARN_FILL, color=WARN_C, title="Run error")


def _plots(pdf: _Doc) -> None:
    d = pdf.data
    if d.kind == "campaign":
        fig10 = figures.fig10_svg(d.conditions, d.region) if d.conditions else None
        first = fig10 or (figures.fig9_svg(d.traces, d.region) if d.traces else None)
        pdf.section(CAMPAIGN_SECTIONS[5], keep=pdf.figure_height(first) + 10 if first else 30)
        if fig10:
            pdf.figure(
                fig10,
                "Figure 1 (cf. paper Fig. 10). Steady-state force and deformation of the surrogate "
                "vs injected current drift rate, compensation off and on; mean ± 1 SD over the "
                "repetitions of each condition.",
            )
        if d.traces:
            ids = ", ".join(str(t.run_id) for t in d.traces)
            pdf.figure(
                figures.fig9_svg(d.traces, d.region),
                "Figure 2 (cf. paper Fig. 9). Representative runs (first repetition; runs "
                f"{ids}): filtered joint-1 current with the stop threshold, and the sensor force. "
                "Dotted lines: stop commands.",
            )
        if not d.conditions and not d.traces:
            pdf.para("No done evaluation run to plot.")
    else:
        svg = None
        if d.traces:
            tw = d.protocol.transient_window_s[0] if d.protocol.transient_window_s else 0.5
            svg = figures.run_traces_svg(d.traces[0], d.region, tw)
        pdf.section(CAMPAIGN_SECTIONS[5], keep=pdf.figure_height(svg) + 10 if svg else 30)
        if svg:
            pdf.figure(
                svg,
                f"Figure 1. Run {d.traces[0].run_id}: joint-1 currents with the stop threshold, "
                "commanded/measured/predicted speed, sensor force with the body-region limit and "
                "the transient window, and the surrogate's deformation. Dotted line: stop command.",
            )
        else:
            pdf.para("The run has no recorded traces.")


def _headline(pdf: _Doc) -> None:
    """D* per compensation mode first: the answer (app.jobs.headline)."""
    h = pdf.data.headline or {"status": "not computed"}
    pdf.subsection("Allowable drift D* (headline)")
    pdf.para(
        "D* is the largest drift rate at which the probability that a run exceeds the region's "
        "quasi-static limit, or is never stopped by its stop rule, is at most 1 %, at 95 % "
        "confidence about the calibration: a Monte-Carlo sweep of the twin calibrated to this "
        "campaign's own runs (Coulomb friction and torque constant fitted with their "
        "covariance; 100 parameter draws x 20 noise streams per drift rate, the 95th "
        "percentile of the draws' exceedance probabilities compared with 1 %; plus the "
        "run-to-run spread of the repetitions). A valid run failing below D* lowers it.",
        size=8,
    )
    modes = h.get("modes") or {}
    if h.get("status") != "done" or not modes:
        pdf.para(
            f"D*: {h.get('status', 'not computed')}{': ' + h['error'] if h.get('error') else ''}."
        )
        return
    rows = []
    for mode, m in modes.items():
        if m.get("d_star_ma_s") is None:
            rows.append([mode, DASH, DASH, f"not computed: {m.get('reason')}"])
            continue
        notes = f"tested up to {num(m.get('tested_drift_max_ma_s'), 0, 'mA/s')}"
        if m.get("extrapolated"):
            notes += ", extrapolated"
        if m.get("at_search_cap"):
            notes += "; no breach up to the search cap: a lower bound"
        elif m.get("limited_by") == "not_stopped":
            notes += "; limited by runs the stop rule never stopped"
        if m.get("no_contact_at_d_star"):
            notes += f"; {m['no_contact_at_d_star']} of {m.get('n_monte_carlo')} never touched"
        if m.get("contradictions"):
            ids = ", ".join(str(c.get("run_id")) for c in m["contradictions"])
            notes += f"; lowered by failing run(s) {ids}"
        rows.append(
            [
                mode,
                (">= " if m.get("at_search_cap") else "") + num(m["d_star_ma_s"], 0, "mA/s"),
                f"{num(m.get('cumulative_a'), 2, 'A')} over {num(m.get('run_duration_s'), 1, 's')}",
                notes,
            ]
        )
    pdf.grid(["Compensation", "D*", "Cumulative drift", "Notes"], rows, (0.16, 0.18, 0.26, 0.40))


def _allowable(pdf: _Doc) -> None:
    d = pdf.data
    pdf.section(CAMPAIGN_SECTIONS[6])
    _headline(pdf)
    pdf.subsection("Paper's linear method (secondary)")
    a = d.allowable_drift
    if a is None:
        pdf.para(d.allowable_drift_note or "Not available.")
    else:
        pdf.para(
            "Paper method (§4): a line is fitted to the steady-state measured current I_ss "
            "against the steady-state force F of the uncompensated runs (each run one point), "
            "evaluated at the body region's quasi-static limit; the cumulative drift that "
            "reaches the limit is I_ss(0) − I(limit). The conservative value uses the end of "
            f"the {100 * float(a.get('confidence', 0.95)):g} % prediction interval nearest "
            "I_ss(0), i.e. the least drift at which a single run may reach the limit.",
            size=8,
        )
        paper = a.get("paper_fit") or {}
        rows = [
            [
                "Fit I_ss = a·F + b",
                f"a = {sci(a['slope_a_per_n'], 4)} A/N, b = {num(a['intercept_a'], 3, 'A')}",
                f"a = {sci(paper.get('slope_a_per_n'), 4)} A/N, "
                f"b = {num(paper.get('intercept_a'), 3, 'A')}",
            ],
            ["R² / points", f"{num(a.get('r2'), 3)} / {a.get('n_points')}", "0.95 / —"],
            ["Limit force", num(a["limit_n"], 0, "N"), num(paper.get("limit_n"), 0, "N")],
            ["I_ss at zero drift", num(a["i_ss0_a"], 3, "A"), num(paper.get("i_ss0_a"), 3, "A")],
            [
                "Current at the limit",
                num(a["current_at_limit_a"], 3, "A"),
                num(paper.get("current_at_limit_a"), 3, "A"),
            ],
            [
                "Cumulative drift to the limit",
                num(a["cumulative_drift_a"], 3, "A"),
                num(paper.get("cumulative_drift_a"), 3, "A"),
            ],
            [
                "Rate over the run duration",
                f"{num(a.get('allowable_drift_rate_ma_s'), 0, 'mA/s')} over "
                f"{num(a.get('run_duration_s'), 1, 's')}",
                DASH,
            ],
            [
                "Conservative current at the limit",
                num(a.get("conservative_current_at_limit_a"), 3, "A"),
                DASH,
            ],
            [
                "Conservative cumulative drift",
                num(a.get("conservative_cumulative_drift_a"), 3, "A"),
                DASH,
            ],
            [
                "Conservative rate",
                num(a.get("conservative_allowable_drift_rate_ma_s"), 0, "mA/s"),
                DASH,
            ],
        ]
        pdf.grid(
            ["Quantity", "This campaign", "Paper (reference)"], rows, (0.34, 0.36, 0.30), size=7.5
        )
        warn = []
        if a.get("extrapolated"):
            warn.append(
                "The limit lies outside the range of measured forces: the line is extrapolated "
                "beyond the data, so the allowable drift is indicative only."
            )
        if a.get("interval_contains_i_ss0"):
            warn.append(
                "The prediction interval at the limit contains I_ss(0): the data cannot rule out "
                "a breach without any drift (conservative allowable drift 0)."
            )
        if warn:
            pdf.box(" ".join(warn), fill=WARN_FILL, color=WARN_C)
        pdf.figure(
            figures.allowable_drift_svg(a),
            "Figure 3. Steady-state measured current vs steady-state force of the uncompensated "
            "runs, the fit extrapolated to the limit with its prediction band; × current at the "
            "limit, + conservative current at the limit.",
        )
    if d.kind != "campaign":
        return
    pdf.subsection("Twin breach search")
    b = d.breach_search
    if b:
        pdf.kv(
            [
                ("Breaching drift rate", num(b.get("breach_drift_ma_s"), 1, "mA/s")),
                (
                    "Bracket",
                    f"{num(b.get('bracket_lo_ma_s'), 1)} – "
                    f"{num(b.get('bracket_hi_ma_s'), 1, 'mA/s')}",
                ),
                ("Force at breach", num(b.get("force_at_breach_n"), 1, "N")),
                ("Limit", num(b.get("limit_n"), 0, "N")),
                ("Twin evaluations", str(b.get("n_evaluations", DASH))),
                ("Conditions", str(b.get("note", DASH))),
            ]
        )
    else:
        status = d.breach_search_status
        pdf.para(
            (
                "No twin breach search is stored for this campaign (it runs in the background "
                "when a campaign is done, or from its allowable-drift page)"
                if status == "not computed"
                else f"The twin breach search of this campaign is {status}, not done"
            )
            + "; only the fit above is reported.",
            size=8,
            color=MUTED,
        )


def _model(pdf: _Doc) -> None:
    d = pdf.data
    pdf.section(CAMPAIGN_SECTIONS[7])
    m = d.model
    if m is None:
        pdf.para(d.model_note or "No velocity network is used by these runs.")
        return
    doc = m.artefact_doc or {}
    arch = doc.get("architecture") or {}
    inputs = ", ".join(f"{i.get('name')} ({i.get('unit')})" for i in arch.get("inputs", []))
    out = arch.get("output") or {}
    t = m.training
    hyper = doc.get("hyperparameters") or t.get("net_kwargs") or {}
    fit = doc.get("fit") or {}
    versions = doc.get("versions") or {}
    rows: list[tuple[str, Any]] = [
        ("Model", f"{m.model_id} — {m.name}"),
        ("Artefact SHA-256", (m.sha256, FontFace(family=MONO, size_pt=7))),
        ("Artefact size", f"{m.size_bytes} bytes (safetensors, verified on load)"),
        ("Created", utc(m.created_at)),
        (
            "Architecture",
            f"MLP {len(arch.get('inputs', []))}–{arch.get('hidden_units', '?')}–1, "
            f"{arch.get('activation', '?')} hidden, {out.get('activation', '?')} output",
        ),
        ("Inputs", inputs or DASH),
        ("Output", f"{out.get('name', '?')} ({out.get('unit', '?')})"),
        ("Standardisation", str(arch.get("standardisation", DASH))),
        ("Hyperparameters", ", ".join(f"{k} = {v}" for k, v in hyper.items()) or DASH),
        (
            "Fit",
            f"{fit.get('n_iter', DASH)} L-BFGS iterations, stop: {fit.get('stop_reason', DASH)}",
        ),
        ("Training campaign", str(m.training_campaign_id) if m.training_campaign_id else DASH),
        ("Training runs", _id_ranges(t.get("training_run_ids", [])) or DASH),
        ("Training speeds", values(t.get("speeds_deg_s", []), -1, "°/s")),
        ("Training samples", str(t.get("n_samples", DASH))),
        (
            "Training data SHA-256",
            (str(t.get("training_data_sha256", DASH)), FontFace(family=MONO, size_pt=7)),
        ),
        ("Seed", str(t.get("seed", DASH))),
        (
            "Cross-validated MSE",
            num(m.cv_mse_deg2, 4, "(°/s)²")
            if _finite(m.cv_mse_deg2)
            else _flag("not yet computed"),
        ),
        ("Cross-validated R²", num(m.cv_r2, 4) if _finite(m.cv_r2) else _flag("not yet computed")),
        ("Software at training", ", ".join(f"{k} {v}" for k, v in versions.items()) or DASH),
    ]
    if m.artefact_error:
        rows.insert(2, ("Artefact verification", _flag(f"FAILED: {m.artefact_error}")))
    pdf.kv(rows)
    cv = t.get("cv")
    if cv:
        folds = cv.get("fold_mse_deg2_s2", [])
        r2s = cv.get("fold_r2", [])
        pdf.grid(
            ["Fold", "Test MSE ((°/s)²)", "Test R²", "Iterations"],
            [
                [str(i + 1), num(f, 4), num(r, 4), str(n)]
                for i, (f, r, n) in enumerate(
                    zip(folds, r2s, cv.get("fold_n_iter", [None] * len(folds)), strict=False)
                )
            ]
            + [["pooled", num(cv.get("mse_deg2_s2"), 4), num(cv.get("r2"), 4), DASH]],
            (0.2, 0.3, 0.25, 0.25),
            align=("LEFT", "RIGHT", "RIGHT", "RIGHT"),
            size=7.5,
        )
        if cv.get("curve_iterations"):
            pdf.figure(
                figures.cv_curve_svg(cv),
                "Figure 4 (cf. paper Fig. 8). Cross-validated MSE vs L-BFGS iteration, mean over "
                "the test folds.",
                width=TEXT_W * 0.62,
            )


_MISMATCH_VERDICTS = {
    "explained": ("EXPLAINED", WARN_C),
    "none": ("NONE", PASS_C),
    "unexplained": ("UNEXPLAINED", FAIL_C),
}
_MAX_WINDOWS = 10


def _mismatch(pdf: _Doc) -> None:
    from app.services import mismatch_view as mview

    d = pdf.data
    m: MismatchInfo | None = d.mismatch
    if m is None:
        return
    r = m.result
    pdf.section(pdf.sections[8])
    what = (
        f"the {len(m.run_ids)} done runs of campaign {m.target_id} analysed together as one case"
        if m.scope == "campaign"
        else f"run {m.target_id} on its own"
    )
    pdf.para(
        "The baseline twin was calibrated to the recordings (robust least squares; commanded "
        "speed, injected drift, stop signal and threshold, filter window and stop-command time "
        "known from run.json), the residual located per channel and phase, and candidate "
        "physics from the library added by greedy selection on ΔBIC with held-out runs. "
        f"Analysed: {what} (runs {_id_ranges(list(m.run_ids))}), finished {utc(m.finished_at)}.",
        size=8,
    )
    verdict = str(r.get("verdict"))
    label, color = _MISMATCH_VERDICTS.get(verdict, (verdict.upper(), INK))
    rows: list[tuple[str, Any]] = [
        ("Verdict", (label, FontFace(emphasis="B", color=color))),
        ("Meaning", mview.VERDICT_TEXT.get(verdict, DASH)),
    ]
    remaining = r.get("unexplained") or []
    if remaining:
        rows.append(
            (
                "Still significant",
                "; ".join(f"{c['channel']} {c['phase']} (z {num(c['z'], 1)})" for c in remaining),
            )
        )
    pdf.kv(rows)

    effects = mview.effect_rows(r)
    if effects:
        pdf.subsection("Named physics")
        grid_rows = []
        for e in effects:
            params = "\n".join(f"{p['name']} = {p['text']}" for p in e["parameters"])
            ranges = "\n".join(
                p["range"] + (f" {p['unit']}" if p["range"] != DASH and p["unit"] != "1" else "")
                for p in e["parameters"]
            )
            plaus = "\n".join(
                DASH if p["plausible"] is None else ("yes" if p["plausible"] else "NO")
                for p in e["parameters"]
            )
            grid_rows.append([e["id"], params, ranges, num(e["delta_bic"], 0), plaus])
        pdf.grid(
            ["Effect", "Parameters (value ± 1 SD)", "Reference range", "ΔBIC", "Plausible"],
            grid_rows,
            (0.2, 0.34, 0.2, 0.12, 0.14),
            align=("LEFT", "LEFT", "LEFT", "RIGHT", "LEFT"),
            size=7.2,
        )
        for e in effects:
            pdf.para(f"{e['id']}: {e['explanation']}", size=7.8)

    pdf.subsection("Residual RMS before and after, against the noise floor")
    pdf.grid(
        ["Channel", "Before", "After", "Noise floor", "After ÷ noise"],
        [
            [
                row["label"],
                mview.fmt(row["before"], 3, row["unit"]),
                mview.fmt(row["after"], 3, row["unit"]),
                mview.fmt(row["noise"], 3, row["unit"]),
                num(row["ratio"], 2),
            ]
            for row in mview.rms_rows(r)
        ],
        (0.28, 0.18, 0.18, 0.18, 0.18),
        align=("LEFT", "RIGHT", "RIGHT", "RIGHT", "RIGHT"),
        size=7.5,
    )

    located = r.get("located") or []
    pdf.subsection(f"Located windows (top {min(_MAX_WINDOWS, len(located))} of {len(located)})")
    if located:
        names = r.get("phase_names") or {}
        pdf.grid(
            ["Run", "Channel", "Phase", "Start (s)", "End (s)", "z"],
            [
                [
                    str(w.get("run", DASH)),
                    str(w.get("channel")),
                    f"{w.get('phase')} {names.get(w.get('phase'), '')}",
                    num(w.get("t_start_s"), 2),
                    num(w.get("t_end_s"), 2),
                    num(w.get("z"), 1),
                ]
                for w in located[:_MAX_WINDOWS]
            ],
            (0.18, 0.16, 0.26, 0.14, 0.14, 0.12),
            align=("LEFT", "LEFT", "LEFT", "RIGHT", "RIGHT", "RIGHT"),
            size=7.2,
        )
    else:
        pdf.para("No window where the baseline residual is significant.", size=8)

    ov = m.overlay
    if ov:
        svg = figures.mismatch_overlay_svg(
            ov,
            r.get("noise_floor") or {},
            (r.get("units") or {}).get("channels") or {},
            (r.get("phases") or {}).get(str(ov.get("run"))),
        )
        run_ref = f"run {ov.get('run_id')}" if ov.get("run_id") else str(ov.get("run"))
        pdf.figure(
            svg,
            f"Figure 5. Sim-vs-real mismatch, {run_ref} (“{ov.get('run')}”): joint-1 current and "
            "sensor Δcounts, recording vs the calibrated baseline twin and the twin with the named "
            "effects; below each, the residuals before/after in units of the noise σ (dotted "
            "±3σ). Shaded: phases contact onset, loading, stop, hold.",
        )


def _evidence(pdf: _Doc, ev) -> None:
    """Seals of the campaign and its runs, the audit chain head and the entries about them."""
    pdf.para(
        "Seals: SHA-256 over each finished run's conditions, results, verdict and channel "
        "hashes, and over the campaign's run seals, each also recorded in the append-only "
        "audit log (a hash chain). 'driftguard verify' recomputes every seal and the chain; "
        "keep the chain head below to detect a rewrite of the whole log.",
        size=8,
    )
    if ev.problems:
        pdf.box("\n".join(ev.problems), title="Evidence check failed", fill=(0xFD, 0xE8, 0xE8))
    pdf.kv(
        [
            ("Campaign seal", ev.campaign_seal or "not sealed (not finished)"),
            (
                "Audit chain head",
                f"entry {ev.chain_length}: {ev.chain_head}" if ev.chain_head else "empty",
            ),
        ]
    )
    seals = [[str(i), s or "not sealed"] for i, s in ev.run_seals]
    if seals:
        pdf.grid(
            ["Run", "Seal (SHA-256, hex)"],
            seals,
            (12, 100),
            align=("RIGHT", "LEFT"),
            size=6.0,
            mono_cols=(1,),
            font_size_mono=5.9,
            padding=(0.35, 0.9),
        )
    if ev.notes:
        pdf.subsection("Notes (kept in the audit log; oldest first)")
        pdf.grid(
            ["#", "Time (UTC)", "Who", "On", "Note"],
            [[str(i), utc(at), who, subject, text] for i, at, who, subject, text in ev.notes],
            (10, 30, 24, 22, 92),
            align=("RIGHT", "LEFT", "LEFT", "LEFT", "LEFT"),
            size=6.5,
            padding=(0.35, 0.9),
        )
    if ev.entries:
        pdf.subsection("Audit entries (newest first)")
        pdf.grid(
            ["#", "Time (UTC)", "Who", "Action", "Subject", "From"],
            [
                [str(e.id), utc(e.at), e.actor, e.action, e.subject, e.source or DASH]
                for e in ev.entries
            ],
            (10, 30, 28, 28, 58, 24),
            align=("RIGHT", "LEFT", "LEFT", "LEFT", "LEFT", "LEFT"),
            size=6.0,
            padding=(0.35, 0.9),
        )


def _integrity(pdf: _Doc) -> None:
    d = pdf.data
    pdf.section(pdf.sections[-2])
    pdf.para(
        "SHA-256 of each stored channel's raw little-endian value bytes (before compression), "
        "as recorded when the run was stored; the store re-checks them on every read. Anyone "
        "can recompute them from a CSV or bundle download.",
        size=8,
    )
    rows = []
    last = None
    for s in d.integrity:
        rows.append(
            [
                str(s.run_id) if s.run_id != last else "",
                s.channel,
                s.dtype,
                str(s.n_samples),
                num(s.rate_hz, 0) if s.rate_hz else "irreg.",
                s.units or DASH,
                s.sha256,
            ]
        )
        last = s.run_id
    if d.evidence is not None:
        _evidence(pdf, d.evidence)
    if rows:
        pdf.grid(
            ["Run", "Channel", "dtype", "n", "Hz", "Units", "SHA-256 (hex)"],
            rows,
            (8, 43, 11, 11, 9, 11, 87),
            align=("RIGHT", "LEFT", "LEFT", "RIGHT", "RIGHT", "LEFT", "LEFT"),
            size=6.0,
            mono_cols=(6,),
            font_size_mono=5.9,
            padding=(0.35, 0.9),
        )
    else:
        pdf.para("No stored series.")
    if d.attachments:
        names = ", ".join(sorted(d.attachments))
        pdf.para(
            f"Machine-readable results are attached to this PDF ({names}); the document id's "
            "suffix is the first 8 hex digits of their SHA-256.",
            size=7.5,
            color=MUTED,
        )


def _signoff(pdf: _Doc) -> None:
    d = pdf.data
    if pdf.will_page_break(95):
        pdf.add_page()
    pdf.section(pdf.sections[-1])
    pdf.para(
        "The tester confirms that the tests were carried out as described in section 4 with the "
        "devices of sections 1–2. The reviewer confirms that the results in section 5 were "
        f"checked against the limits of section 3. Document {d.document_id}.",
        size=8,
    )
    pdf.ln(2)
    col_w = (TEXT_W - 8) / 2
    y0 = pdf.get_y()
    for i, role in enumerate(("Tester", "Reviewer")):
        x = MARGIN_L + i * (col_w + 8)
        pdf.set_draw_color(*ACCENT)
        pdf.set_line_width(0.3)
        pdf.rect(x, y0, col_w, 62)
        pdf.set_xy(x + 3, y0 + 2.5)
        pdf.set_font(SANS, "B", 9.5)
        pdf.set_text_color(*ACCENT)
        pdf.cell(col_w - 6, 5, role)
        pdf.set_text_color(*INK)
        y = y0 + 13
        for label in ("Name", "Function / organisation", "Date", "Signature"):
            pdf.set_xy(x + 3, y)
            pdf.set_font(SANS, "", 7.5)
            pdf.set_text_color(*MUTED)
            pdf.cell(col_w - 6, 4, label)
            pdf.set_draw_color(*INK)
            pdf.set_line_width(0.2)
            gap = 14 if label == "Signature" else 8
            pdf.line(x + 3, y + gap, x + col_w - 3, y + gap)
            y += gap + 3
    pdf.set_text_color(*INK)
    pdf.set_draw_color(*RULE)
    pdf.set_y(y0 + 66)
    pdf.para(
        "This document is generated from stored, checksummed data; a saved measurement is never "
        "edited. Changes require a new run and a new report.",
        size=7.5,
        color=MUTED,
    )


# --- entry point -----------------------------------------------------------------------------


def _numbered(pdf: _Doc, title: str) -> str:
    """The numbered heading of the optional section whose title starts with ``title``."""
    return next(s for s in pdf.sections if s.split(" ", 1)[1].startswith(title))


def render_pdf(data: ReportData) -> bytes:
    """The report as PDF bytes."""
    pdf = _Doc(data)
    kind = "campaign" if data.kind == "campaign" else "run"
    pdf.set_title(f"ISO/TS 15066 collision test report — {data.subject}")
    pdf.set_subject(f"DriftGuard {kind} report {data.document_id}")
    pdf.set_author("DriftGuard")
    pdf.set_creator(f"DriftGuard {data.software_version} ({data.git_commit})")
    pdf.set_keywords(["ISO/TS 15066", "collision test", data.document_id])
    pdf.set_lang("en")
    pdf.set_creation_date(data.generated_at)
    for name, blob in sorted(data.attachments.items()):
        pdf.embed_file(bytes=blob, basename=name, modification_date=data.generated_at)
    _cover(pdf)
    _system(pdf)
    _device(pdf)
    _region(pdf)
    _protocol(pdf)
    _results(pdf)
    _plots(pdf)
    _allowable(pdf)
    _model(pdf)
    _mismatch(pdf)
    if data.comparison is not None:
        compare_section.render(pdf, _numbered(pdf, "Comparison with campaign"))
    if data.overlay is not None:
        overlay_section.render(pdf, _numbered(pdf, OVERLAY_SECTION))
    _integrity(pdf)
    _signoff(pdf)
    return bytes(pdf.output())
