"""Glue between Snakemake and the package: a job's logging, worker processes for in-process jobs."""

from __future__ import annotations

import importlib
import logging
import multiprocessing
import resource
import sys
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager


@contextmanager
def job_logging(log_path: str | None, name: str):
    """Log to ``log_path`` (a rule's ``log:`` file; stderr when None) under the logger ``name``;
    on an error, log it and re-raise it for the console.

    ``name`` must be unique among jobs that run at the same time: the in-process jobs of
    :mod:`bdft.jobs` run in threads of one Snakemake process and must not share a handler.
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
        # a job in a worker process has no benchmark file of its own (Snakemake's would measure
        # the Snakemake process): the peak memory of the process so far bounds the job's
        logger.info("peak memory of this process so far: %.0f MB", peak_rss_mb())
    except Exception as exc:
        logger.error("%s: %s", type(exc).__name__, exc)
        # Snakemake prints this message on the console together with the rule name.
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


# --- worker processes for the in-process jobs -------------------------------------------------

_POOL = None
_POOL_LOCK = threading.Lock()
PRELOAD = ("bdft.jobs", "scipy.optimize")
"""Modules the worker processes import once, before their first job (in the fork server, so
every worker starts with them)."""


def _worker_pool(max_workers: int) -> ProcessPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            # forkserver: workers are forked from a clean server process that has imported
            # PRELOAD, not from the multi-threaded Snakemake process (forking that is unsafe)
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(list(PRELOAD))
            _POOL = ProcessPoolExecutor(max_workers=max_workers, mp_context=context)
        return _POOL


def _ready() -> bool:
    return True


def _preload() -> None:
    for module in PRELOAD:
        importlib.import_module(module)


def start_workers(max_workers: int) -> None:
    """Fork the ``max_workers`` worker processes now; each then imports PRELOAD (about a second)
    while this process goes on (Snakemake building its DAG).

    Only while this process has a single thread (Snakemake parsing the Snakefile): forking a
    multi-threaded process can leave a child with a lock that no thread will release. With the
    fork start method the pool creates all its workers at the first submission, here; a pool
    created later (:func:`_worker_pool`) uses a fork server instead.
    """
    global _POOL
    if threading.active_count() != 1:
        return
    with _POOL_LOCK:
        if _POOL is None:
            context = multiprocessing.get_context("fork")
            _POOL = ProcessPoolExecutor(max_workers=max_workers, mp_context=context,
                                        initializer=_preload)
            _POOL.submit(_ready)


def call_job(name: str, *args, **kwargs):
    """Run the job ``bdft.jobs.<name>(*args, **kwargs)`` (imported here, not by the caller:
    the Snakemake process never imports the numeric stack)."""
    from bdft import jobs

    return getattr(jobs, name)(*args, **kwargs)


def run_in_worker(function, *args, max_workers: int = 1, **kwargs):
    """Run ``function(*args, **kwargs)`` in one of ``max_workers`` long-lived worker processes.

    The in-process jobs of :mod:`bdft.jobs` are called from Snakemake's job threads, which share
    one interpreter lock: run there, two jobs would not use two cores. Handing each call to a
    pool of worker processes (started once per Snakemake run, the package imported once per
    worker) keeps both the cores and the saving of start-up time. Exceptions of ``function``
    are raised here; if a worker dies, the pool is replaced for later jobs.
    """
    pool = _worker_pool(max_workers)
    try:
        return pool.submit(function, *args, **kwargs).result()
    except BrokenProcessPool:
        global _POOL
        with _POOL_LOCK:
            if _POOL is pool:
                _POOL = None
        raise


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux: ru_maxrss is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# --- scripts run in the worker processes ------------------------------------------------------


class NamedList(list):
    """A list with named entries, as Snakemake's ``snakemake.input`` and the like: ``x[0]``,
    ``x.name`` and ``x["name"]``."""

    def __init__(self, items=(), named=None):
        super().__init__(items)
        self._named = dict(named or {})

    def __getattr__(self, name):
        named = self.__dict__.get("_named", {})
        if name in named:
            return named[name]
        raise AttributeError(name)

    def __getitem__(self, key):
        if isinstance(key, str):
            return self._named[key]
        return super().__getitem__(key)

    def keys(self):
        return self._named.keys()

    def items(self):
        return self._named.items()


class ScriptJob:
    """The ``snakemake`` object a ``script:`` sees, rebuilt from plain values in a worker."""

    def __init__(self, job: dict):
        for key in ("input", "output", "params", "wildcards", "log", "resources"):
            value = job.get(key) or {"items": [], "named": {}}
            setattr(self, key, NamedList(value["items"], value["named"]))
        self.config = job.get("config", {})
        self.rule = job.get("rule", "")
        self.threads = job.get("threads", 1)


def _fresh_matplotlib() -> None:
    """Default style and no open figures before a script (an earlier script in the same worker
    may have changed either)."""
    if "matplotlib" in sys.modules:
        import matplotlib
        import matplotlib.pyplot as plt

        plt.close("all")
        matplotlib.rcdefaults()


def run_script(path: str, job: dict) -> None:
    """Run a rule's script (``workflow/scripts/<name>.py``, unchanged: it reads the usual
    ``snakemake`` object) with ``snakemake`` rebuilt from ``job``: the rule's input, output,
    params, wildcards and log as plain values, its config and name."""
    import os
    import runpy

    os.environ.setdefault("MPLBACKEND", "Agg")
    _fresh_matplotlib()
    runpy.run_path(path, init_globals={"snakemake": ScriptJob(job)}, run_name="__main__")
    logging.getLogger(job.get("rule", "")).handlers.clear()
