"""A campaign's verdict from its runs' verdicts, and the repeatability its repetitions show.

Campaign verdict (decision rule): ``pass`` only if every evaluation run is done, valid and
passes; ``fail`` if any valid run fails; otherwise ``inconclusive`` — an inconclusive run, an
invalid run, or a run that did not finish leaves the question open. The counts come with it.

Pure: inputs are plain run summaries (:class:`RunVerdictInput`), so the web, the PDF, the API
and the CLI replication count the same way.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from .uncertainty import Repeatability, pooled_repeatability
from .validity import verdict_view

CAMPAIGN_LABELS = ("pass", "fail", "inconclusive")
RULE = (
    "pass only if every evaluation run is done, valid and passes; fail if any valid run fails; "
    "otherwise inconclusive"
)


@dataclass(frozen=True)
class RunVerdictInput:
    """What the campaign rule needs of one evaluation run. ``condition``: the key of repeated
    runs (speed °/s, drift mA/s, compensation); ``verdict``/``metrics``: the stored dicts
    (``None`` for a run that is not done)."""

    run_id: int | None
    condition: tuple
    verdict: dict[str, Any] | None
    metrics: dict[str, Any] | None = None
    done: bool = True


def campaign_repeatability(runs: Iterable[RunVerdictInput]) -> Repeatability:
    """Pooled within-condition spread of the valid, done runs' judged forces."""
    groups: dict[tuple, list[tuple[float, float | None]]] = {}
    for r in runs:
        v = verdict_view(r.verdict, r.metrics) if r.done else None
        if v is None or v.get("label") == "invalid":
            continue
        qs = v.get("quasi_static_force_n")
        if qs is None:
            continue
        groups.setdefault(r.condition, []).append((float(qs), v.get("peak_transient_force_n")))
    return pooled_repeatability(groups.values())


def campaign_verdict(runs: Sequence[RunVerdictInput]) -> dict[str, Any]:
    """``{"label", "counts", "rule", "run_ids"}`` over the evaluation runs; ``label`` ``None``
    for a campaign with no evaluation run."""
    counts = {"pass": 0, "fail": 0, "inconclusive": 0, "invalid": 0, "not_done": 0}
    ids: dict[str, list[int]] = {k: [] for k in counts}
    for r in runs:
        v = verdict_view(r.verdict, r.metrics) if r.done else None
        key = "not_done" if v is None else str(v.get("label") or "not_done")
        if key not in counts:
            key = "inconclusive"
        counts[key] += 1
        if r.run_id is not None:
            ids[key].append(r.run_id)
    total = sum(counts.values())
    if total == 0:
        label = None
    elif counts["fail"]:
        label = "fail"
    elif counts["pass"] == total:
        label = "pass"
    else:
        label = "inconclusive"
    return {"label": label, "counts": {**counts, "total": total}, "rule": RULE, "run_ids": ids}


__all__ = [
    "CAMPAIGN_LABELS",
    "RULE",
    "RunVerdictInput",
    "campaign_repeatability",
    "campaign_verdict",
]
