# make test   create .venv, install (idempotent), run the test suite
# make repro  create .venv, install, run the pipeline (dvc repro)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export DVC_NO_ANALYTICS := 1
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1
export RAY_USAGE_STATS_ENABLED := 0
# Float paths (numba, numpy, OpenBLAS, torch, MKL, oneDNN) pinned to AVX2 so the study's bytes do not
# depend on the CPU: quad/float_paths.py sets them when quad is imported (every stage, test and CLI);
# QUAD_FLOAT_PATHS=host make repro leaves each library on the CPU's own choice.
export QUAD_FLOAT_PATHS ?= pinned

.PHONY: test repro lint bench install

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/rerun analytics disable > /dev/null  # no usage data from the Rerun CLI
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

# dvc stages run `python`: put the venv's first on PATH (dvc.yaml stays free of machine paths).
# Each stage that ends well appends its wall time to data/.stage-times.jsonl (a measurement, not a DVC
# output): .venv/bin/python bench/bench_stages.py --times data/.stage-times.jsonl prints them.
repro: $(STAMP)
	PATH=$(CURDIR)/$(BIN):$$PATH QUAD_STAGE_TIMES=$(CURDIR)/data/.stage-times.jsonl $(BIN)/dvc repro

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python bench/bench_controller.py
