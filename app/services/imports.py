"""The import use case: recording bundles into the store, for the REST upload and ``driftguard
import`` alike.

Every run of a bundle (or case) is validated by the bundle reader and scored (metrics, verdict:
:func:`app.analysis.scoring.judge_run`) before anything is written; then the new campaign (when
one is made), every run with its series and the re-assessed verdicts are stored in ONE
transaction (:func:`app.storage.repository.transaction`). On any error nothing is stored — no
campaign is created and then deleted again.
"""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

from app.analysis.iso15066 import get_region
from app.analysis.scoring import judge_run
from app.bundles import RunBundle
from app.jobs.campaigns import PRESET_UPLOAD, PlanError, refresh_uncertainty
from app.jobs.recordings import bundle_channels, bundle_recording, bundle_spec
from app.storage import repository as repo
from app.storage.errors import NotFoundError
from app.storage.records import Campaign, Run


def known_region(region_id: str) -> str | None:
    """A bundle's body region if it names a known region (else the default is used)."""
    try:
        return get_region(region_id).region_id if region_id else None
    except ValueError:
        return None


def import_bundles(
    session: Session,
    bundles: Sequence[RunBundle],
    *,
    source_file: str,
    campaign_id: int | None = None,
    name: str | None = None,
) -> tuple[Campaign, list[Run]]:
    """Store ``bundles`` as done runs of ``campaign_id`` (or of a new ``upload`` campaign), then
    re-assess the campaign's verdicts with the repeatability its repeated runs show.

    Raises:
        PlanError: ``campaign_id`` does not exist or names a campaign DriftGuard ran (imported
            runs join only imported campaigns).
    """
    if not bundles:
        raise PlanError("bundles", f"{source_file}: no run in the bundle")
    if campaign_id is not None:
        try:
            target = repo.get_campaign(session, campaign_id)
        except NotFoundError:
            raise PlanError("campaign_id", f"campaign {campaign_id} does not exist") from None
        if target.preset != PRESET_UPLOAD:
            # a campaign DriftGuard ran is evidence of what it measured: recordings from
            # elsewhere would change its verdicts and mean force unseen
            raise PlanError(
                "campaign_id",
                f"campaign {campaign_id} was run by DriftGuard (preset {target.preset!r}); "
                f"imported recordings join only an imported campaign (preset "
                f"{PRESET_UPLOAD!r}) — leave campaign_id out to create one",
            )
    items = []
    for b in bundles:
        spec = bundle_spec(b, source_file=source_file)
        reason = b.meta.extra.get("stop_reason")
        judged = judge_run(
            spec,
            bundle_recording(b, spec),
            body_region=known_region(b.meta.body_region),
            stop_reason=str(reason) if reason else None,
            drift_a_per_s=b.meta.drift_ma_s * 1e-3,
        )
        results = {
            "stop_time_s": judged.stop_time_s,
            "stop_reason": judged.stop_reason,
            "metrics": judged.metrics,
            "verdict": judged.verdict,
        }
        items.append((spec, bundle_channels(b), results))

    def work() -> tuple[int, list[int]]:
        target_id = campaign_id
        if target_id is None:
            target_id = repo.create_campaign(
                session,
                name=name or source_file,
                preset=PRESET_UPLOAD,
                status="done",
                body_region=known_region(bundles[0].meta.body_region),
                config={"source_file": source_file},
            ).id
        stored = repo.import_recorded_runs(session, target_id, items)
        refresh_uncertainty(session, target_id)
        return target_id, [r.id for r in stored]

    target_id, run_ids = repo.transaction(session, work)
    return repo.get_campaign(session, target_id), [repo.get_run(session, i) for i in run_ids]
