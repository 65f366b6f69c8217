# Fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create .venv if missing and (re)install the package, editable with all extras,
# whenever pyproject.toml or constraints.txt is newer than the stamp .venv/.installed.
# The dependencies are pinned to the tested versions of constraints.txt; `make test-latest`
# runs the suite against the newest releases instead (in .venv-latest, upgraded each time).

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CONSTRAINTS ?= constraints.txt
PIP_PINS := $(if $(CONSTRAINTS),-c $(CONSTRAINTS),--upgrade --upgrade-strategy eager)

.PHONY: test test-latest demo bench mutate hand-mutants

# The suite on every core, at most 4 (pytest-xdist; TEST_WORKERS=0 runs it in one process).
TEST_WORKERS ?= auto

test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --maxprocesses 4

# DEMO_ARGS: extra options of `asteroid-hover demo`, e.g. DEMO_ARGS="--horizon 50000".
DEMO_ARGS ?=

demo: $(STAMP)
	$(BIN)/asteroid-hover demo --config models/paper.toml --out build/demo $(DEMO_ARGS)

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

# Mutation testing of one module (docs/mutation.md): make mutate MODULE=core/params.py
MODULE ?= core/params.py

mutate: $(STAMP)
	$(BIN)/python -c "import mutmut" 2>/dev/null || $(BIN)/pip install -q $(PIP_PINS) -e ".[test,studies,cosim,mutation]"
	$(BIN)/python tools/mutate.py $(MODULE)

# The issue-29 one-line bugs, each of which the tests must catch
hand-mutants: $(STAMP)
	$(BIN)/python tools/hand_mutants.py

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml $(CONSTRAINTS) | $(BIN)/python
	$(BIN)/pip install $(PIP_PINS) -e ".[test,studies,cosim]"
	touch $(STAMP)

test-latest:
	rm -f .venv-latest/.installed
	$(MAKE) test VENV=.venv-latest CONSTRAINTS=
