"""Workflow runs that many tests read, built once per test session and shared by every xdist
worker.

A shared run lives in the directory all workers of a session share (the parent of each
worker's base temp). The first worker whose tests need a run starts building it in the
background as soon as its tests are collected, so the other tests of both workers keep the
cores busy meanwhile; a test that needs the run waits for it under a file lock. A run that
failed fails every test that needs it with the same message, instead of being built again.

Run as a program (``python shared_runs.py NAME ROOT``) it builds one run under ``ROOT``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from filelock import FileLock

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
TINY_CONFIG = TESTS / "config" / "tiny.yaml"
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
ENV = {"PYTHONHASHSEED": "0", "MPLBACKEND": "Agg", "SOURCE_DATE_EPOCH": "1700000000"}

# the simulated cohort of three participants that the incremental and batching tests grow a
# raw cohort from (seed 11, only the simulation rule)
SIM3_CONFIG = {"cohorts": {"sim3": {"simulate": {"seed": 11, "n_participants": 3}}},
               "run_cohorts": ["sim3"]}


def snakemake(workdir: Path, *args: str, configfile: Path = TINY_CONFIG, check: bool = True,
              cores: int = 2) -> subprocess.CompletedProcess:
    """Run snakemake on the repository's Snakefile in ``workdir``; return the finished process."""
    cmd = [
        SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
        "--configfile", str(configfile), "--cores", str(cores), "--nolock",
        *args,
    ]
    return run_snakemake(cmd, check=check)


def snakemake_in_process(args: list[str], cwd: Path | None = None, environ: dict | None = None,
                         unset: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """``snakemake ARGS`` (in ``cwd``) by Snakemake's own command-line entry point, in this
    process: the same arguments, output and exit status as the command, without a Python
    start and Snakemake's imports (about 1.5 CPU-s) for every call. The jobs still run in
    processes of their own, with the tests' environment (updated by ``environ``, without the
    variables ``unset``); the working directory and the environment are restored
    afterwards."""
    from dry_runs import cache_snakefile_parsing
    from snakemake.cli import main

    # each Snakefile is translated to Python once per process (a third of a dry run's time)
    cache_snakefile_parsing()
    return command_in_process("snakemake", main, args, cwd=cwd,
                              environ={**ENV, **(environ or {})}, unset=unset)


def bdft(*args) -> subprocess.CompletedProcess:
    """The command ``bdft ARGS``: by its entry point (``bdft.cli.main``) in this process, the
    command's output and exit status without a Python start and the package's imports (about
    1.5 CPU-s) for every call; a process of its own if BDFT_TESTS_SUBPROCESS is set."""
    args = [str(a) for a in args]
    if os.environ.get("BDFT_TESTS_SUBPROCESS"):
        return subprocess.run([str(Path(sys.executable).with_name("bdft")), *args],
                              capture_output=True, text=True)
    from bdft import cli

    return command_in_process("bdft", cli.main, args)


def command_in_process(name: str, main, args: list[str], cwd: Path | None = None,
                       environ: dict | None = None, unset: tuple[str, ...] = ()
                       ) -> subprocess.CompletedProcess:
    """``main(args)``, a command's entry point, in this process as the command ``name``
    would run: its exit status (the value returned or the ``SystemExit`` raised) and what it
    wrote to stdout and stderr, taken at the file-descriptor level so that the output of the
    processes it starts is there too. The working directory and the environment (updated by
    ``environ``, then without ``unset``) are restored afterwards."""
    import contextlib
    import tempfile

    saved_cwd, saved_env = os.getcwd(), dict(os.environ)
    saved_fds = os.dup(1), os.dup(2)
    code = 0
    with tempfile.TemporaryDirectory() as folder:
        # the started processes write to the inherited descriptors 1 and 2, the command to
        # sys.stdout and sys.stderr: both go to the same two files, in append mode, as they
        # would in a process
        paths = Path(folder) / "stdout", Path(folder) / "stderr"
        streams = [open(path, "a", buffering=1) for path in paths]  # noqa: SIM115
        try:
            os.environ.update(environ or {})
            for variable in unset:
                os.environ.pop(variable, None)
            if cwd is not None:
                os.chdir(cwd)
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(streams[0].fileno(), 1)
            os.dup2(streams[1].fileno(), 2)
            with contextlib.redirect_stdout(streams[0]), contextlib.redirect_stderr(streams[1]):
                try:
                    code = main(list(args)) or 0
                except SystemExit as exit_:
                    code = (exit_.code if isinstance(exit_.code, int)
                            else int(exit_.code is not None))
        finally:
            for stream in streams:
                stream.flush()
            os.dup2(saved_fds[0], 1)
            os.dup2(saved_fds[1], 2)
            for fd in saved_fds:
                os.close(fd)
            for stream in streams:
                stream.close()
            os.chdir(saved_cwd)
            os.environ.clear()
            os.environ.update(saved_env)
        stdout, stderr = (path.read_text(errors="replace") for path in paths)
    return subprocess.CompletedProcess([name, *args], code, stdout, stderr)


def run_snakemake(cmd: list[str], cwd: Path | None = None,
                  check: bool = True) -> subprocess.CompletedProcess:
    """Run the snakemake command ``cmd`` (in ``cwd``) with the tests' environment; with
    ``check``, a failure raises with the end of its output. Returns the finished process.

    ``cmd`` runs in this process (``snakemake_in_process``) unless BDFT_TESTS_SUBPROCESS is
    set."""
    # SOURCE_DATE_EPOCH fixes the one date in the report, so two runs give identical bytes.
    if cmd[0] == SNAKEMAKE and not os.environ.get("BDFT_TESTS_SUBPROCESS"):
        proc = snakemake_in_process(cmd[1:], cwd=cwd)
    else:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd,
                              env=dict(os.environ, **ENV))
    if check and proc.returncode != 0:
        raise AssertionError(
            f"snakemake failed ({proc.returncode}): {' '.join(cmd[1:])}\n"
            f"--- stdout ---\n{proc.stdout[-6000:]}\n--- stderr ---\n{proc.stderr[-12000:]}"
        )
    return proc


