# cncilc: every target does its own set-up.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: venv run test docs docs-strict linuxcnc-deps lint samples bench reproduce-table1 reproduce-table2 reproduce-table3 reproduce-zhao reproduce-paper identify-demo clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/cncilc compensate gcode_samples/saddle.nc --iters 7 --overwrite

# LinuxCNC 2.9 (Debian packages) for the LinuxCNC tests: installed when this runs as root and it is
# missing (elsewhere those tests are skipped, saying why; under CI=true they must run)
linuxcnc-deps:
	@if [ "$$(id -u)" = 0 ] && ! { command -v linuxcnc >/dev/null && command -v halcompile >/dev/null; }; then \
	  echo "installing LinuxCNC (linuxcnc-uspace, linuxcnc-uspace-dev)"; \
	  apt-get update -q >/dev/null && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends linuxcnc-uspace linuxcnc-uspace-dev >/dev/null; \
	fi

# the documentation site: the configuration reference regenerated from the code that validates
# the YAML, every command output in README.md and docs/ from a fresh run, then built strictly (a warning, a broken link, a page outside the nav is an error) into site/
docs: $(STAMP)
	$(BIN)/python scripts/config_reference.py --write
	$(BIN)/python scripts/docs_outputs.py --write
	$(BIN)/mkdocs build --strict -q

# the strict build alone (CI: the outputs are checked against fresh runs by tests/test_docs.py)
docs-strict: $(STAMP)
	$(BIN)/mkdocs build --strict -q

# the docs built strictly; the whole suite; then the learning tests twice more, as issue 20's
# machine-independence check: every axis word moved by a seeded 1e-9 mm, and numba's code for a
# generic CPU (its own cache)
test: $(STAMP) linuxcnc-deps docs-strict
	$(BIN)/pytest
	$(BIN)/pytest -q tests/test_ilc.py tests/test_noise.py --perturb-mm 1e-9 --perturb-seed 1
	NUMBA_CPU_NAME=generic NUMBA_CACHE_DIR=$(VENV)/numba-generic $(BIN)/pytest -q tests/test_ilc.py tests/test_noise.py

lint: $(STAMP)
	$(BIN)/ruff check cnc_ilc tests benchmarks scripts

samples: $(STAMP)
	$(BIN)/cncilc sample saddle --feed 1000 -o gcode_samples/saddle.nc --overwrite
	$(BIN)/cncilc sample butterfly --feed 1500 -o gcode_samples/butterfly.nc --overwrite

bench: $(STAMP)
	@$(BIN)/python benchmarks/bench.py

clean:
	rm -rf $(VENV) results site .pytest_cache

reproduce-table1: $(STAMP)
	$(BIN)/python -m cnc_ilc.experiments.reproduce table1

reproduce-table2: $(STAMP)
	$(BIN)/python -m cnc_ilc.experiments.reproduce table2

reproduce-table3: $(STAMP)
	$(BIN)/python -m cnc_ilc.experiments.reproduce table3

reproduce-zhao: $(STAMP)
	$(BIN)/python -m cnc_ilc.experiments.reproduce_zhao

identify-demo: $(STAMP)
	$(BIN)/python -m cnc_ilc.ident.demo

# the figures the reproducing page shows, copied from results/ into docs/figures/ by reproduce-paper,
# which also writes its tables into that page
DOC_FIGURES := table1-rms table1-silc table2-rms table2-silc table3 zhao-guitar-F1200 zhao-circle-C zhao-ch4

reproduce-paper: $(STAMP)
	$(BIN)/python -m cnc_ilc.experiments.reproduce paper
	$(BIN)/python -m cnc_ilc.experiments.reproduce_zhao
	mkdir -p docs/figures
	for f in $(DOC_FIGURES); do cp results/$$f.png docs/figures/$$f.png; done
	$(BIN)/python scripts/docs_outputs.py --tables results
