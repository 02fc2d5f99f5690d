"""Glue between Snakemake and the package: the logging of a rule's job.

Every rule of the workflow is a ``script:`` rule; its script runs in a Python process of its
own and logs through :func:`rule_logging` to the rule's ``log:`` file.
"""

from __future__ import annotations

import logging
import sys
from contextlib import contextmanager


@contextmanager
def job_logging(log_path: str | None, name: str):
    """Log to ``log_path`` (a rule's ``log:`` file; stderr when None) under the logger ``name``.

    An exception leaving the block is logged with its traceback, so that the job's log says
    where it failed, and re-raised: the script then exits non-zero and Python prints the same
    traceback on the console, where Snakemake names the failed job and its log.
    """
    logger = logging.getLogger(name)
    logger.setLevel(logging.INFO)
    logger.handlers.clear()
    logger.propagate = False
    handler = logging.FileHandler(log_path, mode="w") if log_path else logging.StreamHandler(
        sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger.addHandler(handler)
    try:
        yield logger
    except Exception:
        logger.exception("the job failed")
        raise
    finally:
        handler.close()
        logger.removeHandler(handler)


def rule_logging(snakemake, name: str | None = None):
    """:func:`job_logging` for a ``script:`` rule: its ``log:`` file, the rule's name.

    Usage in a script::

        with rule_logging(snakemake) as log:
            log.info("...")
    """
    return job_logging(snakemake.log[0] if len(snakemake.log) else None, name or snakemake.rule)


#: The tables of the identification (rule identify_batch), one file of each kind per batch.
IDENTIFICATION_KINDS = ("frf", "fits", "diagnostics")


def participant_files(paths, kind: str) -> list[str]:
    """The files of the ``kind`` of per-participant result (index, evaluation, frf, fits,
    diagnostics) that a cohort-level rule declared as its inputs, in their order: one per
    participant or one per batch of participants (each table with a participant_id column,
    each batch archive with its participants). Every such file is a declared output of the
    job that writes it; a directory is refused (nothing may hide in one)."""
    import os

    files = [str(p) for p in paths]
    folders = [f for f in files if os.path.isdir(f)]
    if folders:
        raise ValueError(f"{folders[0]}: a directory where {kind} files were expected")
    return files


def clear_folder(folder) -> None:
    """Remove ``folder`` and everything in it (a folder that one job writes whole, e.g. a
    simulated cohort's raw/): no file of an earlier run that this run does not write again
    (a run of another design, a participant dropped) is left beside the new ones."""
    import shutil
    from pathlib import Path

    if Path(folder).is_dir():
        shutil.rmtree(folder)


def check_declared(folder, declared) -> None:
    """Every file under ``folder`` is one of ``declared`` (a job's outputs): a file that the
    job wrote but did not declare would be invisible to Snakemake (never rerun when deleted,
    never removed on a failure). Raises ValueError naming the first such files."""
    from pathlib import Path

    wanted = {Path(p).resolve() for p in declared}
    extra = sorted(str(p) for p in Path(folder).rglob("*") if p.is_file()
                   and p.resolve() not in wanted)
    if extra:
        raise ValueError(f"{folder}: {len(extra)} file(s) written that the rule does not declare "
                         f"as outputs, e.g. {', '.join(extra[:3])}")


def place_file(source, target) -> None:
    """``source`` at ``target`` (directories made): a hard link where the file system allows
    one (no bytes copied), else a copy."""
    import os
    import shutil
    from pathlib import Path

    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists():
        target.unlink()
    try:
        os.link(source, target)
    except OSError:
        shutil.copyfile(source, target)
