# The two commands of the quick start.  Both create .venv and install what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## demo: build the star catalogs (cached), print their summary and a cone search
demo: $(STAMP)
	$(BIN)/boresight catalog build
	@echo
	@echo '$$ boresight catalog cone 84.0 -1.2 3 --mag-limit 4.5   # around Orion'"'"'s belt'
	@$(BIN)/boresight catalog cone 84.0 -1.2 3 --mag-limit 4.5

## test: lint, layering contract and the whole test suite
test: $(STAMP)
	$(BIN)/ruff check src tests bench conftest.py
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

## bench: the benchmarks under bench/ (not part of the tests)
bench: $(STAMP)
	$(BIN)/python bench/bench_catalog.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
