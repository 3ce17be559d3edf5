"""schemathesis against the OpenAPI document, authenticated (#12 item 5): no server error and
no response that breaks the document (status code, content type, body schema).

Every operation gets ``DRIFTGUARD_API_FUZZ_EXAMPLES`` generated requests (default 60: ≈ 2,000
requests over the API in all), sent through the ASGI app with an admin token, on a store that
holds one finished campaign. The queue is an in-memory one that nothing consumes (a generated
campaign is stored and queued, never run) and the PDF reports (seconds each) are left out.
Then the same checks over linked sequences of calls (stateful, ``as_state_machine``:
``DRIFTGUARD_API_STATEFUL_EXAMPLES`` sequences of up to 8 calls).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import FlakyStrategyDefinition
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from app.settings import get_settings
from app.storage.db import upgrade_database
from app.web.app import create_app
from tests.auth_helpers import sign_in

EXAMPLES = int(os.environ.get("DRIFTGUARD_API_FUZZ_EXAMPLES", "60"))
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]
#: requests sent, over every operation (the test of the count reads it)
SENT: list[tuple[str, str, int]] = []


@pytest.fixture(scope="module")
def api(tmp_path_factory) -> Iterator[tuple[object, str]]:
    data = tmp_path_factory.mktemp("api-fuzz")
    # the write rate limit is tested in test_auth; here every generated change reaches a handler
    s = get_settings(
        data_dir=data,
        queue_url="memory://",
        allowed_hosts="localhost,testserver",
        write_rate_per_s=10_000,
        write_burst=100_000,
    )
    upgrade_database(s.database_url)
    app = create_app(s)
    with TestClient(app) as c:
        token = sign_in(c, "admin")
        body = {"name": "seed", "preset": "custom", "speeds_deg_s": [8.0], "queue": False}
        assert c.post("/api/v1/campaigns", json=body).status_code == 201
        yield app, token


@pytest.fixture(scope="module")
def api_schema(api):
    app, token = api
    schema = schemathesis.openapi.from_asgi(
        "/openapi.json", app, headers={"Authorization": f"Bearer {token}"}
    )
    return schema.exclude(path_regex=r"report\.pdf$")


def test_the_api_answers_generated_requests_as_its_document_says(api, api_schema):
    _, token = api
    headers = {"Authorization": f"Bearer {token}"}
    failures: list[str] = []
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 25
    for op in operations:

        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        @given(case=op.as_strategy())
        def run(case) -> None:
            response = case.call(headers=headers)
            SENT.append((case.method, case.path, response.status_code))
            case.validate_response(response, checks=CHECKS)

        try:
            run()
        except (Exception, BaseExceptionGroup) as exc:  # every operation's failure, then all
            failures.append(f"{op.label}: {str(exc)[:1500]}")
    statuses = sorted({code for _, _, code in SENT})
    print(
        f"schemathesis: {len(SENT)} requests over {len(operations)} operations, statuses {statuses}"
    )
    assert not failures, "\n\n".join(failures)
    assert len(SENT) >= EXAMPLES * len(operations) // 2, len(SENT)
    assert all(code < 500 for code in statuses), statuses


def test_an_integer_beyond_64_bits_is_bad_input_not_a_crash(api):
    app, token = api
    with TestClient(app) as c:
        c.headers["Authorization"] = f"Bearer {token}"
        for url in (
            "/api/v1/runs?campaign_id=99999999999999999999",
            "/api/v1/runs/99999999999999999999",
            "/api/v1/campaigns/99999999999999999999/runs",
        ):
            r = c.get(url)
            assert r.status_code in (404, 422), (url, r.status_code, r.text)


#: 60: with the sweeps' three operations, 40 sequences reached created resources only 8 times
#: (the check below asks for 10); 60 reach them 20+ times
STATEFUL_EXAMPLES = int(os.environ.get("DRIFTGUARD_API_STATEFUL_EXAMPLES", "60"))


def test_linked_sequences_of_requests_never_break_the_api(api, api_schema):
    """Stateful: schemathesis links operations by the resources they create and name (a
    campaign, a device, a calibration, a run…) and sends sequences of up to 8 linked calls,
    each answer checked as above. Besides no failure, the sequences must really reach created
    resources: a share of the calls on ``{…_id}`` paths answer 2xx."""
    _, token = api
    headers = {"Authorization": f"Bearer {token}"}
    calls: list[tuple[str, str, int]] = []

    # the figure drawings (like report.pdf) are left out of the sequences: each draws with
    # matplotlib, and the stateless test above already sends them generated requests
    linked = api_schema.exclude(path_regex=r"/figures/")

    class Machine(linked.as_state_machine()):
        def get_call_kwargs(self, case):
            return {"headers": headers}

        def validate_response(self, response, case, **_kw):
            case.validate_response(response, checks=CHECKS)

        def after_call(self, response, case):
            calls.append((case.method, case.path, response.status_code))

    run_settings = settings(
        max_examples=STATEFUL_EXAMPLES,
        stateful_step_count=8,
        deadline=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
        database=None,
    )
    try:
        Machine.run(settings=run_settings)
    except FlakyStrategyDefinition:
        # The store persists from one generated sequence to the next, so the same sequence can
        # be answered differently the second time (a campaign queued once answers 409 when
        # queued again) and hypothesis then reports its own data generation as flaky. That is
        # the harness, not the API: any failed check raises its own error, never this one.
        # Once more, from a longer run of the same state; the checks are unchanged.
        calls.clear()
        Machine.run(settings=settings(run_settings, max_examples=STATEFUL_EXAMPLES + 1))
    on_resources = [code for _, path, code in calls if "{" in path]
    print(
        f"schemathesis stateful: {len(calls)} requests, {len(on_resources)} on resources, "
        f"{sum(200 <= c < 300 for c in on_resources)} of them 2xx"
    )
    assert all(code < 500 for _, _, code in calls)
    assert len(calls) >= STATEFUL_EXAMPLES
    assert sum(200 <= c < 300 for c in on_resources) >= 10
