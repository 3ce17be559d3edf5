# DriftGuard multi-machine layout: web + 2 queue workers sharing PostgreSQL and Redis, and the
# fake UR controller (devices issue). Docker does not run on the development machines: this
# file is checked by tests/test_compose.py.
#
# Secrets come from the environment (or an .env file beside this one) and compose refuses to
# start without them: DRIFTGUARD_PG_PASSWORD, DRIFTGUARD_REDIS_PASSWORD. Only the web port is
# published; PostgreSQL, Redis and the fake controller stay on the compose network.
x-driftguard-env: &driftguard-env
  DRIFTGUARD_DATABASE_URL: postgresql+psycopg://driftguard:${DRIFTGUARD_PG_PASSWORD:?set DRIFTGUARD_PG_PASSWORD}@postgres:5432/driftguard
  DRIFTGUARD_QUEUE_URL: redis://:${DRIFTGUARD_REDIS_PASSWORD:?set DRIFTGUARD_REDIS_PASSWORD}@redis:6379/0
  DRIFTGUARD_DATA_DIR: /data
  # hosts a registered robot or network sensor may name (the fake controller's service; add
  # the cell's robot network, e.g. 192.168.10.0/24)
  DRIFTGUARD_DEVICE_HOSTS: fake-ur,127.0.0.1
  # Host names the web service answers (the compose health check uses 127.0.0.1; add the
  # name users or the TLS proxy use)
  DRIFTGUARD_ALLOWED_HOSTS: 127.0.0.1,localhost,web

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: driftguard
      POSTGRES_PASSWORD: ${DRIFTGUARD_PG_PASSWORD:?set DRIFTGUARD_PG_PASSWORD}
      POSTGRES_DB: driftguard
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U driftguard -d driftguard"]
      interval: 5s
      timeout: 5s
      retries: 10

  redis:
    image: redis:7
    # a password: anything else on the network can neither read nor plant queue messages
    # (which are JSON, never pickles: app/jobs/queue.py)
    command: ["redis-server", "--requirepass", "${DRIFTGUARD_REDIS_PASSWORD:?set DRIFTGUARD_REDIS_PASSWORD}"]
    environment:
      REDISCLI_AUTH: ${DRIFTGUARD_REDIS_PASSWORD:?set DRIFTGUARD_REDIS_PASSWORD}
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  web:
    build: .
    image: driftguard:latest
    # db upgrade runs at serve start; the queue is consumed by the worker service.
    command: ["driftguard", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    environment:
      <<: *driftguard-env
      # the first admin's password on an empty store (else a one-time password is printed in
      # the web log); sessions are signed with a key kept in /data unless one is given
      DRIFTGUARD_ADMIN_PASSWORD: ${DRIFTGUARD_ADMIN_PASSWORD:-}
      DRIFTGUARD_SECRET_KEY: ${DRIFTGUARD_SECRET_KEY:-}
      # set to 1 behind the TLS reverse proxy (the cookie then travels over HTTPS only)
      DRIFTGUARD_COOKIE_SECURE: ${DRIFTGUARD_COOKIE_SECURE:-0}
    ports:
      - "127.0.0.1:8000:8000"  # the TLS reverse proxy on this host forwards here
    volumes:
      - data:/data
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health').status != 200)"
      interval: 15s
      timeout: 5s
      retries: 5
      start_period: 30s

  worker:
    image: driftguard:latest
    command: ["driftguard", "worker", "--workers", "2", "--worker-type", "process"]
    environment: *driftguard-env
    volumes:
      - data:/data
    deploy:
      replicas: 2
    depends_on:
      web:
        condition: service_healthy
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import os, redis; redis.Redis.from_url(os.environ['DRIFTGUARD_QUEUE_URL']).ping()"]
      interval: 15s
      timeout: 5s
      retries: 5

  fake-ur:
    image: driftguard:latest
    command: ["driftguard", "fake-ur", "--host", "0.0.0.0"]
    # reached by the workers on the compose network only (fake-ur:30003/30004)
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 30004), 2).close()"]
      interval: 10s
      timeout: 3s
      retries: 5

volumes:
  pgdata:
  data:
