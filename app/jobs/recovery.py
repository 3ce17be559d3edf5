"""Recovery when a worker starts: runs left ``running`` by a worker that died, work whose
queue task was lost, and stale cell locks.

A worker that is killed (power cut, OOM, ``kill -9``) mid-run leaves its run ``running`` for ever
and, for a physical run, its cell's huey lock held, so that no later run on that cell would
start. The arm itself is safe — every ``speedj`` carries ``t`` ≤ 3 cycles and the controller
halts it — but the records are not. :func:`recover_orphaned_runs` marks such runs
``interrupted`` (with a log line saying why), releases their cells' locks and lets their
campaigns move on.

A worker killed after it took a task off the queue but before it marked the run ``running``
(or mid-training) loses that task: its runs stay ``queued`` and its campaign in its stage for
ever. :func:`recover_orphaned_runs` therefore also re-enqueues every ``queued`` run of a
campaign's active stage that no queued or scheduled task carries (it never started, so this is
not a retry), re-enqueues a training stage whose task is gone and every campaign analysis (the
headline D*, the twin breach search) and every sim-vs-real mismatch analysis (an ``analyses``
row) left ``queued`` or ``running`` without a task (they compute from stored data only, so
running one again is safe), and advances every active
campaign (one whose stage has nothing left to do moves on or fails, instead of staying
``running``). An interrupted *simulated* run is re-queued once, by itself (the twin is
seeded: the copy repeats it; its conditions say ``"requeued_by": "recovery"``, and a copy that
is interrupted in turn is not re-queued again); a physical run never is — a person decides
whether the arm runs again. Only call it where no other worker can be executing runs of the same
database: ``driftguard serve`` (its embedded worker is the only one) does by default;
``driftguard worker --recover`` does when asked.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from app.jobs import campaigns as campaign_jobs
from app.jobs import mismatch as mismatch_jobs
from app.jobs import report as report_jobs
from app.jobs.headline import MC_RUNS
from app.jobs.system import JobSystem
from app.storage import analyses as analyses_store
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
    #: ``queued`` runs of an active stage that no task carried, queued again
    requeued_run_ids: tuple[int, ...] = ()
    #: campaigns in their training stage without a training task, whose training was queued
    retrained_campaign_ids: tuple[int, ...] = ()
    #: (campaign id, config key) of background analyses (headline D*, breach search) left
    #: ``queued`` or ``running`` with no task to carry them, queued again
    requeued_analyses: tuple[tuple[int, str], ...] = ()
    #: (interrupted simulated run, its re-queued copy)
    retried_runs: tuple[tuple[int, int], ...] = ()
    #: (subject kind, id) of sim-vs-real mismatch analyses (``analyses`` rows) left ``queued``
    #: or ``running`` with no task to carry them, queued again with the same runs
    requeued_mismatch: tuple[tuple[str, int], ...] = ()


RETRY_MARK = {"requeued_by": "recovery"}
RETRY_MESSAGE = (
    "re-queued by itself when a worker started: a simulated run interrupted by its worker's "
    "stop (the seeded twin repeats it); the copy is run {new}"
)

LOST_TASK_MESSAGE = (
    "queued again when a worker started: no queued task carried this run (a worker took it "
    "and stopped before starting the run)"
)


#: Campaign analyses (rows of the analyses table, by kind): kind → the task that computes it.
ANALYSIS_TASKS = {
    campaign_jobs.HEADLINE_KEY: "driftguard.allowable_drift",
    campaign_jobs.BREACH_KEY: "driftguard.breach_search",
    report_jobs.KEY: "driftguard.campaign_report",
}


def pending_work(system: JobSystem) -> tuple[set[int], set[int]]:
    """(run ids, training campaign ids) that the queue's queued or scheduled tasks carry."""
    runs, trainings, _ = _pending(system)
    return runs, trainings


