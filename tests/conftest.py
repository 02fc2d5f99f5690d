"""Shared fixtures: the tiny two-participant workflow run and a runner for one rule alone.

The tiny run (and the three-participant simulation the incremental tests grow a cohort from)
is built once per test session, shared by every xdist worker (tests/shared_runs.py), and
started in the background as soon as a worker has collected a test that needs it.
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from pathlib import Path

# one BLAS thread per process, before numpy loads: the xdist workers, the commands they start and
# the shared runs share the cores, and oversubscribed BLAS threads spin (the workflow's jobs
# get the same from common.smk)
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import pytest  # noqa: E402
from shared_runs import (  # noqa: E402
    REPO,
    SNAKEMAKE,
    TINY_CONFIG,
    build,
    snakemake,
    start_in_background,
    write_participants_table,
)

__all__ = ["REPO", "SNAKEMAKE", "TINY_CONFIG", "snakemake"]

# fixture -> the shared run it waits for
SHARED = {"tiny_workflow": "tiny_workflow", "run_rule": "tiny_workflow", "sim3_raw": "sim3",
          "module_host": "module_host", "raw_lab_run": "raw_lab",
          "arrival_and_departure": "raw_lab"}
# the simulator's inputs: a rule under test never writes them, so its copy may link them
LINKED = ("raw", "truth")


def shared_root(tmp_path_factory) -> Path:
    """The directory every xdist worker of this session shares (one level above its own)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.hookimpl(trylast=True)  # after -m and -k have deselected: only the runs still wanted
