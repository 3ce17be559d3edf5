"""Property-based test of the importer (#12 item 5): malformed bundles → only clean
validation errors, and the store unchanged.

Each example takes a valid twin bundle and breaks it one way (truncate a file, overwrite
bytes, put a hostile token in a CSV cell, delete a file, break a run.json field, rename a
header, make a file non-UTF-8), then imports it as ``driftguard import`` does. The outcome must
be either a stored campaign (the mutation was harmless) or a :class:`BundleError` /
:class:`PlanError` with a message — never another exception — and a refused import leaves
the run count as it was. ``DRIFTGUARD_FUZZ_EXAMPLES`` sets the count (CI: 500; the benchmark
``benchmarks/fuzz_import.py`` runs 10,000).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import func, select
from typer.testing import CliRunner

from app.bundles import BundleError, read_case
from app.cli import app as cli_app
from app.jobs.campaigns import PlanError
from app.services.imports import import_bundles
from app.settings import get_settings
from app.storage.db import make_engine, make_session_factory, upgrade_database
from app.storage.models import RunRow

EXAMPLES = int(os.environ.get("DRIFTGUARD_FUZZ_EXAMPLES", "500"))
#: (mutation kind, "refused" | "accepted") → count, over every example run in this process
OUTCOMES: dict[tuple[str, str], int] = {}
FILES = ("run.json", "robot.csv", "sensor.csv", "controller.csv")
CSV_FILES = FILES[1:]
TOKENS = ("NaN", "inf", "-inf", "1e400", "", "abc", "0x10", "1,2", '"', "١٢", "9" * 400, "-0")
JSON_VALUES = (None, "", "x" * 5000, -1, 10**30, 1e308, [], {}, [[[[[]]]]], True, "NaN")


@pytest.fixture(scope="module")
def base_bundle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fuzz") / "run"
    r = CliRunner().invoke(
        cli_app,
        ["simulate", "--speed", "8", "--drift", "30", "--duration", "2.5", "--out", str(out)],
    )
    assert r.exit_code == 0, r.output
    assert {p.name for p in out.iterdir()} >= set(FILES)
    return out


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    settings_ = get_settings(data_dir=tmp_path_factory.mktemp("fuzz-store"))
    upgrade_database(settings_.database_url)
    engine = make_engine(settings_.database_url)
    yield make_session_factory(engine)
    engine.dispose()


def _mutate(folder: Path, m: tuple) -> None:
    kind, name = m[0], m[1]
    path = folder / name
    if kind == "delete":
        path.unlink()
        return
    data = path.read_bytes()
    if kind == "truncate":
        path.write_bytes(data[: int(len(data) * m[2])])
    elif kind == "bytes":
        at = int(len(data) * m[2])
        path.write_bytes(data[:at] + m[3] + data[at + len(m[3]) :])
    elif kind == "nonutf8":
        path.write_bytes(data[:40] + b"\xff\xfe\x80" + data[40:])
    elif kind == "token":
        lines = data.decode().splitlines()
        row = 1 + m[2] % max(1, len(lines) - 1)
        sep = " " if name == "robot.csv" and " " in lines[0] and "," not in lines[0] else ","
        cells = lines[row].split(sep)
        cells[m[3] % len(cells)] = m[4]
        lines[row] = sep.join(cells)
        path.write_text("\n".join(lines) + "\n")
    elif kind == "header":
        lines = data.decode().splitlines()
        lines[0] = m[2] + lines[0][len(m[2]) :] if m[3] else m[2]
        path.write_text("\n".join(lines) + "\n")
    elif kind == "json":
        doc = json.loads(data)
        keys = sorted(_paths(doc))
        key = keys[m[2] % len(keys)]
        _set(doc, key, m[3])
        path.write_text(json.dumps(doc))
    else:  # pragma: no cover
        raise AssertionError(kind)


def _paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*prefix, k)
            yield from _paths(v, (*prefix, k))


def _set(doc, key, value):
    for k in key[:-1]:
        doc = doc[k]
    doc[key[-1]] = value


MUTATIONS = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from(FILES)),
    st.tuples(st.just("truncate"), st.sampled_from(FILES), st.floats(0.0, 0.999)),
    st.tuples(
        st.just("bytes"),
        st.sampled_from(FILES),
        st.floats(0.0, 0.999),
        st.binary(min_size=1, max_size=24),
    ),
    st.tuples(st.just("nonutf8"), st.sampled_from(FILES)),
    st.tuples(
        st.just("token"),
        st.sampled_from(CSV_FILES),
        st.integers(0, 10**6),
        st.integers(0, 100),
        st.sampled_from(TOKENS),
    ),
    st.tuples(st.just("header"), st.sampled_from(CSV_FILES), st.text(max_size=30), st.booleans()),
    st.tuples(
        st.just("json"), st.just("run.json"), st.integers(0, 10**6), st.sampled_from(JSON_VALUES)
    ),
)


def _runs(sf) -> int:
    with sf() as s:
        return int(s.scalar(select(func.count()).select_from(RunRow)))


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(mutation=MUTATIONS)
def test_malformed_bundles_give_clean_errors_and_change_nothing(base_bundle, store, mutation):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "run"
        shutil.copytree(base_bundle, folder)
        _mutate(folder, mutation)
        before = _runs(store)
        try:
            bundles = read_case(folder)
            with store() as s:
                import_bundles(s, bundles, source_file="run", name="fuzz")
        except (BundleError, PlanError) as exc:
            assert str(exc).strip(), mutation
            assert _runs(store) == before, mutation  # nothing half-written
            outcome = "refused"
        else:
            assert _runs(store) == before + 1, mutation
            outcome = "accepted"
    OUTCOMES[(mutation[0], outcome)] = OUTCOMES.get((mutation[0], outcome), 0) + 1
