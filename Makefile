# fin-env: the two set-up commands are `make demo` and `make test`; both create .venv and install everything.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all lint type bench clean install

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml requirements-torch.txt
	$(BIN)/pip install --quiet -r requirements-torch.txt
	$(BIN)/pip install --quiet -e ".[dev]"
	$(BIN)/fin-env compile  # the kernels compiled ahead of time into fin_env/_prebuilt (agents/prebuild.py)
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/fin-env demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m "slow or not slow"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

type: $(STAMP)
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/fin-env bench --json

clean:  # also numba's cache of our kernels (fin_env/__pycache__/numba) and the prebuilt ones (see fin_env/_cache.py)
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache fin_env/_prebuilt
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
