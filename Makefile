# Every target builds its own .venv from pyproject.toml; nothing relies on what happens to be installed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo feeder-report test test-fast typecheck lint bench clean data lock

# The environment is the lock file's: every package at its locked version and hash, then pvdr itself.
$(STAMP): pyproject.toml requirements/dev.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --require-hashes -r requirements/dev.lock
	$(BIN)/pip install -q --no-deps -e .
	touch $(STAMP)

## The main job on the embedded default data: the closed-loop demo (controller service + plant over HTTP).
demo: $(STAMP)
	$(BIN)/pvdr demo

## Calibration of the embedded data and feeder, DACHCZ hosting capacity, derived backflow limit.
feeder-report: $(STAMP)
	$(BIN)/pvdr feeder-report

## The whole test suite (ruff and mypy first).
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest -q

## The tests not marked slow (no end-to-end reproduction, no multi-process runs) on two cores, for quick edits.
test-fast: $(STAMP)
	$(BIN)/pytest -q -n 2 -m "not slow"

## Static types of the packages (pyproject.toml [tool.mypy]).
typecheck: $(STAMP)
	$(BIN)/mypy

lint: $(STAMP)
	$(BIN)/ruff check .

## Benchmarks (on demand, never in CI): see docs/benchmarks.md for each one's options and figures.
bench: $(STAMP)
	$(BIN)/python benchmarks/powerflow.py --json
	$(BIN)/python benchmarks/api_load.py --json
	$(BIN)/python benchmarks/mpc_year.py --json --days 36
	$(BIN)/python benchmarks/closed_loop.py --json --days 14

## Rebuild the embedded reference data from the source packages (see docs/data.md).
data: $(STAMP)
	$(BIN)/python scripts/build_reference_data.py

## Re-resolve the lock files from pyproject.toml (versions already locked are kept unless
## UPGRADE="--upgrade" is given). dev.lock holds everything; the controller and simulator locks take
## their versions from it, so all three agree.
UV_COMPILE = $(VENV)/uv/bin/uv pip compile pyproject.toml --universal --generate-hashes --python-version 3.11 \
	--custom-compile-command "make lock" -q $(UPGRADE)
lock: $(STAMP)
	test -x $(VENV)/uv/bin/uv || ($(PYTHON) -m venv $(VENV)/uv && $(VENV)/uv/bin/pip install -q uv)
	$(UV_COMPILE) --extra dev -o requirements/dev.lock
	$(UV_COMPILE) --extra reproduce -c requirements/dev.lock -o requirements/simulator.lock
	$(UV_COMPILE) --extra postgres -c requirements/dev.lock -o requirements/controller.lock

clean:
	rm -rf $(VENV) build *.egg-info
