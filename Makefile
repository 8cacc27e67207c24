# The two entry points of the README: `make demo` (set up, run the main job end to end)
# and `make test` (set up, lint, run the test suite). Both create .venv on first use.
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin
CASE ?= examples/pump-c1

.PHONY: setup demo test lint format clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

demo: setup
	$(BIN)/lmas validate $(CASE)
	$(BIN)/lmas competency
	$(BIN)/lmas plan $(CASE) --time-limit 20 -o /tmp/lmas-demo-schedule.json
	$(BIN)/lmas check-schedule $(CASE) /tmp/lmas-demo-schedule.json

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

test: lint
	$(BIN)/pytest

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
