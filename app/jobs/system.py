"""The job system: a huey instance with DriftGuard's tasks registered on it.

Tasks carry only ids (ints, lists of ints) — never domain objects — and are never retried
automatically (``retries=0``). Each task opens its own sessions from the session factory.

=========================  ===================================================================
task                       does
=========================  ===================================================================
``execute_runs(ids)``      :func:`app.jobs.runner.execute_runs` (a batch of one campaign)
``train_model(cid)``       :func:`app.jobs.training.train_campaign_model` (campaign stage)
``train_from(cid, ph)``    :func:`app.jobs.training.train_model_from_campaign` (stand-alone)
``cross_validate(mid)``    :func:`app.jobs.training.cross_validate_model`
``mismatch_campaign(cid)`` :func:`app.jobs.mismatch.analyse_campaign` (sim-vs-real mismatch)
``mismatch_run(rid)``      :func:`app.jobs.mismatch.analyse_run`
``allowable_drift(cid)``   :func:`app.jobs.headline.compute_and_store` (D* per mode, at done)
``campaign_report(cid)``  :func:`app.jobs.report.render` (the campaign PDF, for the page)
``sweep_chunk(sid, a)``    :func:`app.jobs.sweeps.run_chunk_task` (one chunk of a sweep)
=========================  ===================================================================

Use :meth:`JobSystem.enqueue_runs` etc. rather than the task handles.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from huey import Huey
from sqlalchemy.orm import Session, sessionmaker

from app.devices import registry
from app.jobs.device_executor import DeviceExecutor
from app.jobs.executors import Executor, ExecutorRegistry, SimulatedExecutor


def default_executors() -> dict[str, Executor]:
    """A fresh registry, one entry per robot backend of :mod:`app.devices.registry` that runs:
    ``"twin"`` robots (``"sim"``) → the batched twin, ``"cell"`` robots (``"ur"``, ``"fake-ur"``,
    any arm registered later) → the real-time cell executor
    (:class:`app.jobs.device_executor.DeviceExecutor`, one shared instance)."""
    by_kind: dict[str, Executor] = {"twin": SimulatedExecutor(), "cell": DeviceExecutor()}
    return {s.name: by_kind[s.executor] for s in registry.specs("robot") if s.executor}


@dataclass
class _Tasks:
    execute_runs: Any = None
    train_model: Any = None
    train_from: Any = None
    cross_validate: Any = None
    mismatch_campaign: Any = None
    mismatch_run: Any = None
    allowable_drift: Any = None
    breach_search: Any = None
    campaign_report: Any = None
    sweep_chunk: Any = None


@dataclass(frozen=True)
class JobSystem:
    """Everything a task or a web handler needs to queue and execute work."""

    huey: Huey
    session_factory: sessionmaker[Session]
    executors: ExecutorRegistry
    #: Largest number of simulated runs executed in one twin batch (one task).
    sim_batch_size: int = 12
    #: Delay (s) before a physical run whose cell is busy is tried again (it stays queued).
    cell_busy_delay_s: float = 2.0
    #: Monte-Carlo runs per drift rate of a done campaign's D* (0: not queued automatically).
    headline_mc_runs: int = 2000
    _tasks: _Tasks = field(default_factory=_Tasks, repr=False)

    def enqueue_runs(self, run_ids: list[int]) -> None:
        """Queue one batch of run ids (same campaign)."""
        if run_ids:
            self._tasks.execute_runs([int(i) for i in run_ids])

    def schedule_runs(self, run_ids: list[int], delay_s: float) -> None:
        """Queue a batch to start after ``delay_s`` seconds."""
        self._tasks.execute_runs.schedule(args=([int(i) for i in run_ids],), delay=delay_s)

    def enqueue_training(self, campaign_id: int) -> None:
        """Queue the training stage of a campaign."""
        self._tasks.train_model(int(campaign_id))

    def enqueue_train_from(self, campaign_id: int, name: str) -> None:
        """Queue training a new model from a campaign's done, drift-free, uncompensated runs."""
        self._tasks.train_from(int(campaign_id), str(name))

    def enqueue_cross_validation(self, model_id: int) -> None:
        """Queue the cross-validation of a stored model."""
        self._tasks.cross_validate(int(model_id))

    def enqueue_mismatch_campaign(self, campaign_id: int) -> None:
        """Queue the sim-vs-real mismatch analysis of a campaign (its entry must be queued)."""
        self._tasks.mismatch_campaign(int(campaign_id))

    def enqueue_allowable_drift(self, campaign_id: int, *, n_runs: int | None = None) -> None:
        """Queue the headline allowable drift D* of a done campaign (``n_runs`` Monte-Carlo
        runs per drift rate, default :attr:`headline_mc_runs`)."""
        n = self.headline_mc_runs if n_runs is None else int(n_runs)
        self._tasks.allowable_drift(int(campaign_id), n)

    def enqueue_breach_search(self, campaign_id: int) -> None:
        """Queue the twin breach search of a campaign's allowable-drift page."""
        self._tasks.breach_search(int(campaign_id))

    def enqueue_campaign_report(self, campaign_id: int) -> None:
        """Queue the campaign's PDF report (its analyses row must be queued)."""
        self._tasks.campaign_report(int(campaign_id))

    def enqueue_sweep_chunk(self, sweep_id: int, start: int) -> None:
        """Queue the chunk of a stored sweep that starts at run ``start``."""
        self._tasks.sweep_chunk(int(sweep_id), int(start))

    def enqueue_mismatch_run(self, run_id: int) -> None:
        """Queue the sim-vs-real mismatch analysis of one run (its entry must be queued)."""
        self._tasks.mismatch_run(int(run_id))


