"""Shared fixtures: the tiny two-participant workflow run and a runner for one rule alone."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TINY_CONFIG = REPO / "tests" / "config" / "tiny.yaml"
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def snakemake(workdir: Path, *args: str, configfile: Path = TINY_CONFIG, check: bool = True,
              cores: int = 2) -> subprocess.CompletedProcess:
    """Run snakemake on the repository's Snakefile in ``workdir``; return the finished process."""
    cmd = [
        SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
        "--configfile", str(configfile), "--cores", str(cores), "--nolock",
        *args,
    ]
    # SOURCE_DATE_EPOCH fixes the one date in the report, so two runs give identical bytes.
    env = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg", SOURCE_DATE_EPOCH="1700000000")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"snakemake failed ({proc.returncode}): {' '.join(args)}\n"
            f"--- stdout ---\n{proc.stdout[-6000:]}\n--- stderr ---\n{proc.stderr[-12000:]}"
        )
    return proc


@pytest.fixture(scope="session")
def tiny_workflow(tmp_path_factory) -> Path:
    """The whole DAG run once on the two-participant tiny cohort; returns its directory."""
    workdir = tmp_path_factory.mktemp("tiny_workflow")
    snakemake(workdir)
    return workdir


@pytest.fixture()
def run_rule(tiny_workflow, tmp_path):
    """Run one rule alone on copies of its inputs from the tiny workflow.

    ``run_rule("analyse_participant", ["results/tiny/qc/participants/sub-01.tsv"])``
    copies ``results/`` of the tiny run into a fresh directory, removes the targets, and runs
    only that rule to rebuild them. Returns the fresh directory.
    """

    def _run(rule: str, targets: list[str], extra_args: tuple[str, ...] = ()) -> Path:
        shutil.copytree(tiny_workflow / "results", tmp_path / "results", copy_function=shutil.copy2)
        for target in targets:
            path = tmp_path / target
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
        snakemake(tmp_path, *targets, "--allowed-rules", rule, "--rerun-triggers", "mtime",
                  *extra_args)
        for target in targets:
            assert (tmp_path / target).exists(), f"{rule} did not write {target}"
        return tmp_path

    return _run
