"""Shared fixtures: a migrated SQLite session factory, and throw-away PostgreSQL and Redis
servers (127.0.0.1, free ports, temp dirs).

PostgreSQL: Debian's binaries (``/usr/lib/postgresql/<v>/bin``), a fresh cluster made by
``initdb`` (as the ``postgres`` user when the tests run as root: PostgreSQL refuses to run as
root), ``trust`` authentication on loopback only, fsync off. Redis: ``redis-server`` without
persistence. Missing binaries skip the tests that need them; ``.ci/run`` installs both.
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

from app.settings import get_settings

# The headline D* Monte Carlo (seconds per campaign) is off by default in tests; the tests of it
# turn it on with ``headline_mc_runs`` (tests/test_headline_drift.py).
os.environ.setdefault("DRIFTGUARD_HEADLINE_MC_RUNS", "0")
# Starlette's TestClient sends "Host: testserver"; the browser tests use 127.0.0.1
os.environ.setdefault("DRIFTGUARD_ALLOWED_HOSTS", "127.0.0.1,localhost,[::1],testserver")
from app.storage.db import make_engine, make_session_factory, upgrade_database


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pg_bin(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found[-1] if found else shutil.which(name)


def _wait(check, timeout_s: float, what: str, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{what} exited with {proc.returncode}")
        try:
            check()
            return
        except Exception as exc:  # not up yet
            last = exc
            time.sleep(0.1)
    raise TimeoutError(f"{what} did not come up in {timeout_s} s: {last}")


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


@contextlib.contextmanager
def postgres_server() -> Iterator[str]:
    """A running PostgreSQL cluster; yields a SQLAlchemy URL of an empty database."""
    initdb, postgres = _pg_bin("initdb"), _pg_bin("postgres")
    if initdb is None or postgres is None:
        pytest.skip("PostgreSQL server binaries are not installed (.ci/run installs them)")
    psycopg = pytest.importorskip("psycopg")
    root = os.geteuid() == 0
    as_pg = ["runuser", "-u", "postgres", "--"] if root else []
    tmp = Path(tempfile.mkdtemp(prefix="driftguard-pg-"))
    data, sock = tmp / "data", tmp / "sock"
    data.mkdir()
    sock.mkdir()
    if root:
        tmp.chmod(0o755)
        shutil.chown(data, "postgres")
        shutil.chown(sock, "postgres")
    user = "driftguard"
    subprocess.run(
        [*as_pg, initdb, "-D", str(data), "-U", user, "--auth=trust", "-E", "UTF8", "--no-sync"],
        check=True,
        capture_output=True,
    )
    port = free_port()
    proc = subprocess.Popen(
        [*as_pg, postgres, "-D", str(data), "-p", str(port), "-k", str(sock),
         "-c", "listen_addresses=127.0.0.1", "-c", "fsync=off", "-c", "full_page_writes=off"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        dsn = f"host=127.0.0.1 port={port} user={user} dbname=postgres"
        _wait(lambda: psycopg.connect(dsn, connect_timeout=2).close(), 30, "postgres", proc)
        with psycopg.connect(dsn, autocommit=True) as conn:
            conn.execute("CREATE DATABASE driftguard")
        yield f"postgresql+psycopg://{user}@127.0.0.1:{port}/driftguard"
    finally:
        _stop(proc)
        shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def redis_server() -> Iterator[str]:
    """A running redis-server without persistence; yields its ``redis://`` URL."""
    binary = shutil.which("redis-server")
    if binary is None:
        pytest.skip("redis-server is not installed (.ci/run installs it)")
    redis = pytest.importorskip("redis")
    tmp = Path(tempfile.mkdtemp(prefix="driftguard-redis-"))
    port = free_port()
    proc = subprocess.Popen(
        [binary, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
         "--dir", str(tmp)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    url = f"redis://127.0.0.1:{port}/0"
    try:
        _wait(lambda: redis.Redis.from_url(url).ping(), 15, "redis-server", proc)
        yield url
    finally:
        _stop(proc)
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture(scope="session")
def pg_server_url() -> Iterator[str]:
    """URL of an empty database on a throw-away PostgreSQL server (skips without one)."""
    with postgres_server() as url:
        yield url


@pytest.fixture(scope="session")
def redis_server_url() -> Iterator[str]:
    """URL of a throw-away redis-server (skips without one)."""
    with redis_server() as url:
        yield url


@pytest.fixture
def factory(tmp_path: Path) -> Iterator[sessionmaker[Session]]:
    """A session factory on a fresh, migrated SQLite database in ``tmp_path``."""
    settings = get_settings(data_dir=tmp_path)
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    yield make_session_factory(engine)
    engine.dispose()


@pytest.fixture
def web_client(tmp_path: Path):
    """A TestClient of the web app on a fresh, migrated store in ``tmp_path`` (queue run at
    once), nobody signed in (``tests.auth_helpers.sign_in``)."""
    from fastapi.testclient import TestClient

    from app.web.app import create_app

    settings = get_settings(data_dir=tmp_path / "data")
    upgrade_database(settings.database_url)
    with TestClient(create_app(settings, immediate_queue=True)) as c:
        yield c
