# Two set-up commands for a fresh machine (see README):
#   make run   - create .venv, install, run the main job: the web service with the simulated
#                robot and sensor on the embedded SQLite store (http://127.0.0.1:8000)
#   make test  - create .venv, install with test + server extras, lint and run the tests
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out/replication

.PHONY: venv install install-test run replicate test lint format bench

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

install: $(BIN)/python
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e .

install-test: $(BIN)/python
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e '.[test,server]'

run: install
	$(BIN)/driftguard serve

replicate: install
	$(BIN)/driftguard replicate --out $(OUT)

lint:
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: install-test lint
	$(BIN)/pytest

format:
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench:
	$(BIN)/python benchmarks/bench_twin.py
