"""Recovery when a worker starts: runs left ``running`` by a worker that died, and stale cell locks.

A worker that is killed (power cut, OOM, ``kill -9``) mid-run leaves its run ``running`` for ever
and, for a physical run, its cell's huey lock held, so that no later run on that cell would
start. The arm itself is safe — every ``speedj`` carries ``t`` ≤ 3 cycles and the controller
halts it — but the records are not. :func:`recover_orphaned_runs` marks such runs
``interrupted`` (with a log line saying why), releases their cells' locks and lets their
campaigns move on. Only call it where no other worker can be executing runs of the same
database: ``driftguard serve`` (its embedded worker is the only one) does by default;
``driftguard worker --recover`` does when asked.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from app.jobs import campaigns as campaign_jobs
from app.jobs.system import JobSystem
from app.storage import repository as repo
from app.storage.errors import IllegalTransitionError

log = logging.getLogger(__name__)

ORPHAN_MESSAGE = (
    "found 'running' when a worker started: the worker executing it stopped (crash or kill); "
    "a physical run's arm was halted by the speedj dead-man (t ≤ 3 cycles); re-queue to repeat"
)


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover_orphaned_runs` did."""

    interrupted_run_ids: tuple[int, ...]
    released_locks: tuple[str, ...]


def recover_orphaned_runs(system: JobSystem) -> Recovery:
    """Mark every ``running`` run ``interrupted``, release the cell locks, advance campaigns."""
    interrupted: list[int] = []
    campaigns: set[int] = set()
    cells: set[str] = set()
    with system.session_factory() as s:
        offset = 0
        running = []
        while True:
            page = repo.list_runs(s, status="running", limit=500, offset=offset)
            running += page.items
            offset += len(page.items)
            if not page.items or offset >= page.total:
                break
        for run in running:
            try:
                repo.interrupt_run(s, run.id, ORPHAN_MESSAGE)
            except IllegalTransitionError:  # finished meanwhile
                continue
            repo.append_run_log(s, run.id, ORPHAN_MESSAGE)
            interrupted.append(run.id)
            campaigns.add(run.campaign_id)
            if run.device_cell_id:
                cells.add(run.device_cell_id)
        robots = repo.list_devices(s, kind="robot", limit=500, offset=0).items
        cells.update(f"robot-{d.id}" for d in robots)
    released = system.huey.flush_locks(*(f"cell:{c}" for c in sorted(cells)))
    for cid in sorted(campaigns):
        campaign_jobs.advance_campaign(system, cid)
    if interrupted or released:
        log.warning("recovered %d orphaned run(s) %s; released lock(s) %s",
                    len(interrupted), interrupted, sorted(released))  # fmt: skip
    return Recovery(tuple(interrupted), tuple(sorted(released)))
