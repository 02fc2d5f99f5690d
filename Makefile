# Two commands on a fresh machine: `make all` and `make test` (see README).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
CORES ?= all
STAMP := $(VENV)/.installed

.PHONY: all test lint bench test-slurm install clean report

all: $(STAMP)
	$(BIN)/snakemake --cores $(CORES)
	$(BIN)/snakemake --cores 1 --report results/khoshnewiszadeh2020/snakemake-report.html

install: $(STAMP)

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,slurm]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/snakemake --lint
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python workflow/scripts/bench.py

test-slurm: $(STAMP)
	bash tests/slurm/run_slurm_test.sh

clean:
	rm -rf results .snakemake
