# The two commands of the quick start.  Both create .venv and install what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench clean clean-cache

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

DEMO := build/demo

## demo: build the catalogs, search a cone, simulate a star-tracker frame, find and identify its stars
demo: $(STAMP)
	$(BIN)/boresight catalog build
	@echo
	@echo '$$ boresight catalog cone 84.0 -1.2 3 --mag-limit 4.5   # around Orion'"'"'s belt'
	@$(BIN)/boresight catalog cone 84.0 -1.2 3 --mag-limit 4.5
	@mkdir -p $(DEMO)
	@echo
	@echo '$$ boresight simulate -o $(DEMO)/orion.fits --hot-pixels-per-mp 200   # 11.5° x 8.6° frame'
	@$(BIN)/boresight simulate -o $(DEMO)/orion.fits --hot-pixels-per-mp 200
	@echo
	@echo '$$ boresight detect $(DEMO)/orion.fits --max-stars 10 --plot $(DEMO)/orion.png'
	@$(BIN)/boresight detect $(DEMO)/orion.fits --max-stars 10 --plot $(DEMO)/orion.png
	@echo
	@echo '$$ boresight solve $(DEMO)/orion.fits --focal-length-px 5100 --plot $(DEMO)/orion-solved.png'
	@$(BIN)/boresight solve $(DEMO)/orion.fits --focal-length-px 5100 --plot $(DEMO)/orion-solved.png

## test: lint, layering contract and the whole test suite
test: $(STAMP)
	$(BIN)/ruff check src tests bench conftest.py
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

## bench: the benchmarks under bench/ (not part of the tests), peers in their own venv
BENCH_VENV := .venv-bench
BENCH_STAMP := $(BENCH_VENV)/.installed-stamp

$(BENCH_STAMP): pyproject.toml
	$(PYTHON) -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BENCH_VENV)/bin/python -m pip install --quiet -e . sep tetra3rs pyod
	# cedar-solve pins numpy<2 and Pillow<9; its extractor runs on today's (bench/peers.md)
	$(BENCH_VENV)/bin/python -m pip install --quiet --no-deps cedar-solve
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	$(BENCH_VENV)/bin/python bench/bench_catalog.py
	$(BENCH_VENV)/bin/python bench/bench_detect.py
	$(BENCH_VENV)/bin/python bench/bench_solve.py
	$(BENCH_VENV)/bin/python bench/bench_solve_cold.py
	$(BENCH_VENV)/bin/python bench/bench_fields.py
	$(BENCH_VENV)/bin/python bench/bench_telemetry_faults.py
	$(BENCH_VENV)/bin/python bench/bench_telemetry_throughput.py

clean: clean-cache
	rm -rf $(VENV) $(BENCH_VENV) build .pytest_cache .ruff_cache

# numba's cached kernels (src/**/__pycache__/*.nbi, *.nbc): a kernel keeps the callees
# from other modules it was compiled with, so clear them after editing one.
clean-cache:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
