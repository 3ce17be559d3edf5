"""Engine pragmas, Alembic upgrade on an empty file, and models ↔ migrations agreement."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text

from app.storage.db import (
    downgrade_database,
    make_engine,
    make_session_factory,
    migrations_dir,
    upgrade_database,
)
from app.storage.models import Base

PROJECT_ROOT = Path(__file__).resolve().parents[1]
TABLES = {"devices", "calibrations", "velocity_models", "campaigns", "runs", "series", "analyses"}


@pytest.fixture
def db_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    # Make sure nothing can fall back to the user's real database.
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("DRIFTGUARD_DATABASE_URL", raising=False)
    return f"sqlite:///{tmp_path / 'sub' / 'test.sqlite3'}"


def test_upgrade_head_creates_all_tables(db_url: str, tmp_path: Path) -> None:
    upgrade_database(db_url)
    assert (tmp_path / "sub" / "test.sqlite3").is_file()
    engine = make_engine(db_url)
    try:
        names = set(inspect(engine).get_table_names())
        assert names >= TABLES | {"alembic_version"}
        with engine.connect() as conn:
            assert conn.scalar(text("SELECT version_num FROM alembic_version")) == "0006"
    finally:
        engine.dispose()
    assert not (tmp_path / "data").exists()  # the settings' default DB was never touched


def test_models_and_migrations_agree(db_url: str) -> None:
    upgrade_database(db_url)
    engine = make_engine(db_url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(
                conn, opts={"compare_type": True, "render_as_batch": True}
            )
            assert compare_metadata(ctx, Base.metadata) == []
            insp = inspect(conn)
            # autogenerate ignores CHECK constraints and ON DELETE: compare them by reflection.
            for table in Base.metadata.sorted_tables:
                model_checks = {
                    c.name for c in table.constraints if c.__class__.__name__ == "CheckConstraint"
                }
                db_checks = {c["name"] for c in insp.get_check_constraints(table.name)}
                assert model_checks == db_checks, table.name
                model_fks = {
                    (fk.parent.name, fk.column.table.name, fk.ondelete) for fk in table.foreign_keys
                }
                db_fks = {
                    (
                        fk["constrained_columns"][0],
                        fk["referred_table"],
                        fk["options"].get("ondelete"),
                    )
                    for fk in insp.get_foreign_keys(table.name)
                }
                assert model_fks == db_fks, table.name
    finally:
        engine.dispose()


def test_downgrade_base_then_upgrade_again(db_url: str) -> None:
    upgrade_database(db_url)
    downgrade_database(db_url, "base")
    engine = make_engine(db_url)
    try:
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
    finally:
        engine.dispose()
    upgrade_database(db_url)


def test_sqlite_pragmas_wal_foreign_keys_busy_timeout(db_url: str) -> None:
    engine = make_engine(db_url, busy_timeout_ms=4321)
    try:
        with make_session_factory(engine)() as session:
            assert session.scalar(text("PRAGMA journal_mode")) == "wal"
            assert session.scalar(text("PRAGMA foreign_keys")) == 1
            assert session.scalar(text("PRAGMA busy_timeout")) == 4321
    finally:
        engine.dispose()


def test_in_memory_engine_keeps_foreign_keys() -> None:
    engine = make_engine("sqlite://")
    try:
        with engine.connect() as conn:
            assert conn.scalar(text("PRAGMA foreign_keys")) == 1
    finally:
        engine.dispose()


def test_migrations_dir_is_found_from_any_cwd(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, db_url: str
) -> None:
    monkeypatch.chdir(tmp_path)
    assert migrations_dir() == PROJECT_ROOT / "migrations"
    upgrade_database(db_url)


def test_alembic_cli_uses_environment_url(tmp_path: Path) -> None:
    db = tmp_path / "cli.sqlite3"
    env = {k: v for k, v in os.environ.items() if not k.startswith("DRIFTGUARD_")}
    env["DRIFTGUARD_DATABASE_URL"] = f"sqlite:///{db}"
    env["DRIFTGUARD_DATA_DIR"] = str(tmp_path / "data")
    subprocess.run(
        [sys.executable, "-m", "alembic", "upgrade", "head"],
        cwd=PROJECT_ROOT,
        env=env,
        check=True,
        capture_output=True,
        timeout=120,
    )
    engine = make_engine(f"sqlite:///{db}")
    try:
        assert set(inspect(engine).get_table_names()) >= TABLES
    finally:
        engine.dispose()
