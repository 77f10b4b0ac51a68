# `make run`: build .venv and train the main job headless (the quick recipe); `make test`: build .venv, lint, then run the test suite.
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

# the main job: AMS-PPO's S0 and first two phases on the quick recipe (resumable: make run again continues it)
run: $(STAMP)
	if [ -f runs/quick/manifest.json ]; then $(BIN)/pb-pursuit train --resume runs/quick; \
	else $(BIN)/pb-pursuit train --config quick --out runs/quick; fi

# ruff on the whole tree, pyright on the lower layers (pyproject.toml says which), the layer contract
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pyright
	$(BIN)/python -m pytest -q tests/test_layers.py

# two workers (pytest-xdist): the flight-day tests, which fly the twin in real time and mostly sleep, run in one
# while the other trains; tests/conftest.py keeps every test that serves the twin in that one worker
test: lint
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup tests

bench: $(STAMP)
	$(BIN)/pb-pursuit bench

clean:
	rm -rf $(VENV) build *.egg-info
