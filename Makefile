# `make run` and `make test` set themselves up: a virtual environment in .venv with the
# package and its test dependencies installed, re-made when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/escape-jax study --out escape-study

test: $(STAMP)
	$(BIN)/ruff check escape_jax tests benchmarks notebooks
	$(BIN)/ruff format --check escape_jax tests benchmarks notebooks
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_accuracy.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
