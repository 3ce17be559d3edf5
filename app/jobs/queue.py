"""Building the huey instance and an embeddable consumer. Nothing is built at import time.

Backends, from :class:`app.settings.Settings`:

- ``queue_url`` unset → :class:`huey.SqliteHuey` on ``settings.queue_sqlite_path`` (its own
  file, never the application's database; the settings refuse that combination);
- ``queue_url="sqlite:///path"`` → SqliteHuey on that file;
- ``queue_url="redis://host:6379/0"`` → :class:`huey.RedisHuey` (needs the ``redis`` package),
  so that many worker machines share one queue;
- ``queue_url="memory://"`` → :class:`huey.MemoryHuey` (one process only; tests);
- ``immediate=True`` → tasks run synchronously inside ``enqueue`` (tests), any backend.

Messages are JSON (:class:`JsonSerializer`), never pickles: huey's default unpickles whatever
it reads from the queue, so anything that can write to Redis (or the queue file) could make a
worker run code. A DriftGuard task takes only ids, counts and names; anything else is refused
when it is queued.
"""

from __future__ import annotations

import datetime as dt
import json
from typing import Any

from huey import Huey, MemoryHuey, SqliteHuey
from huey.consumer import Consumer
from huey.registry import Message
from huey.serializer import Serializer

from app.settings import Settings

#: huey instance name (prefix of its storage keys and lock names).
QUEUE_NAME = "driftguard"


class JsonSerializer(Serializer):
    """huey's messages (and revocation records) as JSON: numbers, strings, booleans, None,
    lists, string-keyed dicts, tuples and datetimes; anything else raises TypeError when the
    task is queued, and a message that is not such JSON raises ValueError when it is read."""

    def _serialize(self, data: Any) -> bytes:
        return json.dumps(_encode(data), separators=(",", ":"), allow_nan=False).encode()

    def _deserialize(self, data: bytes) -> Any:
        try:
            return _decode(json.loads(data))
        except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(f"queue message is not a DriftGuard JSON message: {exc}") from None


def _encode(v: Any) -> Any:
    if isinstance(v, Message):
        return {"__message__": {f: _encode(getattr(v, f)) for f in Message._fields}}
    if isinstance(v, bool | int | float | str) or v is None:
        return v
    if isinstance(v, dt.datetime):
        return {"__datetime__": v.isoformat()}
    if isinstance(v, tuple):
        return {"__tuple__": [_encode(x) for x in v]}
    if isinstance(v, list):
        return [_encode(x) for x in v]
    if isinstance(v, dict) and all(isinstance(k, str) for k in v):
        if any(k.startswith("__") and k.endswith("__") for k in v):
            raise TypeError(f"queue message: reserved key in {sorted(v)}")
        return {k: _encode(x) for k, x in v.items()}
    raise TypeError(f"queue message: {type(v).__name__} is not JSON (a task takes ids and names)")


def _decode(v: Any) -> Any:
    if isinstance(v, list):
        return [_decode(x) for x in v]
    if not isinstance(v, dict):
        return v
    if "__message__" in v:
        fields = v["__message__"]
        return Message(**{f: _decode(fields[f]) for f in Message._fields})
    if "__datetime__" in v:
        return dt.datetime.fromisoformat(v["__datetime__"])
    if "__tuple__" in v:
        return tuple(_decode(x) for x in v["__tuple__"])
    return {k: _decode(x) for k, x in v.items()}


def make_huey(settings: Settings, *, immediate: bool = False) -> Huey:
    """The task queue described by ``settings`` (see the module docstring)."""
    url = settings.queue_url
    common: dict[str, Any] = {
        "name": QUEUE_NAME,
        "immediate": immediate,
        "results": False,
        "serializer": JsonSerializer(),
    }
    if url is not None and url.startswith(("redis://", "rediss://", "unix://")):
        from huey import RedisHuey

        return RedisHuey(url=url, **common)
    if url is not None and url.startswith("memory://"):
        return MemoryHuey(**common)
    path = settings.queue_sqlite_path
    if path is None:
        raise ValueError(
            f"unsupported DRIFTGUARD_QUEUE_URL {url!r}: use redis://…, sqlite:///… or memory://"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    return SqliteHuey(filename=str(path), **common)


class EmbeddedConsumer(Consumer):
    """A huey consumer that can run inside another program (``driftguard serve``): it installs
    no signal handlers (the web server owns them). Start with :meth:`start`, stop with
    ``stop(graceful=True)``; thread workers by default."""

    def _set_signal_handlers(self) -> None:  # the host process handles signals
        return None


def make_consumer(
    huey: Huey, *, workers: int = 2, worker_type: str = "thread", embedded: bool = False
) -> Consumer:
    """A consumer for ``huey`` with ``workers`` workers (``"thread"`` or ``"process"``)."""
    cls = EmbeddedConsumer if embedded else Consumer
    return cls(
        huey,
        workers=workers,
        worker_type=worker_type,
        periodic=False,
        initial_delay=0.05,
        max_delay=1.0,
        backoff=1.15,
        check_worker_health=not embedded,
    )
