# Fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create .venv if missing and (re)install the package, editable with all extras,
# whenever pyproject.toml is newer than the stamp .venv/.installed.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test demo bench

test: $(STAMP)
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	$(BIN)/asteroid-hover stability --config models/paper.toml

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_dynamics.py

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e ".[test,studies,cosim]"
	touch $(STAMP)
