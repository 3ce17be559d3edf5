"""The API clients of ``benchmarks/load_api.py`` (locust, ``FastHttpUser``: one keep-alive
connection per user, no think time). ``load_api.py`` runs it headless; what to read comes
from the environment: ``DG_LOAD_TOKEN`` (bearer token), ``DG_LOAD_CAMPAIGN`` and
``DG_LOAD_RUN`` (ids of a finished campaign and one of its runs), ``DG_LOAD_WARMUP`` (s: the
statistics are reset that long after every user was spawned, so the connections' opening and
the first burst are not counted).

Each user loops over the campaign list, a campaign's progress, a run, the run's series list
and a 500-point downsampled series; a response ≥ 500 or a transport error is a failure.
"""

from __future__ import annotations

import os

import gevent
from locust import events, task
from locust.contrib.fasthttp import FastHttpUser

_ENV = {}


@events.init.add_listener
def _keep_environment(environment, **_kw) -> None:
    _ENV["env"] = environment


@events.spawning_complete.add_listener
def _reset_after_warmup(user_count, **_kw) -> None:
    warmup_s = float(os.environ.get("DG_LOAD_WARMUP", "0"))

    def reset() -> None:
        gevent.sleep(warmup_s)
        _ENV["env"].runner.stats.reset_all()

    gevent.spawn(reset)


class ApiClient(FastHttpUser):
    def on_start(self) -> None:
        self.auth = {"Authorization": f"Bearer {os.environ['DG_LOAD_TOKEN']}"}
        cid, rid = os.environ["DG_LOAD_CAMPAIGN"], os.environ["DG_LOAD_RUN"]
        self.urls = [
            ("campaigns", "/api/v1/campaigns"),
            ("progress", f"/api/v1/campaigns/{cid}/progress"),
            ("run", f"/api/v1/runs/{rid}"),
            ("series list", f"/api/v1/runs/{rid}/series"),
            ("series", f"/api/v1/runs/{rid}/series/controller.current_meas_a?max_points=500"),
        ]

    @task
    def loop(self) -> None:
        for name, url in self.urls:
            with self.client.get(url, headers=self.auth, name=name, catch_response=True) as r:
                if r.status_code >= 500 or r.status_code == 0:
                    r.failure(f"status {r.status_code}")
                elif r.status_code != 200:
                    r.failure(f"unexpected status {r.status_code}")
                else:
                    r.success()
