# Quick start: `make demo` and `make test`. Both create .venv on a fresh machine.
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-stamp
DEMO    ?= results/demo

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/mchca pair --out $(DEMO) --force

test: $(STAMP)
	$(PY) -m pytest --durations=10

# All but the tests that run SUMO, start a Dask cluster or take long (markers: pyproject.toml).
test-fast: $(STAMP)
	$(PY) -m pytest -m "not sumo and not dask and not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

bench: $(STAMP)
	$(PY) benchmarks/ca_throughput.py
	$(PY) benchmarks/ca_mch.py

clean:
	rm -rf $(VENV) results .pytest_cache .mypy_cache .ruff_cache .import_linter_cache .grimp_cache