def _pending(system: JobSystem) -> tuple[set[int], set[int], set[tuple[int, str]]]:
    runs, trainings, analyses, _ = _pending_all(system)
    return runs, trainings, analyses


#: The mismatch analysis tasks, by the subject kind their one argument names.
MISMATCH_TASKS = {"driftguard.mismatch_campaign": "campaign", "driftguard.mismatch_run": "run"}


def _pending_all(
    system: JobSystem,
) -> tuple[set[int], set[int], set[tuple[int, str]], set[tuple[str, int]]]:
    runs: set[int] = set()
    trainings: set[int] = set()
    analyses: set[tuple[int, str]] = set()
    mismatch: set[tuple[str, int]] = set()
    by_task = {task: key for key, task in ANALYSIS_TASKS.items()}
    for task in [*system.huey.pending(), *system.huey.scheduled()]:
        if task.name == "driftguard.execute_runs" and task.args:
            runs.update(int(i) for i in task.args[0])
        elif task.name == "driftguard.train_model" and task.args:
            trainings.add(int(task.args[0]))
        elif task.name in by_task and task.args:
            analyses.add((int(task.args[0]), by_task[task.name]))
        elif task.name in MISMATCH_TASKS and task.args:
            mismatch.add((MISMATCH_TASKS[task.name], int(task.args[0])))
    return runs, trainings, analyses, mismatch


def _requeue_lost_mismatch(system: JobSystem) -> list[tuple[str, int]]:
    """Queue again each mismatch analysis (``analyses`` row) left ``queued`` or ``running``
    that no task carries: it reads stored runs only, so running it again is safe. A
    ``running`` one is set back to ``queued`` (same runs) so that the task takes it."""
    *_, carried = _pending_all(system)
    lost: list[tuple[str, int]] = []
    with system.session_factory() as s:
        for a in analyses_store.unfinished(s, kinds=[mismatch_jobs.MISMATCH_KEY]):
            key = (a.subject_kind, a.subject_id)
            if key in carried:
                continue
            if a.status == "running":
                analyses_store.put(
                    s,
                    a.kind,
                    a.subject_kind,
                    a.subject_id,
                    status="queued",
                    queued_at=time.time(),  # queued again now: its staleness counts from here
                    started_at=None,
                )
            lost.append(key)
    for subject_kind, subject_id in lost:
        if subject_kind == "campaign":
            system.enqueue_mismatch_campaign(subject_id)
        else:
            system.enqueue_mismatch_run(subject_id)
    return lost


def _requeue_lost_analyses(system: JobSystem) -> list[tuple[int, str]]:
    """Queue again each campaign analysis left ``queued``/``running`` that no task carries
    (its worker died): it computes from stored data only, so running it again is safe."""
    _, _, carried = _pending(system)
    lost: list[tuple[int, str]] = []
    with system.session_factory() as s:
        for a in analyses_store.unfinished(s, kinds=list(ANALYSIS_TASKS)):
            if a.subject_kind == "campaign" and (a.subject_id, a.kind) not in carried:
                lost.append((a.subject_id, a.kind))
    for cid, key in lost:
        if key == campaign_jobs.HEADLINE_KEY:
            system.enqueue_allowable_drift(cid, n_runs=system.headline_mc_runs or MC_RUNS)
        elif key == report_jobs.KEY:
            system.enqueue_campaign_report(cid)  # render takes a queued or running row
        else:
            system.enqueue_breach_search(cid)
    return lost


def _all_campaigns(s) -> list:
    out, offset = [], 0
    while True:
        page = repo.list_campaigns(s, limit=500, offset=offset)
        out += page.items
        offset += len(page.items)
        if not page.items or offset >= page.total:
            return out


def _active_campaigns(s) -> list:
    return [c for c in _all_campaigns(s) if campaign_jobs.stage_index(c) is not None]


