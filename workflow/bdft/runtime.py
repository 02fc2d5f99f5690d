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
