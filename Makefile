# Two commands for a fresh machine (see README.md):
#   make run    set up .venv and run the default Monte Carlo experiment
#   make test   set up .venv and run the test suite (what CI runs)
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
# Test processes (pytest-xdist): the suite is CPU-bound and mostly one process, so two keep both
# cores of a 2-core machine busy. Whole files go to one process (module fixtures run once).
TEST_WORKERS ?= 2

.PHONY: setup system-deps run test test-all bench nets-check clean

$(BIN)/activate: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,ray]'
	touch $(BIN)/activate

setup: $(BIN)/activate

system-deps:
	bash scripts/install_system_deps.sh

run: setup
	$(BIN)/python -m ua_sumo.experiment

test: setup system-deps
	$(BIN)/python -m pytest -m "not slow" -n $(TEST_WORKERS) --dist loadfile

test-all: setup system-deps
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

# The ratios to bare SUMO with the machine's spells paired out (bench_sumo.py gives the phases).
bench: setup
	$(BIN)/python benchmarks/bench_lockstep.py --cases pm,human,complete,rerun,detectors

nets-check: setup
	$(BIN)/python sumo_nets/build.py --check

clean:
	rm -rf $(VENV) outputs .pytest_cache
