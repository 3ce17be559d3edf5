"""Application settings, read from ``DRIFTGUARD_*`` environment variables.

Nothing is built at import time: call :func:`get_settings` (tests pass overrides, e.g.
``get_settings(data_dir=tmp_path)``). Paths are resolved but never created here; the storage
layer creates the database's parent folder when it opens an engine.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import platformdirs
from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from sqlalchemy.engine import make_url

#: File names inside ``data_dir``; the queue never shares the application's database file.
DATABASE_FILENAME = "driftguard.sqlite3"
QUEUE_FILENAME = "queue.sqlite3"


def _default_data_dir() -> Path:
    """Per-user data folder, e.g. ``~/.local/share/driftguard`` on Linux."""
    return Path(platformdirs.user_data_dir("driftguard"))


def sqlite_url(path: Path) -> str:
    """SQLAlchemy URL for an SQLite file at ``path`` (made absolute)."""
    return f"sqlite:///{path.expanduser().resolve().as_posix()}"


class Settings(BaseSettings):
    """Validated settings. Environment variables use the prefix ``DRIFTGUARD_``.

    - ``data_dir`` (``DRIFTGUARD_DATA_DIR``): folder for the SQLite database and queue file.
    - ``database_url`` (``DRIFTGUARD_DATABASE_URL``): SQLAlchemy URL; default
      ``sqlite:///<data_dir>/driftguard.sqlite3``; e.g. ``postgresql+psycopg://user@host/db``.
    - ``queue_url`` (``DRIFTGUARD_QUEUE_URL``): ``None`` → a SqliteHuey file
      ``<data_dir>/queue.sqlite3`` (see :attr:`queue_sqlite_path`); or ``redis://host:6379/0``.
    - ``host``/``port``: where the web server binds.
    - ``headline_mc_runs`` (``DRIFTGUARD_HEADLINE_MC_RUNS``): Monte-Carlo runs of D*.
    """

    model_config = SettingsConfigDict(env_prefix="DRIFTGUARD_", extra="forbid")

    data_dir: Path = Field(default_factory=_default_data_dir)
    database_url: str = ""
    queue_url: str | None = None
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    #: Monte-Carlo twin runs per evaluated drift rate for a done campaign's headline D*
    #: (``DRIFTGUARD_HEADLINE_MC_RUNS``); 0 = not computed automatically (queue it by hand:
    #: ``POST /api/v1/campaigns/{id}/allowable-drift``). Below 300 a 1 % bound at 95 %
    #: confidence is out of reach even without an exceedance.
    headline_mc_runs: int = Field(default=2000, ge=0, le=100_000)
    #: Hosts and networks a registered device may name (``DRIFTGUARD_DEVICE_HOSTS``,
    #: comma-separated names, addresses or CIDR networks, e.g. ``192.168.10.0/24``): a robot's
    #: ``host``, a sensor's ``socket://`` port. The worker connects to what is stored.
    device_hosts: str = "127.0.0.1,::1,localhost"
    #: Host names the web service answers (``DRIFTGUARD_ALLOWED_HOSTS``, comma-separated; a
    #: ``*.example.org`` wildcard is allowed): any other ``Host`` header gets 400, so a site that
    #: rebinds its DNS name to this address cannot drive the service from a browser. Add the
    #: name users type (or the reverse proxy's) when serving beyond loopback.
    allowed_hosts: str = "127.0.0.1,localhost,[::1]"
    #: Key that signs browser session cookies (``DRIFTGUARD_SECRET_KEY``); empty → a random
    #: key kept in ``<data_dir>/secret_key`` (mode 0600), made on first use. Several web
    #: processes behind one proxy must share it.
    secret_key: str = ""
    #: Send the session cookie only over HTTPS (``DRIFTGUARD_COOKIE_SECURE=1``): set it behind
    #: a TLS reverse proxy.
    cookie_secure: bool = False
    #: Browser session lifetime, s (``DRIFTGUARD_SESSION_MAX_AGE_S``; default 12 h).
    session_max_age_s: int = Field(default=12 * 3600, ge=60, le=30 * 86400)
    #: State changes one user (or token's user) may send: ``write_burst`` at once, then
    #: ``write_rate_per_s`` (``DRIFTGUARD_WRITE_RATE_PER_S``, ``DRIFTGUARD_WRITE_BURST``); more
    #: get 429 with ``Retry-After``. Reads are not limited.
    write_rate_per_s: float = Field(default=20.0, gt=0.0, le=10_000.0)
    write_burst: float = Field(default=120.0, ge=1.0, le=100_000.0)
    #: Password of the ``admin`` created on a store without users (``DRIFTGUARD_ADMIN_PASSWORD``,
    #: for provisioning); empty → a generated one-time password, printed once by ``serve``.
    admin_password: str = ""

    @property
    def allowed_host_list(self) -> list[str]:
        """``allowed_hosts`` as a list, with the bind address when it names a host."""
        hosts = _comma_list(self.allowed_hosts)
        if self.host not in ("0.0.0.0", "::", "") and self.host not in hosts:
            hosts.append(self.host)
        return hosts

    @property
    def device_host_list(self) -> list[str]:
        """``device_hosts`` as a list."""
        return _comma_list(self.device_hosts)

    @field_validator("data_dir")
    @classmethod
    def _absolute_data_dir(cls, value: Path) -> Path:
        return value.expanduser().resolve()

    @field_validator("queue_url")
    @classmethod
    def _empty_queue_url_is_none(cls, value: str | None) -> str | None:
        return value or None

    @model_validator(mode="after")
    def _derive_urls(self) -> Settings:
        if not self.database_url:
            self.database_url = sqlite_url(self.data_dir / DATABASE_FILENAME)
        queue_file = self.queue_sqlite_path
        db = make_url(self.database_url)
        if (
            queue_file is not None
            and db.get_backend_name() == "sqlite"
            and db.database
            and Path(db.database).expanduser().resolve() == queue_file
        ):
            raise ValueError("the queue file must not be the application's database file")
        return self

    @property
    def queue_sqlite_path(self) -> Path | None:
        """SqliteHuey file when no ``queue_url`` is set (or it is an ``sqlite:///`` URL)."""
        if self.queue_url is None:
            return self.data_dir / QUEUE_FILENAME
        url = make_url(self.queue_url) if "://" in self.queue_url else None
        if url is not None and url.get_backend_name() == "sqlite" and url.database:
            return Path(url.database).expanduser().resolve()
        return None


SECRET_KEY_FILENAME = "secret_key"


def session_secret(settings: Settings) -> str:
    """``settings.secret_key``, or the key in ``<data_dir>/secret_key`` (made on first use,
    readable by its owner only)."""
    if settings.secret_key:
        return settings.secret_key
    import os
    import secrets

    path = settings.data_dir / SECRET_KEY_FILENAME
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            pass  # another process made it first
        else:
            with os.fdopen(fd, "w") as f:
                f.write(secrets.token_urlsafe(48))
    key = path.read_text().strip()
    if len(key) < 32:
        raise ValueError(f"{path}: the session key is shorter than 32 characters")
    return key


def _comma_list(value: str) -> list[str]:
    return [item.strip() for item in value.split(",") if item.strip()]


def get_settings(**overrides: Any) -> Settings:
    """Build a fresh :class:`Settings`; keyword ``overrides`` win over the environment."""
    return Settings(**overrides)
