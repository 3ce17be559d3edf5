"""The multi-machine backends for real: PostgreSQL (through SQLAlchemy + Alembic) and RedisHuey,
as docker-compose deploys them — schema, repository, concurrency and a campaign consumed by a
real worker from Redis into PostgreSQL."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from huey import RedisHuey
from sqlalchemy import inspect, text

from app.jobs import campaigns as cj
from app.jobs.campaigns import CampaignRequest
from app.jobs.queue import make_consumer, make_huey
from app.jobs.recovery import recover_orphaned_runs
from app.jobs.system import make_job_system
from app.settings import Settings
from app.storage import repository as repo
from app.storage.db import make_engine, make_session_factory, upgrade_database
from app.storage.errors import IllegalTransitionError
from app.storage.models import Base
from app.storage.records import RunSpec

pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def pg_url(pg_server_url: str) -> str:
    upgrade_database(pg_server_url)
    return pg_server_url


@pytest.fixture(scope="module")
def redis_url(redis_server_url: str) -> str:
    return redis_server_url


@pytest.fixture
def factory(pg_url: str):
    engine = make_engine(pg_url)
    yield make_session_factory(engine)
    engine.dispose()


def test_postgres_schema_is_the_models(pg_url: str) -> None:
    engine = make_engine(pg_url)
    try:
        with engine.connect() as conn:
            assert conn.scalar(text("SELECT version_num FROM alembic_version")) == "0006"
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(ctx, Base.metadata) == []
            insp = inspect(conn)
            for table in Base.metadata.sorted_tables:
                checks = {
                    c.name for c in table.constraints if c.__class__.__name__ == "CheckConstraint"
                }
                assert checks == {c["name"] for c in insp.get_check_constraints(table.name)}
    finally:
        engine.dispose()


def test_postgres_repository_round_trip_and_constraints(factory) -> None:
    with factory() as s:
        dev = repo.create_device(s, kind="robot", name="pg-ur", backend="sim", config={"a": [1]})
        camp = repo.create_campaign(s, name="pg", body_region="forearm", robot_device_id=dev.id)
        (run,) = repo.create_runs(s, camp.id, [RunSpec(4.0, 30.0, False)])
        rng = np.random.default_rng(0)
        current = rng.normal(1.2, 0.03, 5000)
        counts = (4e7 + rng.normal(0, 500, 1250)).astype(np.int64)
        t_robot = np.arange(current.size) * 0.01
        t_sensor = np.arange(counts.size) * 0.004
        repo.save_series(
            s,
            run.id,
            {
                "robot.actual_current_0": (t_robot, current, "A"),
                "sensor.raw": (t_sensor, counts, "counts"),
            },
        )
    with factory() as s:
        back = repo.load_series(s, run.id, "robot.actual_current_0")
        np.testing.assert_array_equal(back.values, current)  # bit-exact through bytea
        np.testing.assert_allclose(back.t_s, t_robot, rtol=0, atol=1e-9)
        raw = repo.load_series(s, run.id, "sensor.raw")
        assert raw.values.dtype == np.int64
        np.testing.assert_array_equal(raw.values, counts)
        assert repo.get_device(s, dev.id).config == {"a": [1]}  # JSON column
        with pytest.raises(IllegalTransitionError):
            repo.finish_run(s, run.id, stop_time_s=1.0, stop_reason="x")  # queued → done


def test_postgres_compare_and_set_lets_one_of_two_workers_start_a_run(factory) -> None:
    with factory() as s:
        camp = repo.create_campaign(s, name="race", body_region="forearm")
        (run,) = repo.create_runs(s, camp.id, [RunSpec(4.0, 0.0, False)])
    barrier = threading.Barrier(2)
    outcomes: list[str] = []

    def worker() -> None:
        with factory() as s:
            barrier.wait()
            try:
                repo.start_run(s, run.id)
                outcomes.append("started")
            except IllegalTransitionError:
                outcomes.append("refused")

    threads = [threading.Thread(target=worker) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(outcomes) == ["refused", "started"]


def test_campaign_through_redis_queue_and_a_real_consumer_into_postgres(
    pg_url: str, redis_url: str, tmp_path
) -> None:
    settings = Settings(data_dir=tmp_path, database_url=pg_url, queue_url=redis_url)
    huey = make_huey(settings)
    assert isinstance(huey, RedisHuey)
    huey.flush()
    engine = make_engine(pg_url)
    factory = make_session_factory(engine)
    system = make_job_system(huey, factory)
    req = CampaignRequest(
        name="redis+pg",
        preset="custom",
        speeds_deg_s=(6.0, 8.0),
        drifts_ma_s=(0.0, 60.0),
        repetitions=1,
        hold_s=1.0,
    )
    with factory() as s:
        cid = cj.create_campaign(s, req).id
    cj.queue_campaign(system, cid)
    assert len(huey) > 0  # the messages wait in Redis until a worker takes them
    consumer = make_consumer(huey, workers=2, worker_type="thread", embedded=True)
    consumer.start()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            with factory() as s:
                if repo.get_campaign(s, cid).status in ("done", "failed"):
                    break
            time.sleep(0.2)
    finally:
        consumer.stop(graceful=True)
    with factory() as s:
        assert repo.get_campaign(s, cid).status == "done"
        runs = repo.list_runs(s, campaign_id=cid).items
        assert [r.status for r in runs] == ["done"] * 4
        assert all(r.verdict is not None for r in runs)
        assert repo.list_series(s, runs[0].id)
    # a cell lock held in Redis by a worker that died is released by the recovery
    with factory() as s:
        robot = repo.create_device(s, kind="robot", name="cell", backend="sim", config={})
    lock = huey.lock_task(f"cell:robot-{robot.id}")
    lock.acquire()
    assert lock.is_locked()
    assert recover_orphaned_runs(system).released_locks == (f"cell:robot-{robot.id}",)
    assert not lock.is_locked()
    engine.dispose()
