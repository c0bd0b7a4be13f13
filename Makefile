# Set-up and the two README commands. PY is the interpreter that creates the virtual environment.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin

# LeRobot 0.6.1 needs Python >= 3.12 (and torch < 2.12, a CUDA build from PyPI there: about 3 GB).
PY312 ?= $(shell for p in python3.12 $$(pyenv root 2>/dev/null)/versions/3.12*/bin/python3.12 $(HOME)/.pyenv/versions/3.12*/bin/python3.12; do $$p -c '' 2>/dev/null && echo $$p && break; done)
LEROBOT_VENV ?= .venv-lerobot
LEROBOT_BIN := $(LEROBOT_VENV)/bin

# The same torch on Python 3.12, for the portable-numerics test across Pythons (tests/test_numerics.py):
# PyPI's build of torch 2.13.0 (CUDA libraries included, about 4.7 GB, run on the CPU here).
PY312_VENV ?= .venv-py312
PY312_BIN := $(PY312_VENV)/bin
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup repro quick test test-fast lint bench lerobot-setup lerobot-check test-py312 compilers py312-setup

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

test: setup compilers py312-setup
	$(BIN)/python -m pytest -q

# A second C++ compiler for the fused kernels (clang, with its OpenMP), from Debian's packages: the
# portable-numerics test builds the kernels with both and compares the bytes they train.
compilers:
	@dpkg -s clang libomp-dev >/dev/null 2>&1 || $(SUDO) apt-get install -y -q clang libomp-dev >/dev/null \
		|| { $(SUDO) apt-get update -q >/dev/null && $(SUDO) apt-get install -y -q clang libomp-dev >/dev/null; }

$(PY312_BIN)/python:
	@test -n "$(PY312)" || { echo "Python 3.12 is required for the numerics test across Pythons (set PY312=...)" >&2; exit 1; }
	$(PY312) -m venv $(PY312_VENV)
	$(PY312_BIN)/pip install --quiet --upgrade pip

py312-setup: $(PY312_BIN)/python
	$(PY312_BIN)/pip install --quiet torch==2.13.0
	$(PY312_BIN)/pip install --quiet -e .

# The edit-test loop: everything but the tests marked slow (the tiny dvc repro, seeded kills, many processes).
test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

lint: setup
	$(BIN)/ruff check .

bench: setup
	$(BIN)/python bench/simulate.py
	$(BIN)/python bench/closed_loop.py
	$(BIN)/python bench/convert.py
	$(BIN)/python bench/cae.py
	$(BIN)/python bench/train.py
	$(BIN)/python bench/numerics.py

# One Python 3.12 environment with this package and LeRobot 0.6.1 side by side.
$(LEROBOT_BIN)/python:
	@test -n "$(PY312)" || { echo "Python 3.12 is required for LeRobot 0.6.1 (set PY312=...)" >&2; exit 1; }
	$(PY312) -m venv $(LEROBOT_VENV)
	$(LEROBOT_BIN)/pip install --quiet --upgrade pip

lerobot-setup: $(LEROBOT_BIN)/python
	$(LEROBOT_BIN)/pip install --quiet -e '.[dev]' 'lerobot[training]==0.6.1'
	$(LEROBOT_BIN)/pip install --quiet --no-deps -e integrations/lerobot_env_pvae  # lerobot-eval --env.type=pvae

# Our dataset read, normalised, trained on, edited and viewed by LeRobot's own API and tools.
lerobot-check: lerobot-setup
	PATH="$(abspath $(LEROBOT_BIN)):$$PATH" $(LEROBOT_BIN)/python conformance/lerobot_check.py .lerobot-check

# On Python 3.12, in the same environment as LeRobot, the tests of what can differ between versions
# (marker `versions`: signals, the CLI, pydantic, the formats' readers and writers, torch kernels,
# pybullet, rerun); the rest runs once, on 3.11, in `make test`.
test-py312: lerobot-setup
	$(LEROBOT_BIN)/python -m pytest -q -m versions
