"""Queue messages are JSON: a planted pickle is never unpickled (#12 item 7)."""

from __future__ import annotations

import datetime as dt
import pickle

import pytest
from huey.registry import Message

from app.jobs.queue import JsonSerializer, make_huey
from app.settings import get_settings


def test_messages_round_trip_as_json(tmp_path):
    s = JsonSerializer()
    eta = dt.datetime(2026, 12, 20, 1, 2, 3, 456)
    msg = Message(
        "id-1", "driftguard.execute_runs", eta, 0, 0, None, ([1, 2, 3],), {"n": 4},
        None, None, None, None, None, None, None,
    )  # fmt: skip
    raw = s.serialize(msg)
    assert raw.startswith(b"{") and b"execute_runs" in raw
    back = s.deserialize(raw)
    assert back == msg and isinstance(back.args, tuple) and back.eta == eta
    huey = make_huey(get_settings(data_dir=tmp_path))

    @huey.task(name="probe")
    def probe(ids: list[int], name: str) -> None:
        return None

    probe([7, 8], "x")
    [task] = huey.pending()
    assert task.args == ([7, 8], "x")
    with pytest.raises(TypeError, match="not JSON"):
        probe({1, 2}, "a set")  # refused when queued, nothing stored
    assert huey.pending_count() == 1


class _Payload:
    def __reduce__(self):
        return (open, ("/tmp/driftguard-pwned-by-pickle", "w"))


def test_a_planted_pickle_is_refused_without_running(tmp_path):
    import os

    target = "/tmp/driftguard-pwned-by-pickle"
    if os.path.exists(target):
        os.remove(target)
    planted = pickle.dumps(_Payload())
    with pytest.raises(ValueError, match="not a DriftGuard JSON message"):
        JsonSerializer().deserialize(planted)
    assert not os.path.exists(target)
    with pytest.raises(ValueError):
        JsonSerializer().deserialize(b'{"__message__": {"id": 1}}')  # fields missing
