# The two entry points of the README: `make demo` (set up, run the main job end to end)
# and `make test` (set up, lint, run the test suite). Both create .venv on first use.
# `make lint`: ruff (lint and format), mypy (types) and lint-imports (the layer contract of
# pyproject.toml, drawn in docs/architecture.md).
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin
CASE ?= examples/pump-c1

.PHONY: setup system-deps demo test lint format clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

OUT ?= out/demo

demo: setup
	$(BIN)/lmas validate $(CASE)
	$(BIN)/lmas competency
	$(BIN)/lmas run $(CASE) --time-limit 20 -o $(OUT)
	$(BIN)/lmas check-schedule $(CASE) $(OUT)/schedule.json

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports

format: setup
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# Java 17 (HermiT, OWL API), Debian's Chromium (the operator page's browser test) and the
# Mosquitto MQTT broker (the VDA 5050 device tests), installed with apt-get when missing and we
# may (root, as on CI); otherwise those tests say what is missing.
system-deps:
	@command -v java >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  apt-get update -qq && apt-get install -y -qq openjdk-17-jre-headless >/dev/null; } || \
	  echo "note: no Java 17: the reasoner and OWL API tests will fail"
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  apt-get update -qq && apt-get install -y -qq chromium >/dev/null; } || \
	  echo "note: no chromium: the browser test will be skipped"
	@command -v mosquitto >/dev/null || [ -x /usr/sbin/mosquitto ] || { [ "$$(id -u)" = 0 ] && \
	  command -v apt-get >/dev/null && apt-get update -qq && \
	  apt-get install -y -qq mosquitto >/dev/null; } || \
	  echo "note: no mosquitto: the device tests (tests/devices) will fail"

test: lint system-deps
	$(BIN)/pytest

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
