# Two commands on a fresh machine: `make all` and `make test` (see README).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
CORES ?= all
STAMP := $(VENV)/.installed
LOCK := requirements.lock
UV_VERSION := 0.13.15

.PHONY: all test test-heavy lint bench test-slurm install lock clean report bundle

all: $(STAMP)
	$(BIN)/snakemake --cores $(CORES)
	$(BIN)/snakemake --cores 1 --report results/khoshnewiszadeh2020/snakemake-report.html

install: $(STAMP)

# The exact versions and hashes of requirements.lock (every package, test and Slurm tools
# included), then the package itself without resolving anything again. uv installs them (about
# 10 s against pip's 30-50 s; pip installs uv itself, at a pinned version). Where bytecode cannot be
# written at import (PYTHONDONTWRITEBYTECODE, as in many container images) every job would
# compile what it imports again, so everything is compiled here once: by compileall on every
# core rather than by pip one file at a time (about 22 s more). The packages' own test suites,
# pip and setuptools are never imported by a job or a test: left out, compiling takes about
# two thirds of the CPU time (about 25 CPU-s on two cores).
$(STAMP): pyproject.toml $(LOCK)
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet uv==$(UV_VERSION)
	$(BIN)/uv pip install --python $(BIN)/python --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/uv pip install --python $(BIN)/python --quiet --no-deps -e .
	$(BIN)/python -m compileall -q -j 0 -x '/(tests|pip|setuptools)/' $(VENV)/lib workflow/bdft \
		> /dev/null
	touch $(STAMP)

# Refresh the lock (and the conda env's pins, workflow/envs/bdft.yaml) after a change of
# pyproject.toml's dependencies: the newest versions that satisfy it, for Python 3.11 on Linux.
lock:
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet uv
	$(BIN)/uv pip compile pyproject.toml --extra test --extra slurm --generate-hashes \
		--python-version 3.11 --python-platform x86_64-unknown-linux-gnu --no-header --quiet \
		-o $(LOCK)
	$(BIN)/python tools/pin_conda_env.py $(LOCK) workflow/envs/bdft.yaml

# The test suite on every core (pytest-xdist): the tests that share a module's fixture or a
# workflow run are kept on one worker (--dist loadgroup). The checks that must stay heavy
# (marker `heavy`: 90 participants, the Slurm cluster) are `make test-heavy`, which CI runs
# after this.
test: $(STAMP)
	$(BIN)/python -m pytest -n auto --dist loadgroup -m "not heavy"

test-heavy: $(STAMP)
	$(BIN)/python -m pytest -n auto --dist loadgroup -m heavy

lint: $(STAMP)
	$(BIN)/snakemake --lint
	$(BIN)/snakefmt --check Snakefile workflow/rules
	$(BIN)/ruff check .

# The README's Speed table: a cold run of the default cohort, its benchmark files summed
# (`make bench MAKE_TEST_S=280` adds a measured `make test`); `$(BIN)/python tools/bench.py`
# makes every measurement of docs/bench.md.
bench: $(STAMP)
	$(BIN)/python tools/bench.py --readme $(if $(MAKE_TEST_S),--make-test-s $(MAKE_TEST_S))

# One file to send: a cohort's report folder (index.html, gallery.html, the figures they link)
# zipped, after `make all` (`make bundle COHORT=<name>` for another cohort).
COHORT ?= khoshnewiszadeh2020
bundle: $(STAMP)
	$(BIN)/bdft bundle results/$(COHORT)/report -o results/$(COHORT)/$(COHORT)_report.zip

test-slurm: $(STAMP)
	bash tests/slurm/run_slurm_test.sh

clean:
	rm -rf results .snakemake
