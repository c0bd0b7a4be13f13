# Set-up and the two README commands. PY is the interpreter that creates the virtual environment.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup repro quick test lint bench

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# torch first, pinned: the local CPU wheel. An unpinned torch would pull a multi-GB CUDA build.
setup: $(BIN)/python
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'

repro: setup
	PATH="$(abspath $(BIN)):$$PATH" $(BIN)/dvc repro

# The same pipeline at a smaller size, as a DVC experiment (profiles/quick.yaml; params.yaml untouched).
quick: setup
	PATH="$(abspath $(BIN)):$$PATH"; eval "$$($(BIN)/pvae profile quick)"

test: setup
	$(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check .

bench: setup
	$(BIN)/python bench/simulate.py
	$(BIN)/python bench/convert.py
	$(BIN)/python bench/cae.py
	$(BIN)/python bench/train.py
