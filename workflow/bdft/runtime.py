"""Glue between Snakemake's ``script:`` directive and the package: logging and settings."""

from __future__ import annotations

import logging
import sys
from contextlib import contextmanager


@contextmanager
def rule_logging(snakemake, name: str | None = None):
    """Log to the rule's ``log:`` file; on an error, log it and re-raise it for the console.

    Usage in a script::

        with rule_logging(snakemake) as log:
            log.info("...")
    """
    logger = logging.getLogger(name or snakemake.rule)
    logger.setLevel(logging.INFO)
    logger.handlers.clear()
    logger.propagate = False
    if len(snakemake.log):
        handler = logging.FileHandler(snakemake.log[0], mode="w")
    else:
        handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger.addHandler(handler)
    try:
        yield logger
    except Exception as exc:
        logger.error("%s: %s", type(exc).__name__, exc)
        # Snakemake prints this message on the console together with the rule name.
        raise
    finally:
        handler.close()
        logger.removeHandler(handler)