def _build_tiny(path: Path) -> None:
    snakemake(path)


def _build_sim3(path: Path) -> None:
    import yaml

    config = path / "sim3.yaml"
    config.write_text(yaml.safe_dump(SIM3_CONFIG))
    snakemake(path, "results/sim3/truth/simulation.json", configfile=config)


def _build_module_host(path: Path) -> None:
    """The tiny config run a second time, as a module of a host workflow (``use rule * from
    bdft as bdft_*``), its tables only (the module's ``tables`` target): the module test reads
    it, and the byte-identity test compares its tables with the first run's."""
    import yaml

    (path / "config.yaml").write_text(yaml.safe_dump({"bdft": yaml.safe_load(
        TINY_CONFIG.read_text())}))
    (path / "Snakefile").write_text(
        'configfile: "config.yaml"\n\n\n'
        "module bdft:\n"
        f'    snakefile:\n        "{REPO / "Snakefile"}"\n'
        '    config:\n        config["bdft"]\n\n\n'
        "use rule * from bdft as bdft_*\n\n\n"
        "rule all:\n    input:\n        rules.bdft_all.input,\n    default_target: True\n")
    run_snakemake([SNAKEMAKE, "--cores", "2", "--nolock", "bdft_tables"], cwd=path)


# the raw cohort the never-stale and incremental tests change: sim3's first two participants,
# analysed to their tables. Its raw_dir is relative to the working directory, so a copy of the
# whole directory (modification times kept) is up to date where it lands.
RAW_LAB_PARTICIPANTS = ("sub-01", "sub-02")


def write_participants_table(source: Path, dest: Path, keep) -> None:
    """``dest/participants.tsv``: the rows of ``source/participants.tsv`` of the participants
    ``keep`` (every cell as written)."""
    import pandas as pd

    table = pd.read_csv(source / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    table[table["participant_id"].isin(list(keep))].to_csv(dest / "participants.tsv", sep="\t",
                                                            index=False)


def _build_raw_lab(path: Path) -> None:
    import shutil

    import yaml

    sim = build("sim3", path.parent) / "results" / "sim3" / "raw"
    raw = path / "raw"
    raw.mkdir()
    for participant in RAW_LAB_PARTICIPANTS:
        shutil.copytree(sim / participant, raw / participant)
    write_participants_table(sim, raw, RAW_LAB_PARTICIPANTS)
    settings = yaml.safe_load(TINY_CONFIG.read_text())
    settings.update({"cohorts": {"lab": {"raw_dir": "raw"}}, "run_cohorts": ["lab"]})
    (path / "study.yaml").write_text(yaml.safe_dump(settings))
    snakemake(path, "tables", configfile=path / "study.yaml")


BUILDS = {"tiny_workflow": _build_tiny, "sim3": _build_sim3,
          "module_host": _build_module_host, "raw_lab": _build_raw_lab}


def build(name: str, root: Path) -> Path:
    """The shared run ``name`` under ``root``: built now unless it is built or failed."""
    path, done, failed = root / name, root / f"{name}.done", root / f"{name}.failed"
    with FileLock(str(root / f"{name}.lock")):
        if failed.exists():
            raise AssertionError(f"the shared run {name} failed:\n{failed.read_text()}")
        if not done.exists():
            path.mkdir(parents=True, exist_ok=True)
            try:
                BUILDS[name](path)
            except BaseException as error:
                failed.write_text(str(error))
                raise
            done.touch()
    return path


def start_in_background(name: str, root: Path) -> None:
    """Start building ``name`` in a process of its own, once per session (whoever asks first)."""
    started = root / f"{name}.started"
    with FileLock(str(root / f"{name}.start.lock")):
        if started.exists():
            return
        started.touch()
    log = open(root / f"{name}.background.log", "w")  # noqa: SIM115 (the child owns it)
    subprocess.Popen([sys.executable, str(Path(__file__)), name, str(root)], stdout=log,
                     stderr=subprocess.STDOUT, env=dict(os.environ, **ENV),
                     start_new_session=True)


if __name__ == "__main__":
    build(sys.argv[1], Path(sys.argv[2]))
