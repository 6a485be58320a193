# Two entry points (see README): `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
OUT    ?= runs

.PHONY: run test venv bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

venv: $(BIN)/python

run: venv
	$(BIN)/python -m pip install --quiet .
	$(BIN)/uwsnake run showcase --out $(OUT)/showcase
	$(BIN)/uwsnake run model-comparison --out $(OUT)/model-comparison --jobs 2
	@echo "Outputs: $(OUT)/showcase (single run) and $(OUT)/model-comparison (Section 2.4.4 study: speeds.md, speeds.csv, figures)"

test: venv
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -m pytest

bench: venv
	$(BIN)/python -m pip install --quiet .
	$(BIN)/python benchmarks/bench_models.py
	$(BIN)/python benchmarks/bench_loops.py

clean:
	rm -rf $(VENV) build src/*.egg-info runs
