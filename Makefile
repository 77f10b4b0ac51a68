# `make run`: build .venv and run the main job headless; `make test`: build .venv, lint, then run the test suite.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip setuptools wheel
	# torch first, pinned to the CPU build on this project's machines: a bare requirement pulls CUDA (GBs)
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev,train,ray]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/pb-pursuit demo --out runs/demo

# ruff on the whole tree, pyright on the lower layers (pyproject.toml says which), the layer contract
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pyright
	$(BIN)/python -m pytest -q tests/test_layers.py

test: lint
	$(BIN)/python -m pytest -q tests

bench: $(STAMP)
	$(BIN)/pb-pursuit bench

clean:
	rm -rf $(VENV) build *.egg-info
