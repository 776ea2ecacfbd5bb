# Set-up and entry points. `make demo` and `make test` work on a fresh machine with Python >= 3.11.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# Where torch comes from. Empty: pip's configured index. On a stock machine, name PyTorch's CPU
# index (see the README) so that the CPU build is installed rather than a multi-GB CUDA build.
TORCH_INDEX_URL ?=
TORCH_INDEX := $(if $(TORCH_INDEX_URL),--index-url $(TORCH_INDEX_URL),)

.PHONY: demo test test-fast bench install lint clean
PYTEST := env -u PYTHONDONTWRITEBYTECODE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(BIN)/python -m pytest -p no:cacheprovider -n auto --dist loadgroup

$(BIN)/stlkit: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# The CPU build of torch first: a plain `torch` requirement would pull a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0 $(TORCH_INDEX)
	$(BIN)/pip install --quiet -e '.[planner,learning,commonroad,highway,dask,dev,bench]'
	touch $@

install: $(BIN)/stlkit

demo: install
	bash scripts/demo.sh

# One torch thread per test process: with two threads on busy shared cores torch slows down many times.
test: install lint
	$(PYTEST)

# The quick loop: no end-to-end tests, and 30 examples per property instead of 200.
test-fast: install
	HYPOTHESIS_PROFILE=dev $(PYTEST) -m "not slow"

# The layers of docs/architecture.md, as import-linter contracts (pyproject.toml): a violation fails.
lint: install
	$(BIN)/lint-imports

bench: install
	for b in bench/bench_*.py; do OMP_NUM_THREADS=1 $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
