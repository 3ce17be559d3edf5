"""The web service: FastAPI app factory, REST API under ``/api/v1``, static assets.

- :mod:`app.web.app` — :func:`create_app` (nothing is built at import time);
- :mod:`app.web.runtime` — :class:`WebRuntime` (settings, engine, sessions, job system);
- :mod:`app.web.deps` — ``Annotated`` dependency aliases (``SessionDep``, ``SettingsDep``,
  ``JobsDep``, ``CurrentUser``);
- :mod:`app.web.problems` — RFC 9457 ``application/problem+json`` errors;
- :mod:`app.web.schemas` — Pydantic v2 request/response models;
- :mod:`app.web.routes` — one router per domain (campaigns, runs, series, bundles, models,
  devices, reports, assets); handlers call repository / job functions, never SQL;
- the pure helpers the routes share with the PDF live in :mod:`app.services`
  (``downsample``: display downsampling; ``summaries``: the campaign summaries);
- :mod:`app.web.cli` — ``serve``, ``worker`` and ``db upgrade`` Typer commands.
"""
