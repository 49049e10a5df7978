# Two commands do all setup on a fresh machine:
#   make demo   - create .venv, install, run the main job on the bundled bags
#   make test   - create .venv, install, run lint, type checks and the whole test suite
#                 (installs Debian's chromium first when missing and run as root, for the
#                 browser test of the health report)
#                 (which includes test/system/test_packaging.py: `pip install .` into a fresh
#                 venv without the ROS wheels, then model, synth and replay from it)
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export PYTHONDONTWRITEBYTECODE := 1
export MPLBACKEND := Agg

.PHONY: demo test lint typecheck unit package bench clean browser

$(STAMP): requirements.txt requirements-dev.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements-dev.txt
	$(BIN)/python -m pip install -q --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m wheelset_monitor.cli.demo

lint: $(STAMP)
	$(BIN)/ruff check wheelset_monitor test $(wildcard bench)
	$(BIN)/ruff format --check wheelset_monitor test $(wildcard bench)

typecheck: $(STAMP)
	$(BIN)/mypy

# pytest exits 5 when it collected no tests: that is a failure, said in words.
unit: $(STAMP)
	@rc=0; $(BIN)/python -m pytest -q $(PYTEST_ARGS) || rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no tests" >&2; exit 1; fi; exit $$rc

# The non-editable install without ROS alone (also part of `make test`).
package: $(STAMP)
	$(BIN)/python -m pytest -q test/system/test_packaging.py

# Chromium from the distribution for the report's browser test (test/system/test_health_report.py,
# which fails under CI=true without it): installed only when missing, and only as root (CI);
# otherwise a note, and the test skips for a developer.
browser:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing chromium (apt-get) for the report's browser test"; \
		DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
			chromium >/dev/null; \
	else \
		echo "note: chromium not installed (apt-get install chromium): the browser test skips" >&2; \
	fi

test: lint typecheck browser unit

bench: $(STAMP)
	$(BIN)/python -m pip install -q -r requirements-bench.txt
	for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build install log out *.egg-info