def _requeue_lost_work(system: JobSystem) -> tuple[list[int], list[int], list[int]]:
    """Queue again what no task carries: (run ids, training campaign ids, active campaigns)."""
    queued_runs, queued_trainings = pending_work(system)
    lost_runs: list = []
    retrain: list[int] = []
    with system.session_factory() as s:
        active = _active_campaigns(s)
        for c in active:
            stage = campaign_jobs.stages_of(c)[campaign_jobs.stage_index(c)]
            if stage["kind"] == "train":
                if (c.model_id is None or "gains" not in c.config) and c.id not in queued_trainings:
                    retrain.append(c.id)
                continue
            lost_runs += [
                r
                for r in campaign_jobs.latest_attempts(campaign_jobs.all_runs(s, c.id))
                if r.conditions.get("phase") == stage["phase"]
                and r.status == "queued"
                and r.id not in queued_runs
            ]
        for r in lost_runs:
            repo.append_run_log(s, r.id, LOST_TASK_MESSAGE)
    for batch in campaign_jobs.task_batches(system, lost_runs):
        system.enqueue_runs(batch)
    for cid in retrain:
        system.enqueue_training(cid)
    return [r.id for r in lost_runs], retrain, [c.id for c in active]


def recover_orphaned_runs(system: JobSystem) -> Recovery:
    """Mark every ``running`` run ``interrupted``, release the cell locks, queue again the
    work whose task was lost, advance campaigns."""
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
        retry: dict[int, list[int]] = {}
        for run in running:
            try:
                repo.interrupt_run(s, run.id, ORPHAN_MESSAGE)
            except IllegalTransitionError:  # finished meanwhile
                continue
            repo.append_run_log(s, run.id, ORPHAN_MESSAGE)
            interrupted.append(run.id)
            if not run.physical and run.conditions.get("requeued_by") != "recovery":
                retry.setdefault(run.campaign_id, []).append(run.id)
            campaigns.add(run.campaign_id)
            if run.device_cell_id:
                cells.add(run.device_cell_id)
        robots = repo.list_devices(s, kind="robot", limit=500, offset=0).items
        cells.update(f"robot-{d.id}" for d in robots)
    released = system.huey.flush_locks(*(f"cell:{c}" for c in sorted(cells)))
    retried = _retry_simulated(system, retry)
    requeued, retrained, active = _requeue_lost_work(system)
    analyses = _requeue_lost_analyses(system)
    mismatch = _requeue_lost_mismatch(system)
    for cid in sorted(campaigns | set(active)):
        campaign_jobs.advance_campaign(system, cid)
    if interrupted or released or requeued or retrained or analyses or mismatch:
        log.warning("recovered %d orphaned run(s) %s (simulated ones re-queued: %s); released "
                    "lock(s) %s; queued again %d run(s) %s, training of campaign(s) %s, "
                    "analyses %s and mismatch analyses %s whose task was lost",
                    len(interrupted), interrupted, retried, sorted(released), len(requeued),
                    requeued, retrained, analyses, mismatch)  # fmt: skip
    return Recovery(
        tuple(interrupted),
        tuple(sorted(released)),
        tuple(requeued),
        tuple(retrained),
        tuple(analyses),
        tuple(retried),
        tuple(mismatch),
    )


def _retry_simulated(system: JobSystem, by_campaign: dict[int, list[int]]) -> list[tuple[int, int]]:
    """Re-queue each campaign's interrupted simulated runs once; (old id, new id) pairs."""
    pairs: list[tuple[int, int]] = []
    for cid, run_ids in sorted(by_campaign.items()):
        try:
            new = campaign_jobs.requeue(system, cid, run_ids, marks=RETRY_MARK)
        except campaign_jobs.CampaignStateError as exc:  # cancelled meanwhile: leave it
            log.warning("campaign %d: interrupted runs not re-queued: %s", cid, exc)
            continue
        with system.session_factory() as s:
            for r in new:
                old = int(r.conditions["requeue_of"])
                repo.append_run_log(s, old, RETRY_MESSAGE.format(new=r.id))
                pairs.append((old, r.id))
    return pairs
