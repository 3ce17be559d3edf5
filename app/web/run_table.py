"""Filtering and sorting a campaign's run table (the campaign page's ``?speed=…&sort=…``).

Pure functions over stored :class:`~app.storage.records.Run` records: the page passes its
query parameters, gets the rows to show and the choices each filter offers (the values the
campaign's runs really have).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from app.analysis.validity import verdict_label, verdict_view
from app.storage.records import Run


def _margin_n(r: Run) -> float | None:
    v = verdict_view(r.verdict, r.metrics)
    m = None if v is None else v.get("quasi_static_margin_n")
    return None if m is None else float(m)


def _force_n(r: Run) -> float | None:
    f = (r.metrics or {}).get("steady_state_force_n")
    return None if f is None or not math.isfinite(float(f)) else float(f)


#: A run's verdict labels (``verdict_label``).
VERDICT_LABELS = ("pass", "fail", "inconclusive", "invalid")

#: Sort keys of the run table: query value → (label, key of a run).
SORT_KEYS: dict[str, tuple[str, Callable[[Run], Any]]] = {
    "run": ("run id", lambda r: r.id),
    "index": ("index in campaign", lambda r: r.index_in_campaign),
    "speed": ("speed", lambda r: r.speed_deg_s),
    "drift": ("drift", lambda r: r.drift_ma_s),
    "force": ("steady-state force", _force_n),
    "margin": ("margin to the limit", _margin_n),
    "status": ("status", lambda r: r.status),
    "verdict": ("verdict", lambda r: verdict_label(r.verdict, r.metrics)),
}


@dataclass(frozen=True)
class RunFilter:
    """What the table keeps: each field None = any. Speeds °/s and drifts mA/s as stored."""

    speed_deg_s: float | None = None
    drift_ma_s: float | None = None
    compensation: bool | None = None
    status: str | None = None
    verdict: str | None = None
    phase: str | None = None

    def keeps(self, r: Run) -> bool:
        return (
            (self.speed_deg_s is None or math.isclose(r.speed_deg_s, self.speed_deg_s))
            and (self.drift_ma_s is None or math.isclose(r.drift_ma_s, self.drift_ma_s))
            and (self.compensation is None or bool(r.compensation) == self.compensation)
            and (self.status is None or r.status == self.status)
            and (self.verdict is None or verdict_label(r.verdict, r.metrics) == self.verdict)
            and (self.phase is None or r.conditions.get("phase") == self.phase)
        )

    @property
    def active(self) -> bool:
        return any(v is not None for v in vars(self).values())


def table(runs: Sequence[Run], f: RunFilter, sort: str = "index", descending: bool = False):
    """The runs ``f`` keeps, sorted by ``sort`` (a :data:`SORT_KEYS` key; runs without a value
    — no force yet, no verdict — last either way). KeyError for an unknown ``sort``."""
    key = SORT_KEYS[sort][1]
    keyed = [(key(r), r) for r in runs if f.keeps(r)]
    have = [(k, r) for k, r in keyed if k not in (None, "")]
    have.sort(key=lambda kr: (kr[0], kr[1].id), reverse=descending)
    return [r for _, r in have] + [r for k, r in keyed if k in (None, "")]


def choices(runs: Sequence[Run]) -> dict[str, list[Any]]:
    """The values each filter can take in these runs (sorted)."""
    return {
        "speed": sorted({r.speed_deg_s for r in runs}),
        "drift": sorted({r.drift_ma_s for r in runs}),
        "status": sorted({r.status for r in runs}),
        "verdict": sorted({v for r in runs if (v := verdict_label(r.verdict, r.metrics))}),
        "phase": sorted({str(p) for r in runs if (p := r.conditions.get("phase"))}),
    }
