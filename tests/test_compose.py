"""docker-compose.yml and Dockerfile, checked by reading (Docker does not run here)."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SECRETS = {"DRIFTGUARD_PG_PASSWORD": "pg-secret-1", "DRIFTGUARD_REDIS_PASSWORD": "redis-secret-2"}
_VAR = re.compile(r"\$\{(\w+)(?::([?-])([^}]*))?\}")


def _interpolate(text: str, env: dict[str, str]) -> str:
    """Compose's ${VAR}, ${VAR:-default} and ${VAR:?error} (error: KeyError naming VAR)."""

    def one(m: re.Match) -> str:
        name, op, arg = m.group(1), m.group(2), m.group(3)
        if env.get(name):
            return env[name]
        if op == "?":
            raise KeyError(f"{name}: {arg}")
        return arg if op == "-" else ""

    return _VAR.sub(one, text)


def _compose(env: dict[str, str] | None = None) -> dict:
    text = (ROOT / "docker-compose.yml").read_text()
    return yaml.safe_load(_interpolate(text, SECRETS if env is None else env))


def test_secrets_come_from_the_environment_and_only_the_web_port_is_published() -> None:
    import pytest

    text = (ROOT / "docker-compose.yml").read_text()
    for name in SECRETS:
        with pytest.raises(KeyError, match=name):
            _compose({k: v for k, v in SECRETS.items() if k != name})
    assert "driftguard:driftguard@" not in text and "POSTGRES_PASSWORD: driftguard" not in text
    services = _compose()["services"]
    published = {n: s["ports"] for n, s in services.items() if s.get("ports")}
    assert published == {"web": ["127.0.0.1:8000:8000"]}
    assert services["redis"]["command"] == ["redis-server", "--requirepass", "redis-secret-2"]


def test_services_and_commands() -> None:
    services = _compose()["services"]
    assert {"web", "worker", "redis", "postgres", "fake-ur"} <= set(services)
    assert services["web"]["command"][:2] == ["driftguard", "serve"]
    assert "0.0.0.0" in services["web"]["command"]
    assert services["worker"]["command"][:2] == ["driftguard", "worker"]
    assert services["worker"]["deploy"]["replicas"] == 2
    assert services["fake-ur"]["command"] == ["driftguard", "fake-ur", "--host", "0.0.0.0"]
    assert services["redis"]["image"].startswith("redis")
    assert services["postgres"]["image"].startswith("postgres")
    for name, svc in services.items():
        assert "healthcheck" in svc, f"{name} has no healthcheck"


def test_environment_shared_by_web_and_workers() -> None:
    services = _compose()["services"]
    pg = services["postgres"]["environment"]
    for name in ("web", "worker"):
        env = services[name]["environment"]
        url = env["DRIFTGUARD_DATABASE_URL"]
        assert url.startswith("postgresql+psycopg://")
        assert f"{pg['POSTGRES_USER']}:{pg['POSTGRES_PASSWORD']}@postgres:5432/" in url
        assert url.endswith("/" + pg["POSTGRES_DB"])
        assert env["DRIFTGUARD_QUEUE_URL"] == "redis://:redis-secret-2@redis:6379/0"
    assert services["web"]["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert services["web"]["depends_on"]["redis"]["condition"] == "service_healthy"
    assert "127.0.0.1:8000:8000" in services["web"]["ports"]


def test_environment_is_valid_settings() -> None:
    from app.settings import get_settings

    env = _compose()["services"]["web"]["environment"]
    settings = get_settings(
        database_url=env["DRIFTGUARD_DATABASE_URL"], queue_url=env["DRIFTGUARD_QUEUE_URL"]
    )
    assert settings.queue_sqlite_path is None  # Redis, not a SQLite queue file


def test_dockerfile() -> None:
    text = (ROOT / "Dockerfile").read_text()
    assert text.startswith("# ") and "FROM python:3.11-slim" in text
    torch = text.index("torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu")
    assert torch < text.index("pip install -e .")
    assert "COPY migrations migrations" in text and "COPY static static" in text
