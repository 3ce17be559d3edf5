"""Job queue and run execution (huey), independent of HTTP.

Layout (each module small, nothing built at import):

- :mod:`app.jobs.queue` — :func:`make_huey` (SqliteHuey on its own file / RedisHuey / memory /
  immediate) and :class:`EmbeddedConsumer` (a consumer without signal handlers, for ``serve``).
- :mod:`app.jobs.system` — :func:`make_job_system`: registers the tasks on a huey instance and
  returns a :class:`~app.jobs.system.JobSystem` (huey, session factory, executors, task handles).
  Tasks carry only ids (ints); the database rows are the truth.
- :mod:`app.jobs.runner` — the run lifecycle: queued → running → done | failed | cancelled |
  interrupted, per-cell lock for physical runs, no automatic retries.
- :mod:`app.jobs.executors` — backend registry: ``"sim"`` → the twin (batched), ``"ur"`` and
  ``"fake-ur"`` → :mod:`app.jobs.device_executor` (each run in real time through the run
  executor against the campaign's stored robot and sensor devices).
- :mod:`app.jobs.campaigns` — campaign planning (paper-replication preset, custom), queueing
  as a unit, stage advancement, progress, cancel, re-queue.
- :mod:`app.jobs.training` — velocity-net training from stored runs, gain tuning, CV.
- :mod:`app.jobs.recordings` — stored series ↔ :class:`RunRecording` / recording bundles.
"""
