# Set-up and everyday commands. On a fresh machine with python3, git and make:
#   make run    installs into .venv and runs the main job headless
#   make test   installs into .venv (with dev tools) and runs the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev

.PHONY: run test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/hsc compile
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/hsc trial --condition SHR --subject 0 --seed 0 --out out/trial

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools examples
	$(BIN)/mypy src/hsc

bench: $(STAMP)
	for b in cost step master sim trial ros2; do $(BIN)/python benchmarks/bench_$$b.py || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache
