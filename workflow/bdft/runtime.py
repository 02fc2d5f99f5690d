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


#: The files of one participant's analysis (rules analyse_participant and analyse_batch), as
#: paths relative to ``results/<cohort>/`` (and to a batch directory) with {participant}; the
#: Bode plots add ``identification/figures/bode/<condition>/{participant}.png``. The
#: identification's tables (frf, fits, diagnostics) are in the directory of the participant's
#: identification batch (rule identify_batch, ``identification/batches/<batch>/``), under the
#: file names given here.
PARTICIPANT_FILES = {
    "index": "qc/participants/{participant}.tsv",
    "evaluation": "qc/participants/{participant}_evaluation.npz",
    "frf": "identification/participants/{participant}_frf.tsv",
    "fits": "identification/participants/{participant}_fits.tsv",
    "diagnostics": "identification/participants/{participant}_diagnostics.tsv",
}
IDENTIFICATION_KINDS = ("frf", "fits", "diagnostics")


def participant_paths(root, participant: str, conditions) -> dict[str, str]:
    """Where one participant's analysis writes below ``root`` (``results/<cohort>`` or a batch
    directory): :data:`PARTICIPANT_FILES` (without the identification's tables) and
    ``bode_<condition>`` for every condition."""
    import os

    paths = {k: os.path.join(root, v.format(participant=participant))
             for k, v in PARTICIPANT_FILES.items() if k not in IDENTIFICATION_KINDS}
    for c in conditions:
        paths[f"bode_{c}"] = os.path.join(root, "identification", "figures", "bode", c,
                                          f"{participant}.png")
    return paths


def participant_files(paths, kind: str) -> list[str]:
    """One file per participant of a cohort-level rule's input ``paths``: the files themselves,
    or, for a batch directory (rule analyse_batch of a batched cohort, or rule identify_batch,
    whose directory holds the tables themselves), the ``kind`` file (a key of
    :data:`PARTICIPANT_FILES`) of every participant in each batch directory, in the order of
    the batches and, within a batch, of the participant numbers."""
    import os
    import re

    pattern = PARTICIPANT_FILES[kind]
    head, tail = pattern.split("{participant}")
    name = re.compile(re.escape(os.path.basename(head)) + r"(sub-[A-Za-z0-9]+)" + re.escape(tail)
                      + "$")

    def number_order(participant):
        return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", participant)]

    files = []
    for path in map(str, paths):
        if not os.path.isdir(path):
            files.append(path)
            continue
        folder = os.path.join(path, os.path.dirname(head))
        if not os.path.isdir(folder):  # an identification batch: its tables at the top
            folder = path
        found = {m.group(1): os.path.join(folder, f) for f in sorted(os.listdir(folder))
                 if (m := name.match(f))}
        files += [found[p] for p in sorted(found, key=number_order)]
    return files
