"""What the application layer needs from a job system: the :class:`Enqueuer` protocol.

The services (:mod:`app.services`) decide *what* is stored and queued for a use case; they hand
the queueing to an ``Enqueuer`` and never see huey, Redis or a worker. The job system
(:class:`app.jobs.system.JobSystem`) satisfies it; a test double that records the calls does
too (``tests/test_services.py``).

Order of a use case: validate, then write everything the use case stores in ONE transaction
(:func:`app.storage.repository.transaction`), then enqueue by id. A task never runs before the
row it reads is committed; a lost enqueue (the queue down after the commit) leaves a ``queued``
row that worker-start recovery queues again (:mod:`app.jobs.recovery`).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from sqlalchemy.orm import Session, sessionmaker


@runtime_checkable
class Enqueuer(Protocol):
    """Queues work by id after the use case's transaction committed."""

    #: Opens the sessions a use case reads and writes with (one per unit of work).
    session_factory: sessionmaker[Session]

    def enqueue_runs(self, run_ids: list[int]) -> None:
        """Queue one batch of run ids (same campaign)."""

    def enqueue_training(self, campaign_id: int) -> None:
        """Queue the training stage of a campaign."""

    def enqueue_train_from(self, campaign_id: int, name: str) -> None:
        """Queue training a new model from a campaign's runs."""

    def enqueue_mismatch_campaign(self, campaign_id: int) -> None:
        """Queue a campaign's sim-vs-real mismatch analysis (its row is queued)."""

    def enqueue_mismatch_run(self, run_id: int) -> None:
        """Queue one run's mismatch analysis (its row is queued)."""

    def enqueue_allowable_drift(self, campaign_id: int, *, n_runs: int | None = None) -> None:
        """Queue a done campaign's headline allowable drift D*."""

    def enqueue_breach_search(self, campaign_id: int) -> None:
        """Queue a campaign's twin breach search."""

    def enqueue_campaign_report(self, campaign_id: int) -> None:
        """Queue a campaign's PDF report (its row is queued)."""


__all__ = ["Enqueuer"]
