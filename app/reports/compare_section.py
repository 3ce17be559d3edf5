"""The campaign report's comparison section (printed when the report was asked to compare the
campaign with another: ``report.pdf?compare_with=A``). Kept apart from :mod:`app.reports.pdf`,
which calls :func:`render` with its document."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from app.reports import figures

if TYPE_CHECKING:
    from app.reports.pdf import _Doc


def _n(value: Any, digits: int = 1) -> str:
    return "—" if value is None else f"{float(value):.{digits}f}"


def _force(side: dict[str, Any] | None) -> str:
    if not side or side.get("force_mean_n") is None:
        return "—"
    return (
        f"{side['force_mean_n']:.1f} ± {side.get('force_sd_n') or 0.0:.1f} (n = {side['n_runs']})"
    )


def _d_star(headline: dict[str, Any]) -> str:
    if headline.get("status") != "done" or not headline.get("modes"):
        return str(headline.get("status", "not computed"))
    return "; ".join(
        f"compensation {mode}: {_n(d.get('d_star_ma_s'))} mA/s"
        for mode, d in headline["modes"].items()
    )


def render(pdf: _Doc, title: str) -> None:
    """Section ``title``: both campaigns, the per-condition table and the force figure."""
    cmp = pdf.data.comparison
    assert cmp is not None
    a, b = cmp["a"], cmp["b"]
    pdf.section(title)
    pdf.para(
        f"This campaign (B: {b['campaign_id']} “{b['name']}”) against campaign A: "
        f"{a['campaign_id']} “{a['name']}”. Per condition (speed, drift, compensation): the "
        "mean ± SD of the steady-state force over the valid evaluation runs, the difference "
        f"B − A and Welch's two-sided t-test of it (significant at p < {cmp['alpha']}; a "
        "condition with fewer than two runs on a side, or in one campaign only, is not tested).",
        size=8,
    )
    pdf.kv(
        [
            ("Campaign A verdict", (a["verdict"] or {}).get("label", "—")),
            ("Campaign B verdict", (b["verdict"] or {}).get("label", "—")),
            ("D* of A (stored)", _d_star(a["headline"])),
            ("D* of B (stored)", _d_star(b["headline"])),
            ("Same body region", "yes" if cmp["same_body_region"] else "NO: different limits"),
        ]
    )
    rows = []
    for r in cmp["conditions"]:
        sig = r["test"] if r["significant"] is None else ("yes" if r["significant"] else "no")
        rows.append(
            [
                _n(r["speed_deg_s"]),
                _n(r["drift_ma_s"], 0),
                "on" if r["compensation"] else "off",
                _force(r["a"]),
                (r["a"] or {}).get("verdict") or "—",
                _force(r["b"]),
                (r["b"] or {}).get("verdict") or "—",
                _n(r["difference_n"]),
                "—" if r["p_value"] is None else f"{r['p_value']:.3f}",
                sig,
            ]
        )
    pdf.grid(
        [
            "°/s",
            "mA/s",
            "Comp.",
            "A: F_ss (N)",
            "A",
            "B: F_ss (N)",
            "B",
            "B − A (N)",
            "p",
            "Significant",
        ],
        rows,
        [9, 9, 9, 27, 11, 27, 11, 14, 11, 52],
        align=[
            "RIGHT",
            "RIGHT",
            "LEFT",
            "RIGHT",
            "LEFT",
            "RIGHT",
            "LEFT",
            "RIGHT",
            "RIGHT",
            "LEFT",
        ],
        size=6.8,
    )
    svg = figures.comparison_svg(cmp)
    pdf.figure(
        svg,
        f"Comparison: steady-state force (mean ± SD) against drift rate, campaign A "
        f"({a['campaign_id']}) dashed, campaign B ({b['campaign_id']}) solid; compensation off "
        "red, on blue; black dashed: the body region's quasi-static force limit.",
    )
