# guided_rl: two commands are all a new user needs.
#   make demo   create .venv, install guided-rl, run a short guided-vs-partial comparison
#   make test   create/update .venv with the dev extras and run the test suite (SLOW=1: with the
#               slow learning checks, as CI does)
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
# Slow learning checks run in CI (CI=true) or when asked for with SLOW=1.
SLOW   ?= $(if $(CI),1,0)
# Test processes (pytest-xdist): one per core; JOBS=0 runs the suite in this process.
JOBS   ?= auto

.PHONY: demo test test-slow check docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e '.[dev]'
	touch $@ $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/grl demo

# With SLOW=1 the slow learning checks run in the same pytest session, so the test processes
# share them out with the rest (one session balances better than two in a row).
MARKS  := $(if $(filter 1,$(SLOW)),-m "slow or not slow",)

# --maxschedchunk 1: tests go out one by one, the longest first (tests/conftest.py), so no
# long test starts last while the other process idles.
# pytest exits 5 when it collected no test: that must fail, never pass silently.
test: $(VENV)/.installed-dev
	$(BIN)/python -m pytest -q -n $(JOBS) --maxschedchunk 1 $(MARKS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

test-slow: $(VENV)/.installed-dev
	$(BIN)/python -m pytest -q -n $(JOBS) --maxschedchunk 1 -m slow; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test-slow: no slow tests collected" >&2; exit 1; fi; \
	exit $$rc

# The API reference from the docstrings, with the guides in docs/: site/index.html.
$(VENV)/.installed-docs: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e '.[docs]'
	touch $@ $(VENV)/.installed

docs: $(VENV)/.installed-docs
	$(BIN)/mkdocs build --strict

# Lint and formatting (ruff's formatter at the line length of pyproject.toml).
check: $(VENV)/.installed-dev
	$(BIN)/ruff check guided_rl tests benchmarks
	$(BIN)/ruff format --check guided_rl tests benchmarks

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache
