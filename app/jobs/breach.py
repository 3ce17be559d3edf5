"""The twin breach search of a campaign's allowable-drift page, as a background job.

The search bisects the drift rate at which the simulated UR10 twin (default plant, 4 °/s, no
compensation) first drives the surrogate past the campaign's body-region limit: a few seconds
of twin runs, so it never runs inside a GET. It is queued when a campaign is done (with the
headline D*) or from the page's button, and stored as the campaign's ``"breach"`` row of the
analyses table (:mod:`app.jobs.analysis_state`), read as
``{"status": "queued" | "running" | "done" | "failed", "region": id, "seed": n,
"result": {...}, "error": ...}``; ``result`` is
:func:`app.compensator.breach_search`'s dict (``breach_drift_ma_s``, ``bracket_lo_ma_s``,
``bracket_hi_ma_s``, ``force_at_breach_n``, ``limit_n``, ``n_evaluations``,
``run_duration_s``, ``note``).
"""

from __future__ import annotations

import math
import traceback
from typing import TYPE_CHECKING, Any

from app.analysis.iso15066 import DEFAULT_REGION
from app.core.params import PlantParams
from app.jobs import analysis_state
from app.jobs.campaigns import BREACH_KEY
from app.storage import repository as repo
from app.storage.records import Campaign

if TYPE_CHECKING:
    from app.jobs.system import JobSystem

KEY = BREACH_KEY
#: Offset of the search's noise seed from the campaign's own (the paper script's choice).
SEED_OFFSET = 3
ACTIVE = ("queued", "running")


def seed_of(campaign: Campaign) -> int:
    """The twin seed of a campaign's breach search."""
    return int(campaign.config.get("request", {}).get("seed", 0)) + SEED_OFFSET


def stored(session, campaign_id: int) -> dict[str, Any]:
    """The stored search (``{"status": "not computed"}`` when none was queued)."""
    return analysis_state.load(session, KEY, campaign_id)


def _json_safe(d: dict[str, Any]) -> dict[str, Any]:
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()}


def compute_and_store(system: JobSystem, campaign_id: int) -> None:
    """The ``breach_search`` task: run the search and store it on the campaign."""
    from app.compensator import breach_search

    with system.session_factory() as s:
        campaign = repo.get_campaign(s, campaign_id)
        region = campaign.body_region or DEFAULT_REGION
        seed = seed_of(campaign)
        state = {"region": region, "seed": seed}
        analysis_state.save(s, KEY, campaign_id, {"status": "running", **state})
    try:
        result = _json_safe(breach_search(PlantParams(), region, seed=seed))
    except Exception as exc:  # stored and shown; the campaign is untouched
        final = {
            "status": "failed",
            **state,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=5),
        }
    else:
        final = {"status": "done", **state, "result": result}
    with system.session_factory() as s:
        analysis_state.save(s, KEY, campaign_id, final)


__all__ = ["ACTIVE", "KEY", "compute_and_store", "seed_of", "stored"]
