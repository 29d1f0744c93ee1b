# `make run` and `make test` set themselves up: a virtual environment in .venv with the
# package and its test dependencies installed, re-made when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test docs docs-serve docs-check fit fit-kappa bench clean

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
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q

# The documentation site, into site/ (mkdocs.yml; every warning is an error). It needs no
# network to be read: the formulas are MathML made at build time (docs/hooks/mathml.py).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

# The built site at http://127.0.0.1:$(DOCS_PORT)/ (the search needs a server; opened as
# files from site/, the pages and their formulas show but the search does not).
DOCS_PORT ?= 8000
docs-serve: docs
	$(BIN)/python -m http.server $(DOCS_PORT) --bind 127.0.0.1 --directory site

# Every page of the built site in headless Chromium with the network off
# (tests/docs_browser.py): formulas laid out as MathML, images loaded, no raw TeX or
# Markdown, code cells not clipped, the search answering; screenshots in build/docs-check/.
# Installs Debian's chromium first where it is missing (root, or sudo).
CHROMIUM ?= /usr/bin/chromium
docs-check: docs $(CHROMIUM)
	$(BIN)/python tests/docs_browser.py site build/docs-check $(CHROMIUM)

# (fonts-dejavu-extra: DejaVu Math TeX Gyre, a font with the tables MathML is laid out by.)
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
/usr/bin/chromium:
	$(SUDO) apt-get update -qq
	$(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
		chromium fonts-dejavu-core fonts-dejavu-extra

# Refit the shipped correction coefficients (escape_jax/corrections.json, in this source
# tree; `escape-jax fit --write-default` writes a user's own file instead, see
# docs/formats.md).
fit: $(STAMP)
	$(BIN)/escape-jax fit --out escape_jax/corrections.json

# Refit the shipped forms for a finite exhaust velocity (escape_jax/corrections_kappa.json,
# over eps in [1e-5, 0.1] and kappa = v0/c in [0, 2]; about 40 s on two cores).
fit-kappa: $(STAMP)
	$(BIN)/escape-jax fit --kappa --out escape_jax/corrections_kappa.json

bench: $(STAMP)
	$(BIN)/python benchmarks/accuracy.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_boundary.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
