"""Provenance of the page (standard library only, so that the Snakemake process can import
:func:`config_digest` without the numeric stack): digests, versions, the date."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import re
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

#: Python distributions whose versions are listed under provenance.
VERSIONED = ("numpy", "scipy", "pandas", "statsmodels", "matplotlib", "seaborn", "jinja2",
             "snakemake")


DISTRIBUTION = "bdft-repro"


def file_digest(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes (the lock file of the software, shown under provenance)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def config_digest(config: dict) -> str:
    """sha256 of the canonical JSON of the config (sorted keys, compact separators)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str,
                      ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def software_versions(distribution: str = DISTRIBUTION) -> dict[str, str]:
    """Versions of python, of ``distribution`` (shown as ``bdft``, from its installed metadata,
    i.e. pyproject's version) and of every dependency it declares (pyproject
    ``dependencies``: numpy, scipy, pandas, statsmodels, matplotlib, seaborn, jinja2, ...)."""
    import platform

    out = {"python": platform.python_version()}
    try:
        out["bdft"] = metadata.version(distribution)
        requires = metadata.requires(distribution) or []
    except metadata.PackageNotFoundError:
        out["bdft"], requires = "not installed", []
    names = {re.split(r"[\s<>=!~;\[(]", r, maxsplit=1)[0] for r in requires if "extra ==" not in r}
    for name in sorted(names | set(VERSIONED), key=str.lower):
        try:
            out[name.lower()] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name.lower()] = "not installed"
    return out


def report_date(environ: dict | None = None, inputs: Iterable[str | os.PathLike] = ()) -> str:
    """Generation date (UTC): SOURCE_DATE_EPOCH when set (reproducible-builds.org), else the
    modification time of the newest of ``inputs`` (files, or directories: their newest file),
    else now.

    The date is the only part of the page that depends on when it was made; with either of the
    first two the page is byte-identical for the same inputs.
    """
    environ = os.environ if environ is None else environ
    epoch = environ.get("SOURCE_DATE_EPOCH")
    if epoch:
        moment = _dt.datetime.fromtimestamp(int(epoch), tz=_dt.UTC)
    else:
        newest = newest_mtime(inputs)
        moment = (_dt.datetime.fromtimestamp(newest, tz=_dt.UTC) if newest is not None
                  else _dt.datetime.now(tz=_dt.UTC))
    return moment.strftime("%Y-%m-%d %H:%M UTC")


def newest_mtime(paths: Iterable[str | os.PathLike]) -> float | None:
    """The newest modification time of ``paths`` (a directory: of the files below it)."""
    times = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            times += [f.stat().st_mtime for f in p.rglob("*") if f.is_file()]
        elif p.exists():
            times.append(p.stat().st_mtime)
    return max(times) if times else None


def git_commit(directory: str | os.PathLike, timeout: float = 20) -> str:
    """The git commit of the checkout ``directory`` (the workflow's own tree), with a note when
    tracked files have uncommitted changes; '' when it is not a git checkout, git is not
    installed or does not answer within ``timeout`` seconds (the page then says "unknown").

    Read by the report job (workflow/scripts/html_report.py), not when Snakemake parses the
    workflow: a dry run or a job that does not show it never runs git.
    """
    import subprocess

    def git(*args):
        return subprocess.run(["git", "-C", str(directory), *args], capture_output=True,
                              text=True, timeout=timeout)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return ""
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
