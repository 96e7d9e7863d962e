# cncilc: every target does its own set-up.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: venv run test lint samples bench reproduce-table1 reproduce-table2 reproduce-table3 reproduce-zhao reproduce-paper identify-demo clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/cncilc compensate gcode_samples/saddle.nc --iters 7

test: $(STAMP)
	$(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff check cnc_ilc tests benchmarks

samples: $(STAMP)
	$(BIN)/cncilc sample saddle --feed 1000 -o gcode_samples/saddle.nc
	$(BIN)/cncilc sample butterfly --feed 1500 -o gcode_samples/butterfly.nc

bench: $(STAMP)
	@$(BIN)/python benchmarks/bench.py

clean:
	rm -rf $(VENV) results .pytest_cache

reproduce-table1: $(STAMP)
	$(BIN)/python -m cnc_ilc.reproduce table1

reproduce-table2: $(STAMP)
	$(BIN)/python -m cnc_ilc.reproduce table2

reproduce-table3: $(STAMP)
	$(BIN)/python -m cnc_ilc.reproduce table3

reproduce-zhao: $(STAMP)
	$(BIN)/python -m cnc_ilc.reproduce_zhao

identify-demo: $(STAMP)
	$(BIN)/python -m cnc_ilc.ident.demo

reproduce-paper: $(STAMP)
	$(BIN)/python -m cnc_ilc.reproduce paper
	$(BIN)/python -m cnc_ilc.reproduce_zhao
