# Quickstart: `make demo` (a few minutes: a sweep that learns, and its table), `make run` (the main job: the
# utilization sweep on the built-in world), `make test` (the whole suite).
PYTHON ?= python3
VENV ?= .venv
# The CPU build of torch, from PyTorch's CPU index (PyPI's torch is the CUDA build); a pip with a local wheel folder
# takes it from there, and --retries 0 keeps a machine that cannot reach the index from waiting on it. A CUDA user
# sets e.g. TORCH_INDEX=https://download.pytorch.org/whl/cu128 (tests/test_install.py checks the CPU path).
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
TORCH_SPEC ?= torch==2.13.0 --index-url $(TORCH_INDEX) --retries 0
BIN := $(VENV)/bin
# umap-learn's numba kernels (pynndescent's) compile at its first import, ~40 s of CPU cached in the venv: paid once
# here, not by the first evaluation that draws the UMAP figure (the default eval does). WARM_JIT=0 skips it.
WARM_JIT ?= 1

.PHONY: setup demo run test test-fast lint lock
setup: $(VENV)/.installed

# Every extra and the test tools, at the versions requirements.lock pins (the set CI tests).
$(VENV)/.installed: pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH_SPEC)
	$(BIN)/pip install -q -c requirements.lock -e ".[test]"
	$(if $(filter 1,$(WARM_JIT)),$(BIN)/python -c "import umap")
	touch $@

# Re-resolve requirements.lock from pyproject.toml (newest versions allowed; torch pinned to the tested 2.13.0).
# WHEELS: a local folder of wheels to resolve from as well (where torch's CPU wheel sits on some machines).
WHEELS ?=
lock:
	test -x $(BIN)/pip || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q uv
	printf 'torch==2.13.0\n' > $(VENV)/torch-pin.txt
	$(BIN)/uv pip compile pyproject.toml --extra test --python-version 3.11 --python-platform x86_64-unknown-linux-gnu \
		-c $(VENV)/torch-pin.txt $(if $(WHEELS),--find-links $(WHEELS)) --annotation-style line --no-header -o requirements.lock
	# torch: any build of 2.13.0; the CUDA build's own packages are pinned by its wheel, not here (a CPU lock)
	sed -i -e 's/^torch==2.13.0+cpu /torch==2.13.0     /' -e '/^\(nvidia-\|triton=\|cuda-\)/d' \
		-e '1i # The versions CI tests, as `make setup` constraints; `make lock` regenerates it from pyproject.toml.' \
		requirements.lock

demo: setup
	$(BIN)/zoo demo

run: setup
	$(BIN)/zoo sweep fdm_conditioning

# Two workers, each test file in one (its fixtures and Ray sweeps stay together), heaviest files first (conftest.py).
PYTEST_WORKERS ?= -n 2 --dist loadfile --no-loadscope-reorder
# The slowest tests are printed at the end: where the suite's time goes, from every run (CI's included).
test: setup
	$(BIN)/pytest -q $(PYTEST_WORKERS) --durations=25

lint: setup
	$(BIN)/ruff check zoo components registry.py tests benchmarks

test-fast: setup
	$(BIN)/pytest -q $(PYTEST_WORKERS) -m "not slow" --durations=15