def pytest_collection_modifyitems(session, config, items):
    # the tests of a module that share one of its module-scoped fixtures run on one xdist
    # worker (--dist loadgroup), so the fixture is built once, not once per worker
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info else ()
        if item.get_closest_marker("xdist_group") is None and any(
                d and d[-1].scope in ("module", "class") for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
    # the tests that need a shared run last (a stable sort): while the runs are built in the
    # background, the workers run the others instead of waiting for them, the workflow runs
    # of their own first
    # (the largest groups of those first: one worker runs a group's tests one after another)
    groups = Counter(group_of(item) for item in items)

    def order(item):
        needs_run = any(f in SHARED for f in getattr(item, "fixturenames", ()))
        group = group_of(item)
        return (needs_run, -groups[group] if needs_run and group else 0,
                item.get_closest_marker("slow") is None)

    items.sort(key=order)
    if config.option.collectonly:  # nothing runs: no run to build
        return
    wanted = {SHARED[f] for item in items for f in getattr(item, "fixturenames", ())
              if f in SHARED}
    root = shared_root(config._tmp_path_factory)
    for name in sorted(wanted):
        start_in_background(name, root)


def group_of(item) -> str | None:
    """The xdist group of ``item`` (its marker ``xdist_group``), None without one."""
    mark = item.get_closest_marker("xdist_group")
    return (mark.args[0] if mark.args else mark.kwargs.get("name")) if mark else None


@pytest.fixture(scope="session")
def tiny_workflow(tmp_path_factory) -> Path:
    """The whole DAG run once on the two-participant tiny cohort; returns its directory.

    Shared by every test of the session: a test that writes into it may only add files that
    no other test reads (the Snakemake report).
    """
    return build("tiny_workflow", shared_root(tmp_path_factory))


@pytest.fixture(scope="session")
def sim3_raw(tmp_path_factory) -> Path:
    """Raw logs of a simulated three-participant cohort (seed 11); read-only."""
    return build("sim3", shared_root(tmp_path_factory)) / "results" / "sim3" / "raw"


@pytest.fixture(scope="session")
def module_host(tmp_path_factory) -> Path:
    """The tiny config's tables run a second time, as a module of a host workflow; its
    directory (tests/shared_runs.py); read-only."""
    return build("module_host", shared_root(tmp_path_factory))


@pytest.fixture(scope="session")
def raw_lab_run(tmp_path_factory) -> Path:
    """The raw cohort ``lab`` analysed to its tables (tests/shared_runs.py); read-only: copy
    it (``copy_raw_lab``) to change it."""
    return build("raw_lab", shared_root(tmp_path_factory))


def copy_raw_lab(run: Path, destination: Path) -> dict:
    """A copy at ``destination``, for a test to change, of the raw cohort ``lab`` (sim3's
    sub-01 and sub-02) analysed to its tables (``run``): ``work`` (the working
    directory), ``raw`` (its raw_dir, inside it), ``config`` and ``results``. Modification
    times are kept, so the copy is up to date: a dry run has nothing to do."""
    shutil.copytree(run, destination, symlinks=True)
    return {"work": destination, "raw": destination / "raw",
            "config": destination / "study.yaml", "results": destination / "results" / "lab"}


#: the members of the raw cohort ``lab`` in ``arrival_and_departure``: who stays, who leaves,
#: and who arrives (sim3's third participant)
STAYS, LEAVES, ARRIVES = "sub-01", "sub-02", "sub-03"


@pytest.fixture(scope="session")
def arrival_and_departure(raw_lab_run, sim3_raw, tmp_path_factory) -> dict:
    """The raw cohort ``lab`` (sub-01, sub-02 analysed to its tables) after a change of its
    members, caught by one run of its tables: sim3's sub-03 arrives (its logs and its row of
    participants.tsv) and sub-02 leaves (its logs and its row removed).

    Returns the copy (``copy_raw_lab``) with what was taken before the change:
    ``participants`` (the raw_dir's), ``per_participant_rules`` (of a forced dry run) and
    ``before`` (the modification times of the outputs of sub-01's and sub-02's
    per-participant jobs), ``up_to_date`` (a dry run had nothing to do); and after it:
    ``jobs`` (the dry run of the change) and ``left`` (the dry run after its run).

    test_incremental checks the arrival (only sub-03's jobs and the aggregates run), and
    test_never_stale the departure (no aggregate names sub-02): one run for both, as each run
    of the tables costs about 12 CPU-s. Their tests share an xdist group, so it is built once.
    """
    from test_incremental import job_participant, parse_dry_run

    lab = copy_raw_lab(raw_lab_run, tmp_path_factory.mktemp("arrival_and_departure") / "lab")
    work, raw, config = lab["work"], lab["raw"], lab["config"]

    def dry_run(*args: str) -> list[dict]:
        return parse_dry_run(snakemake(work, "tables", "--dry-run", *args,
                                       configfile=config).stdout)

    lab["participants"] = sorted(p.name for p in raw.glob("sub-*"))
    old_jobs = [j for j in dry_run("--forceall") if job_participant(j) in (STAYS, LEAVES)]
    lab["per_participant_rules"] = {j["rule"] for j in old_jobs}
    # what the per-participant jobs wrote (cohort-level jobs may also write per-participant
    # files, e.g. figures with the cohort's OSFA model: those are aggregates and may change)
    lab["before"] = {work / out: (work / out).stat().st_mtime_ns
                     for j in old_jobs for out in j["output"]}
    lab["up_to_date"] = not dry_run()
    shutil.copytree(sim3_raw / ARRIVES, raw / ARRIVES)
    shutil.rmtree(raw / LEAVES)
    write_participants_table(sim3_raw, raw, [STAYS, ARRIVES])
    lab["jobs"] = dry_run()
    snakemake(work, "tables", configfile=config)
    lab["left"] = dry_run()
    return lab


def copy_results(source: Path, destination: Path) -> None:
    """``source/results`` into ``destination/results``: the simulator's raw logs and truth as
    hard links (no rule under test writes them; 29 MB of 318 files), every other file copied
    with its modification time."""

    def copy(src, dst):
        rel = Path(src).relative_to(source / "results")
        if len(rel.parts) > 2 and rel.parts[1] in LINKED:
            try:
                os.link(src, dst)
                return dst
            except OSError:  # another file system
                pass
        return shutil.copy2(src, dst)

    shutil.copytree(source / "results", destination / "results", copy_function=copy)


def rule_alone(tiny_workflow: Path, directory: Path, rule: str, targets: list[str],
               extra_args: tuple[str, ...] = ()) -> Path:
    """Copy ``results/`` of the tiny run into ``directory``, remove ``targets`` and run only
    ``rule`` to rebuild them; returns ``directory``."""
    copy_results(tiny_workflow, directory)
    for target in targets:
        path = directory / target
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    snakemake(directory, *targets, "--allowed-rules", rule, "--rerun-triggers", "mtime",
              *extra_args)
    for target in targets:
        assert (directory / target).exists(), f"{rule} did not write {target}"
    return directory


@pytest.fixture()
def run_rule(tiny_workflow, tmp_path):
    """Run one rule alone on copies of its inputs from the tiny workflow.

    ``run_rule("analyse_participant", ["results/tiny/qc/participants/sub-01.tsv"])``
    copies ``results/`` of the tiny run into a fresh directory, removes the targets, and runs
    only that rule to rebuild them. Returns the fresh directory.
    """

    def _run(rule: str, targets: list[str], extra_args: tuple[str, ...] = ()) -> Path:
        return rule_alone(tiny_workflow, tmp_path, rule, targets, extra_args)

    return _run


@pytest.fixture(scope="module")
def run_rule_once(tiny_workflow, tmp_path_factory):
    """``run_rule`` for the tests of a module that check different outputs of one rule: the
    rule runs alone once, for every output the module names (``targets``), and each test
    reads the directory. Returns ``run(rule, targets)``; every call for a rule must name the
    same targets (a run for other targets would not be the one the test asked for)."""
    runs: dict[str, tuple[list[str], Path]] = {}

    def _run(rule: str, targets: list[str]) -> Path:
        if rule not in runs:
            runs[rule] = (list(targets), rule_alone(
                tiny_workflow, tmp_path_factory.mktemp(rule), rule, targets))
        assert runs[rule][0] == list(targets), f"{rule}: run for {runs[rule][0]}"
        return runs[rule][1]

    return _run