def make_job_system(
    huey: Huey,
    session_factory: sessionmaker[Session],
    *,
    executors: ExecutorRegistry | None = None,
    sim_batch_size: int = 12,
    headline_mc_runs: int = 2000,
) -> JobSystem:
    """Register the tasks on ``huey`` and return the :class:`JobSystem` (call once per huey)."""
    from app.jobs import breach, headline, mismatch, report, runner, sweeps, training

    system = JobSystem(
        huey=huey,
        session_factory=session_factory,
        executors=default_executors() if executors is None else executors,
        sim_batch_size=sim_batch_size,
        headline_mc_runs=headline_mc_runs,
    )
    tasks = system._tasks

    @huey.task(name="driftguard.execute_runs", retries=0)
    def execute_runs(run_ids: list[int]) -> None:
        runner.execute_runs(system, run_ids)

    @huey.task(name="driftguard.train_model", retries=0)
    def train_model(campaign_id: int) -> None:
        training.train_campaign_model(system, campaign_id)

    @huey.task(name="driftguard.train_from", retries=0)
    def train_from(campaign_id: int, name: str) -> None:
        training.train_model_from_campaign(system, campaign_id, name=name)

    @huey.task(name="driftguard.cross_validate", retries=0)
    def cross_validate(model_id: int) -> None:
        training.cross_validate_model(system, model_id)

    @huey.task(name="driftguard.mismatch_campaign", retries=0)
    def mismatch_campaign(campaign_id: int) -> None:
        mismatch.analyse_campaign(system, campaign_id)

    @huey.task(name="driftguard.mismatch_run", retries=0)
    def mismatch_run(run_id: int) -> None:
        mismatch.analyse_run(system, run_id)

    @huey.task(name="driftguard.allowable_drift", retries=0)
    def allowable_drift(campaign_id: int, n_runs: int) -> None:
        headline.compute_and_store(system, campaign_id, n_runs=n_runs)

    tasks.execute_runs = execute_runs
    tasks.allowable_drift = allowable_drift
    tasks.train_model = train_model
    tasks.train_from = train_from
    tasks.cross_validate = cross_validate
    tasks.mismatch_campaign = mismatch_campaign

    @huey.task(name="driftguard.breach_search", retries=0)
    def breach_search(campaign_id: int) -> None:
        breach.compute_and_store(system, campaign_id)

    @huey.task(name="driftguard.campaign_report", retries=0)
    def campaign_report(campaign_id: int) -> None:
        report.render(system, campaign_id)

    @huey.task(name="driftguard.sweep_chunk", retries=0)
    def sweep_chunk(sweep_id: int, start: int) -> None:
        sweeps.run_chunk_task(system, sweep_id, start)

    tasks.mismatch_run = mismatch_run
    tasks.breach_search = breach_search
    tasks.campaign_report = campaign_report
    tasks.sweep_chunk = sweep_chunk
    return system
