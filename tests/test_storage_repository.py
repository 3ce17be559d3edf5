"""Repository: CRUD, pagination, run status guard, atomic series, cascades (temp SQLite)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.storage import repository as repo
from app.storage.db import make_engine, make_session_factory, upgrade_database
from app.storage.errors import (
    IllegalTransitionError,
    NotFoundError,
    SeriesIntegrityError,
    StorageError,
)
from app.storage.models import RunRow, SeriesRow
from app.storage.records import RunSpec


@pytest.fixture
def session(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Session]:
    monkeypatch.setenv("DRIFTGUARD_DATA_DIR", str(tmp_path / "data"))
    url = f"sqlite:///{tmp_path / 'repo.sqlite3'}"
    upgrade_database(url)
    engine = make_engine(url)
    factory = make_session_factory(engine)
    with factory() as s:
        yield s
    engine.dispose()


def _campaign(session: Session, n_runs: int = 0) -> int:
    specs = [
        RunSpec(speed_deg_s=30.0, drift_ma_s=5.0, compensation=bool(i % 2)) for i in range(n_runs)
    ]
    return repo.create_campaign(session, name="c", preset="paper", runs=specs).id


def _run(session: Session) -> int:
    cid = _campaign(session)
    return repo.create_run(
        session, cid, RunSpec(speed_deg_s=45.0, drift_ma_s=0.0, compensation=False)
    ).id


def test_devices_calibrations_models_crud(session: Session) -> None:
    robot = repo.create_device(session, kind="robot", name="UR10", backend="ur", serial="2018-1")
    sensor = repo.create_device(
        session,
        kind="sensor",
        name="forearm",
        backend="fdc2214-serial",
        config={"port": "/dev/ttyACM0"},
    )
    with pytest.raises(ValueError):
        repo.create_device(session, kind="camera", name="x", backend="sim")
    assert repo.get_device(session, sensor.id).config == {"port": "/dev/ttyACM0"}
    assert [d.id for d in repo.list_devices(session, kind="robot").items] == [robot.id]
    assert repo.update_device(session, robot.id, name="UR10e").name == "UR10e"

    cal = repo.create_calibration(
        session,
        device_id=sensor.id,
        name="paper-2023-fig7",
        force_slope=0.00052,
        force_intercept=20.56,
        force_r2=0.98,
        deformation_slope=3.67e-5,
        deformation_intercept=11.13,
        deformation_r2=float("nan"),
        raw_data={"counts": [1, 2], "force_n": [3.0, 4.0]},
    )
    got = repo.get_calibration(session, cal.id)
    assert got.force_slope == 0.00052 and got.force_r2 == 0.98 and np.isnan(got.deformation_r2)
    assert repo.list_calibrations(session, device_id=sensor.id).total == 1

    artefact = b"\x00safetensors bytes\xff" * 100
    model = repo.create_velocity_model(
        session,
        name="vnet",
        artefact=artefact,
        metadata={"hidden": 32},
        cv_mse_deg2=0.4,
        cv_r2=0.99,
    )
    assert repo.load_velocity_model_artefact(session, model.id) == artefact
    assert repo.get_velocity_model(session, model.id).size_bytes == len(artefact)

    cid = repo.create_campaign(
        session, name="c", robot_device_id=robot.id, sensor_device_id=sensor.id, model_id=model.id
    ).id
    with pytest.raises(StorageError, match="used by a campaign"):
        repo.delete_device(session, robot.id)
    with pytest.raises(StorageError, match="used by a campaign"):
        repo.delete_velocity_model(session, model.id)
    repo.delete_campaign(session, cid)
    repo.delete_device(session, sensor.id)  # cascades to its calibrations
    with pytest.raises(NotFoundError):
        repo.get_calibration(session, cal.id)
    with pytest.raises(NotFoundError):
        repo.create_campaign(session, name="x", robot_device_id=999)


def test_pagination(session: Session) -> None:
    for i in range(7):
        repo.create_campaign(session, name=f"c{i}", status="done" if i % 2 else "created")
    page = repo.list_campaigns(session, limit=3, offset=0)
    assert page.total == 7 and [c.name for c in page.items] == ["c6", "c5", "c4"] and page.has_next
    last = repo.list_campaigns(session, limit=3, offset=6)
    assert [c.name for c in last.items] == ["c0"] and not last.has_next
    assert repo.list_campaigns(session, status="done").total == 3

    cid = _campaign(session, n_runs=25)
    runs = repo.list_runs(session, campaign_id=cid, limit=10, offset=10)
    assert runs.total == 25 and [r.index_in_campaign for r in runs.items] == list(range(10, 20))
    with pytest.raises(ValueError):
        repo.list_runs(session, limit=0)
    with pytest.raises(ValueError):
        repo.list_runs(session, offset=-1)


def test_runs_numbering_and_fields(session: Session) -> None:
    cid = _campaign(session, n_runs=3)
    spec = RunSpec(
        speed_deg_s=60.0,
        drift_ma_s=12.5,
        compensation=True,
        repetition=2,
        conditions={"stop_signal": "filtered", "threshold_a": 1.21, "window": 9, "seed": 7},
        physical=True,
    )
    run = repo.create_run(session, cid, spec)
    assert run.index_in_campaign == 3 and run.status == "queued" and run.physical
    assert run.conditions["threshold_a"] == 1.21 and run.queued_at > 0
    with pytest.raises(StorageError, match="duplicate"):
        repo.create_run(session, cid, RunSpec(10.0, 0.0, False, index_in_campaign=0))
    repo.append_run_log(session, run.id, "line 1")
    repo.append_run_log(session, run.id, "line 2\n")
    assert repo.get_run(session, run.id).log == "line 1\nline 2\n"
    assert repo.count_runs_by_status(session, cid)["queued"] == 4


def test_status_transition_guard(session: Session) -> None:
    rid = _run(session)
    with pytest.raises(IllegalTransitionError, match="'queued' → 'done'"):
        repo.transition_run(session, rid, "done")
    running = repo.start_run(session, rid, device_cell_id="cell-1")
    assert running.status == "running" and running.started_at is not None
    with pytest.raises(IllegalTransitionError):
        repo.start_run(session, rid)  # a second worker loses
    done = repo.finish_run(
        session,
        rid,
        stop_time_s=1.234,
        stop_reason="threshold",
        metrics={"peak_n": 47.0},
        deadline_misses=1,
    )
    assert (
        done.status == "done" and done.finished_at is not None and done.metrics == {"peak_n": 47.0}
    )
    for status in ("running", "failed", "cancelled", "interrupted", "queued"):
        with pytest.raises(IllegalTransitionError, match="final"):
            repo.transition_run(session, rid, status)
    with pytest.raises(IllegalTransitionError, match="unknown"):
        repo.transition_run(session, rid, "exploded")
    with pytest.raises(NotFoundError):
        repo.start_run(session, 9999)

    rid2 = _run(session)
    repo.start_run(session, rid2)
    failed = repo.fail_run(session, rid2, "Traceback: boom")
    assert failed.status == "failed" and failed.error == "Traceback: boom"
    rid3 = _run(session)
    assert repo.cancel_run(session, rid3).status == "cancelled"
    rid4 = _run(session)
    repo.start_run(session, rid4)
    assert repo.interrupt_run(session, rid4, "worker restarted").status == "interrupted"


def test_check_constraint_on_status(session: Session) -> None:
    rid = _run(session)
    row = session.get(RunRow, rid)
    assert row is not None
    row.status = "bogus"
    with pytest.raises(Exception, match="CHECK"):
        session.commit()
    session.rollback()


def test_save_and_load_series(session: Session) -> None:
    rid = _run(session)
    rng = np.random.default_rng(0)
    t = np.arange(2000) * 0.01
    ts = np.arange(5000) / 250.0
    t_irr = np.cumsum(rng.uniform(0.009, 0.011, 100))
    q = 0.3 + 0.5 * t + rng.normal(0, 1e-6, t.size)
    counts = (146_000_000 + rng.normal(0, 500, ts.size)).astype(np.int64)
    infos = repo.save_series(
        session,
        rid,
        {
            "q_rad": (t, q, "rad"),
            "sensor_raw": (ts, counts, "counts"),
            "jitter": (t_irr, rng.normal(size=100), "V"),
            "flags": (None, np.zeros(10, dtype=bool), ""),
        },
    )
    assert {i.channel for i in infos} == {"q_rad", "sensor_raw", "jitter", "flags"}
    listed = {i.channel: i for i in repo.list_series(session, rid)}
    assert listed["q_rad"].rate_hz == pytest.approx(100.0) and listed["jitter"].rate_hz is None
    assert listed["sensor_raw"].sha256 == infos[1].sha256 and listed["sensor_raw"].stored_bytes > 0
    loaded = repo.load_series(session, rid, "q_rad")
    assert loaded.units == "rad" and loaded.t_s is not None
    assert loaded.t_s.tobytes() == t.tobytes() and loaded.values.tobytes() == q.tobytes()
    t_back, c_back, units = repo.load_series(session, rid, "sensor_raw")
    assert units == "counts" and c_back.dtype == np.int64 and np.array_equal(c_back, counts)
    assert t_back is not None and t_back.tobytes() == ts.tobytes()
    assert repo.load_series(session, rid, "jitter").t_s.tobytes() == t_irr.tobytes()  # type: ignore[union-attr]
    assert repo.load_series(session, rid, "flags").t_s is None

    with pytest.raises(StorageError, match="replace=True"):
        repo.save_series(session, rid, {"q_rad": (t, q, "rad")})
    repo.save_series(session, rid, {"q_rad": (None, q[:5], "deg")}, replace=True)
    assert repo.load_series(session, rid, "q_rad").units == "deg"
    with pytest.raises(NotFoundError):
        repo.load_series(session, rid, "nope")
    with pytest.raises(NotFoundError):
        repo.save_series(session, 9999, {"x": (None, q, "")})


def test_tampered_series_row_is_detected(session: Session) -> None:
    rid = _run(session)
    repo.save_series(session, rid, {"x": (None, np.random.default_rng(0).normal(size=500), "")})
    row = session.scalars(select(SeriesRow)).one()
    blob = bytearray(row.data)
    blob[120] ^= 0xFF
    row.data = bytes(blob)
    session.commit()
    with pytest.raises(SeriesIntegrityError):
        repo.load_series(session, rid, "x")


def test_save_series_is_atomic(session: Session, monkeypatch: pytest.MonkeyPatch) -> None:
    rid = _run(session)
    good = np.arange(100, dtype=np.float64)
    with pytest.raises(ValueError, match="time axis"):
        repo.save_series(
            session,
            rid,
            {"a": (None, good, ""), "b": (np.arange(3.0), good, ""), "c": (None, good, "")},
        )
    with pytest.raises(ValueError, match="1-D"):
        repo.save_series(session, rid, {"a": (None, good, ""), "b": (None, np.zeros((2, 2)), "")})
    assert repo.list_series(session, rid) == []
    # A failure at flush time (duplicate channel) also leaves nothing behind.
    repo.save_series(session, rid, {"a": (None, good, "")})
    with pytest.raises(StorageError):
        repo.save_series(session, rid, {"z": (None, good, ""), "a": (None, good, "")})
    assert [i.channel for i in repo.list_series(session, rid)] == ["a"]

    # An error after the rows were INSERTed (flushed, not committed) rolls them back too.
    def explode(_row: SeriesRow) -> None:
        raise RuntimeError("disk on fire")

    with monkeypatch.context() as mp:
        mp.setattr(repo, "series_info", explode)
        with pytest.raises(RuntimeError, match="disk on fire"):
            repo.save_series(session, rid, {"y": (None, good, ""), "w": (None, good, "")})
    assert [i.channel for i in repo.list_series(session, rid)] == ["a"]
    assert session.scalar(select(func.count()).select_from(SeriesRow)) == 1


def test_cascade_delete(session: Session) -> None:
    cid = _campaign(session, n_runs=2)
    run_ids = [r.id for r in repo.list_runs(session, campaign_id=cid).items]
    for rid in run_ids:
        repo.save_series(
            session, rid, {"x": (None, np.zeros(10), ""), "y": (None, np.ones(10), "")}
        )
    assert session.scalar(select(func.count()).select_from(SeriesRow)) == 4
    repo.delete_run(session, run_ids[0])
    assert session.scalar(select(func.count()).select_from(SeriesRow)) == 2
    repo.delete_campaign(session, cid)
    assert session.scalar(select(func.count()).select_from(SeriesRow)) == 0
    assert session.scalar(select(func.count()).select_from(RunRow)) == 0


def test_a_write_refused_as_busy_is_run_again_until_the_other_writer_is_done(tmp_path):
    import sqlite3
    import threading

    from sqlalchemy.exc import OperationalError

    from app.settings import get_settings

    url = get_settings(data_dir=tmp_path / "busy").database_url
    upgrade_database(url)
    # a short busy timeout: SQLite gives up waiting after 20 ms, the repository retries
    engine = make_engine(url, busy_timeout_ms=20)
    session = make_session_factory(engine)()
    path = url.removeprefix("sqlite:///")
    other = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # another writer holds the write lock…
    release = threading.Timer(0.3, lambda: other.execute("COMMIT"))  # …for 0.3 s
    release.start()
    try:
        c = repo.create_campaign(session, name="while busy", preset="custom", config={})
        assert repo.get_campaign(session, c.id).name == "while busy"
    finally:
        release.join()
        other.close()
    # a writer that never lets go: the last attempt's error comes through, nothing written
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")
    try:
        with pytest.raises(OperationalError, match="locked"):
            repo.create_campaign(session, name="never", preset="custom", config={})
    finally:
        other.execute("ROLLBACK")
        other.close()
    assert [x.name for x in repo.list_campaigns(session).items] == ["while busy"]
    session.close()
    engine.dispose()
