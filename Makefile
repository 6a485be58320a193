# Two entry points (see README): `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
OUT    ?= runs

.PHONY: run test venv bench fuzz clean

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

# A longer, randomised run of the scenario fuzzer (tests/test_fuzz.py); CI runs a bounded corpus.
FUZZ_EXAMPLES ?= 3000
fuzz: venv
	$(BIN)/python -m pip install --quiet -e '.[test]'
	UWSNAKE_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest tests/test_fuzz.py --hypothesis-show-statistics

bench: venv
	$(BIN)/python -m pip install --quiet .
	$(BIN)/python benchmarks/bench_models.py
	$(BIN)/python benchmarks/bench_loops.py

clean:
	rm -rf $(VENV) build src/*.egg-info runs
