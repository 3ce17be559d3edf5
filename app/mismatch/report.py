"""Self-contained HTML report of a mismatch analysis (matplotlib PNGs inlined as base64)."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from ..core.effects import CANDIDATES
from .analyse import MismatchAnalyser
from .locate import PHASE_NAMES, PHASES
from .replay import CHANNEL_UNITS, CHANNELS

_PHASE_COLOURS = ("#ffffff", "#fde9c9", "#fbd3a0", "#d7e9f7", "#e3f3dd")


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def _shade(ax, bounds) -> None:
    for p in range(5):
        ax.axvspan(bounds[p], bounds[p + 1], color=_PHASE_COLOURS[p], alpha=0.6, lw=0)


def overlay_figures(a: MismatchAnalyser, max_runs: int = 3) -> list[tuple[str, str]]:
    """(title, base64 PNG) per run: recording vs baseline vs final, and normalised residuals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    for k, (run, ph) in enumerate(zip(a.runs_, a.phases_, strict=True)):
        if k >= max_runs:
            break
        pb = a.baseline_fit_.prediction_[k]
        pa = a.final_fit_.prediction_[k]
        rb = a.baseline_fit_.residuals_[k]
        ra = a.final_fit_.residuals_[k]
        fig, axes = plt.subplots(4, 2, figsize=(12, 10), sharex=True)
        for row, ch in enumerate(CHANNELS):
            t = run.times(ch)
            ax = axes[row, 0]
            _shade(ax, ph.bounds)
            ax.plot(t, run.observed()[ch], ".", ms=1.5, color="0.5", label="recording")
            ax.plot(t, pb[ch], "-", lw=1.0, color="tab:red", label="baseline twin")
            ax.plot(t, pa[ch], "-", lw=1.0, color="tab:blue", label="twin + effects")
            ax.set_ylabel(f"{ch} ({CHANNEL_UNITS[ch]})")
            ax = axes[row, 1]
            _shade(ax, ph.bounds)
            n = a.noise_[ch]
            ax.plot(t, _smooth(rb[ch] / n), "-", lw=0.8, color="tab:red", label="before")
            ax.plot(t, _smooth(ra[ch] / n), "-", lw=0.8, color="tab:blue", label="after")
            ax.axhline(0, color="k", lw=0.5)
            ax.set_ylabel(f"{ch}: Σr/(σ√10), 0.1 s")
        axes[0, 0].legend(fontsize=7, loc="upper left")
        axes[0, 1].legend(fontsize=7, loc="upper left")
        axes[-1, 0].set_xlabel("time (s)")
        axes[-1, 1].set_xlabel("time (s)")
        fig.suptitle(f"run {run.name}: phases P1–P5 shaded")
        out.append((run.name, _png(fig)))
    return out


def _smooth(z: np.ndarray, n: int = 10) -> np.ndarray:
    if z.size < n:
        return z
    return np.convolve(z, np.ones(n) / np.sqrt(n), mode="same")


