# Two commands on a fresh machine: `make all` and `make test` (see README).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
CORES ?= all
STAMP := $(VENV)/.installed
COMPILED := $(VENV)/.compiled
LOCK := requirements.lock
UV_VERSION := 0.13.15

.PHONY: all test test-heavy lint bench test-slurm install lock clean report bundle

all: $(STAMP)
	$(BIN)/snakemake --cores $(CORES)
	$(BIN)/snakemake --cores 1 --report results/khoshnewiszadeh2020/snakemake-report.html

# Python writes the bytecode of what it imports (its default) in every target: a module is
# compiled at its first import, once, where PYTHONDONTWRITEBYTECODE (set in many container
# images, and on this machine) would have every job compile what it imports again.
unexport PYTHONDONTWRITEBYTECODE

# uv into the venv: by the machine's pip (a venv without a pip of its own is made in 0.1 s
# against 4 s), or by the venv's own pip where the machine's Python has none.
define install_uv
	$(PYTHON) -m pip --python $(BIN)/python install --quiet --disable-pip-version-check \
		uv==$(UV_VERSION) 2> /dev/null || { $(BIN)/python -m ensurepip --default-pip > /dev/null \
		&& $(BIN)/python -m pip install --quiet uv==$(UV_VERSION); }
endef

# The exact versions and hashes of requirements.lock (every package, test and Slurm tools
# included), then the package itself without resolving anything again. uv installs them (a few
# seconds against pip's 30-50 s) and compiles nothing: `make all` and `make test` compile what they
# import, the first time they import it (about 3,000 of the 5,800 files; compiling all at
# install took 8.5 s of `make test`'s wall time).
$(STAMP): pyproject.toml $(LOCK)
	test -d $(VENV) || $(PYTHON) -m venv --without-pip $(VENV)
	$(install_uv)
	$(BIN)/uv pip install --python $(BIN)/python --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/uv pip install --python $(BIN)/python --quiet --no-deps -e .
	touch $(STAMP)

# `make install` prepares the venv for the commands run outside make (.venv/bin/snakemake,
# .venv/bin/bdft), which may run where bytecode is not written: then each job would compile
# what it imports, every time. So everything a job or a command could import is compiled here
# once, on every core (about 16 CPU-s); the packages' own test suites, pip and setuptools are
# never imported and are left out.
install: $(COMPILED)

$(COMPILED): $(STAMP)
	$(BIN)/python -m compileall -q -j 0 -x '/(tests|pip|setuptools)/' $(VENV)/lib workflow/bdft \
		> /dev/null
	touch $(COMPILED)

# Refresh the lock (and the conda env's pins, workflow/envs/bdft.yaml) after a change of
# pyproject.toml's dependencies: the newest versions that satisfy it, for Python 3.11 on Linux.
lock:
	test -d $(VENV) || $(PYTHON) -m venv --without-pip $(VENV)
	$(install_uv)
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
