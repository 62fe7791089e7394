# Two commands a new user runs: `make repro` (the paper pipeline on the MuJoCo twin)
# and `make test`. Both set up .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYTHONHASHSEED := 0

.PHONY: setup test test-fast smoke repro bench bench-repro bench-study params clean

setup: $(STAMP)

$(STAMP): requirements.lock requirements-extras.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -r requirements.lock
	# The lerobot and rerun extras, so their tests run here and in CI (why --no-deps: see the file).
	$(BIN)/pip install --quiet --no-deps -r requirements-extras.lock
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

## Compose conf/ into params.yaml (what `dvc repro` runs).
params: setup
	$(BIN)/python -m movgrasp.compose

# Test files spread over one worker per core (a file's tests stay on one worker, so its
# module fixtures are built once); the slowest tests are listed at the end.
TEST_WORKERS ?= auto
test: setup
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=25

test-fast: setup
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not slow"

## The whole DVC pipeline on the small config, in a scratch copy of the repository.
smoke: setup
	$(BIN)/python -m movgrasp.smoke

## The pipeline, up to JOBS stages at once (default: every core; JOBS=1: plain `dvc repro`).
JOBS ?=
repro: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m movgrasp.parallel_repro $(if $(JOBS),--jobs $(JOBS))

bench: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m benchmarks

## The full paper repro in a fresh clone of HEAD, timed (reports/benchmarks_repro.{json,md}); hours on 2 cores.
bench-repro: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m benchmarks.repro_wall $(if $(JOBS),--jobs $(JOBS))

## One design-study configuration x 3 seeds in a fresh clone of HEAD, timed (reports/benchmarks_study.{json,md}); about 40 min on 2 cores.
bench-study: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m benchmarks.study_wall $(if $(JOBS),--jobs $(JOBS))

clean:
	rm -rf .smoke .pytest_cache .hypothesis