def _table(rows: list[list[str]], header: list[str]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><tr>{h}</tr>{body}</table>"


def _significance_table(table: dict) -> str:
    rows = []
    for ch in CHANNELS:
        cells = []
        for p in PHASES:
            c = table[ch][p]
            cells.append(f"{c['z']:.1f} ({c['rms_over_noise']:.2f}σ)" if c["n_blocks"] else "–")
        rows.append([ch, *cells])
    return _table(rows, ["channel", *(f"{p} {PHASE_NAMES[p]}" for p in PHASES)])


def render_html(a: MismatchAnalyser, title: str = "Sim-vs-real mismatch") -> str:
    """The report as one HTML string (no external resources)."""
    d = a.to_dict()
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #bbb;"
        "padding:3px 6px;font-size:13px}th{background:#eee}.v{font-size:20px}</style>",
        "</head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='v'>Verdict: <b>{html.escape(d['verdict'])}</b> — runs: "
        f"{html.escape(', '.join(d['runs']))}</p>",
    ]
    for warning in d.get("warnings", []):
        parts.append(f"<p style='color:#a00'><b>Warning:</b> {html.escape(warning)}</p>")
    if d["effects"]:
        parts.append("<h2>Named physics</h2>")
        for e in d["effects"]:
            info = CANDIDATES[e["id"]]
            parts.append(f"<h3>{html.escape(e['id'])}: {html.escape(info.title)}</h3>")
            parts.append(f"<p>{html.escape(e['explanation'])}</p>")
            rows = []
            for k, v in e["parameters"].items():
                pl = e["plausibility"].get(k)
                rng = f"{pl['range'][0]:.3g}–{pl['range'][1]:.3g}" if pl else ""
                ok = ("yes" if pl["plausible"] else "NO") if pl else ""
                rows.append(
                    [
                        k,
                        f"{v:.4g}",
                        f"{e['uncertainty'].get(k, float('nan')):.2g}",
                        e["units"].get(k, ""),
                        rng,
                        ok,
                    ]
                )
            parts.append(
                _table(rows, ["parameter", "value", "1 SD", "unit", "reference range", "plausible"])
            )
            ho = e["held_out_gain"]
            parts.append(
                f"<p>ΔBIC {e['delta_bic']:.0f}; held-out-run cost gain "
                f"{'n/a' if ho is None else f'{ho:.0f}'}; fitter form: "
                f"{html.escape(info.fitter_form)}"
                f"{' + second term (refined)' if e.get('refined_form') else ''}.</p>"
            )
    elif d["verdict"] == "none":
        parts.append("<p>No significant residual: the baseline twin explains this case.</p>")
    else:
        parts.append(
            "<p>A significant residual remains that no candidate of the library accounts for; "
            "see the located windows below.</p>"
        )
    rows = [
        [
            ch,
            f"{d['rms_before'][ch]:.4g}",
            f"{d['rms_after'][ch]:.4g}",
            f"{d['noise_floor'][ch]:.4g}",
            f"{d['rms_after_over_noise'][ch]:.2f}",
            CHANNEL_UNITS[ch],
        ]
        for ch in CHANNELS
    ]
    parts.append("<h2>Residual RMS</h2>")
    parts.append(
        _table(rows, ["channel", "before", "after", "noise floor", "after / noise", "unit"])
    )
    parts.append("<h2>Where: significance z per channel × phase (before)</h2>")
    parts.append(_significance_table(d["significance_before"]))
    parts.append("<h2>After</h2>")
    parts.append(_significance_table(d["significance_after"]))
    parts.append("<h2>Located windows (before)</h2>")
    parts.append(
        _table(
            [
                [
                    w["run"],
                    w["channel"],
                    w["phase"],
                    f"{w['t_start_s']:.2f}",
                    f"{w['t_end_s']:.2f}",
                    f"{w['z']:.1f}",
                ]
                for w in d["located"][:25]
            ],
            ["run", "channel", "phase", "t start (s)", "t end (s)", "z"],
        )
    )
    parts.append("<h2>Baseline parameters</h2>")
    parts.append(
        _table(
            [
                [
                    k,
                    _num(v, ".5g"),
                    _num(d["baseline_uncertainty"].get(k), ".2g"),
                    _num(d["final_baseline_parameters"].get(k), ".5g"),
                    d["units"]["baseline_parameters"].get(k, ""),
                ]
                for k, v in d["baseline_parameters"].items()
            ],
            ["parameter", "baseline fit", "1 SD", "with effects", "unit"],
        )
    )
    parts.append("<h2>Overlays and residuals</h2>")
    for name, png in overlay_figures(a):
        parts.append(f"<h3>{html.escape(name)}</h3><img src='data:image/png;base64,{png}'>")
    parts.append("<h2>Candidate scores per round</h2>")
    for i, rnd in enumerate(d["rounds"]):
        parts.append(f"<h3>round {i + 1}</h3>")
        parts.append(
            _table(
                [
                    [
                        r["id"] + (" (refine)" if r.get("refinement") else ""),
                        f"{r['delta_bic']:.0f}",
                        f"{r['excess_fraction']:.2f}",
                    ]
                    for r in rnd
                ],
                ["candidate", "ΔBIC", "share of excess χ²"],
            )
        )
    parts.append("</body></html>")
    return "\n".join(parts)


def _num(value, spec: str) -> str:
    """A number in ``spec``; a per-run list as its values; text as it is; None as a dash."""
    if value is None:
        return "—"
    if isinstance(value, str):
        return value
    if isinstance(value, list | tuple):
        return ", ".join(f"{v:{spec}}" for v in value)
    return f"{value:{spec}}"


def write_html(a: MismatchAnalyser, path: str | Path, title: str | None = None) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_html(a, title or "Sim-vs-real mismatch"), encoding="utf-8")
    return p
