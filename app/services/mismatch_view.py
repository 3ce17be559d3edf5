"""How a stored sim-vs-real mismatch result is shown: the verdict's words, numbers with units
in degrees on human surfaces (:mod:`app.vocabulary`), and the rows of the effects, RMS and
significance tables — one place for the mismatch page and the PDF's mismatch section. Pure:
the result JSON in (``driftguard mismatch --json``), plain rows out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from app.vocabulary import MISMATCH_CHANNELS, shown, shown_unit

CHANNEL_LABELS = MISMATCH_CHANNELS
VERDICT_TEXT = {
    "explained": "a significant mismatch, explained by the named physics below",
    "none": "no significant mismatch: the baseline twin explains the recording",
    "unexplained": "a significant mismatch that no candidate of the library accounts for",
}
_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def fmt(value: Any, sig: int = 3, unit: str = "") -> str:
    """A number with ``sig`` significant digits (×10ⁿ outside 10⁻³–10⁵), typographic minus,
    and its unit; an em dash when missing or not finite. Text is returned as it is; a list
    (a per-run parameter) as its values joined by commas."""
    if isinstance(value, str):
        return value
    if isinstance(value, list | tuple):
        text = ", ".join(fmt(v, sig) for v in value) or "—"
        return f"{text} {unit}" if unit and unit != "1" else text
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return "—"
    v = float(value)
    if v != 0 and not (1e-3 <= abs(v) < 1e5):
        mantissa, exp = f"{v:.{max(sig - 1, 0)}e}".split("e")
        text = f"{mantissa}×10{str(int(exp)).translate(_SUPERSCRIPT)}"
    elif abs(v) >= 10 ** (sig - 1):
        text = f"{v:.0f}"
    else:
        text = f"{v:.{sig}g}"
    text = text.replace("-", "−")
    return f"{text} {unit}" if unit and unit != "1" else text


def effect_rows(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Per selected effect: id, title, ΔBIC, held-out gain, magnitude, explanation and its
    parameters (value, 1 SD, unit, reference range, plausible)."""
    from app.core.effects import CANDIDATES

    out = []
    for e in result.get("effects") or []:
        info = CANDIDATES.get(e["id"])
        params = []
        for name, value_si in (e.get("parameters") or {}).items():
            # angles in degrees for people (app.vocabulary); the JSON result stays SI
            unit_si = (e.get("units") or {}).get(name, "")
            value, unit = shown(value_si, unit_si)
            sd, _ = shown((e.get("uncertainty") or {}).get(name), unit_si)
            pl = (e.get("plausibility") or {}).get(name) or {}
            rng, _ = shown(list(pl.get("range") or [None, None]), unit_si)
            params.append(
                {
                    "name": name,
                    "value": value,
                    "sd": sd,
                    "unit": unit,
                    "text": f"{fmt(value, 4)} ± {fmt(sd, 2)}"
                    + (f" {unit}" if unit and unit != "1" else ""),
                    "range": f"{fmt(rng[0])}–{fmt(rng[1])}" if pl else "—",
                    "plausible": pl.get("plausible"),
                }
            )
        out.append(
            {
                "id": e["id"],
                "title": info.title if info else e["id"],
                "fitter_form": info.fitter_form if info else "",
                "refined_form": bool(e.get("refined_form")),
                "delta_bic": e.get("delta_bic"),
                "held_out_gain": e.get("held_out_gain"),
                "magnitude": shown(e.get("magnitude"), e.get("magnitude_unit", ""))[0],
                "magnitude_definition": e.get("magnitude_definition", ""),
                "magnitude_unit": shown_unit(e.get("magnitude_unit", ""))[1],
                "explanation": e.get("explanation", ""),
                "parameters": params,
                "plausible": all(p["plausible"] is not False for p in params),
            }
        )
    return out


def rms_rows(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Per channel: RMS of the residual before / after, the noise floor, after ÷ noise."""
    units = (result.get("units") or {}).get("channels") or {}
    out = []
    for ch in result.get("noise_floor") or {}:
        unit_si = units.get(ch, "")
        out.append(
            {
                "channel": ch,
                "label": CHANNEL_LABELS.get(ch, ch),
                "unit": shown_unit(unit_si)[1],
                "before": shown((result.get("rms_before") or {}).get(ch), unit_si)[0],
                "after": shown((result.get("rms_after") or {}).get(ch), unit_si)[0],
                "noise": shown(result["noise_floor"][ch], unit_si)[0],
                "ratio": (result.get("rms_after_over_noise") or {}).get(ch),
            }
        )
    return out


def significance_rows(result: Mapping[str, Any]) -> tuple[list[str], list[dict[str, Any]]]:
    """(phase ids, rows): per channel and phase, z before and after, whether significant."""
    before = result.get("significance_before") or {}
    after = result.get("significance_after") or {}
    threshold = float((result.get("thresholds") or {}).get("cell_z", 8.0))
    phases: list[str] = []
    for row in before.values():
        phases = list(row)
        break
    rows = []
    for ch, row in before.items():
        cells = []
        for ph in phases:
            b = row.get(ph) or {}
            a = (after.get(ch) or {}).get(ph) or {}
            n = b.get("n_blocks", 0)
            cells.append(
                {
                    "phase": ph,
                    "z_before": b.get("z") if n else None,
                    "z_after": a.get("z") if n else None,
                    "rms_over_noise_before": b.get("rms_over_noise") if n else None,
                    "significant_before": bool(n and (b.get("z") or 0) > threshold),
                    "significant_after": bool(n and (a.get("z") or 0) > threshold),
                }
            )
        rows.append({"channel": ch, "label": CHANNEL_LABELS.get(ch, ch), "cells": cells})
    return phases, rows
