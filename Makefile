# Quickstart: `make run` (the main job: the utilization sweep on the built-in world), `make test` (the whole suite).
PYTHON ?= python3
VENV ?= .venv
# The CPU build of torch; a CUDA user sets e.g. TORCH_SPEC="torch==2.13.0 --index-url <their CUDA index>".
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin

.PHONY: setup run test test-fast
setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH_SPEC)
	$(BIN)/pip install -q -e ".[test]"
	touch $@

run: setup
	$(BIN)/zoo sweep fdm_conditioning

test: setup
	$(BIN)/pytest -q

test-fast: setup
	$(BIN)/pytest -q -m "not slow"
