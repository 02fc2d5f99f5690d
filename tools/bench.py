"""`make bench`: how fast the workflow is on this machine.

`make bench` (``--readme``) writes the README's Speed table: a cold `snakemake` of the default
cohort in a fresh directory (its wall time), the CPU time of its jobs from their benchmark files
(the sum, simulate_cohort's, the median of analyse_participant's) and, when given, the time of
`make test` (``--make-test-s``), stamped with the commit and the machine, between the README's
``<!-- bench:start -->`` and ``<!-- bench:end -->``.

Without ``--readme`` it measures, each in a fresh directory (nothing is reused from results/ of
the repository):

  a  cold `make all` without the install: the default workflow (simulation of the 18-participant
     cohort, the whole DAG) plus the Snakemake report, as the Makefile runs them;
  f  reading the 18 participants' raw logs once (pandas.read_csv of every _beh.tsv.gz);
  b  analysis only: the raw logs of (a) as a raw_dir cohort, every result table, no figures or
     report (the tables of final_targets() in workflow/rules/common.smk);
  c  one participant's between-session identification with `bdft identify RAW_DIR sub-01`;
  d  the incremental rerun after adding a participant to the cohort analysed in (b) (its logs
     and its participants.tsv row), against a full run of the enlarged cohort from scratch,
     and whether both wrote the same tables;
  g  identification of every run of an independent simulated cohort (18 participants, and the
     largest scaling size up to 90) by the workflow (its identification stage: the
     identify_batch jobs, which check each identification log as the validation does, fit the
     runs of ten participant numbers in one batch and run the plausibility checks; the cohort
     check done before; wall time of the whole `snakemake` command) against a plain script
     that loops over the runs, reads each log, computes the FRF and calls bdft.fit.fit_frf
     once per run (the `plain-identification` subcommand of this file); each side three
     times, alternating, and the medians compared;
  i  importing and validating (issue 12), on its own simulated cohort of 18 participants:
     reading every contract log once (pandas) against `bdft validate RAW_DIR` (wall time of the
     command, and of bdft.io.judge_cohort in this process: the limit is 1.5x the read); the
     cohort exported as a lab would (tests/lab_export.py: touch events, 250 Hz motion log in g,
     CSV/.mat v5/.mat v7.3/Parquet), reading every source file once against `bdft import`;
  e  scaling: the default workflow on simulated cohorts of 18, 90 and 180 participants: wall
     time, and per rule the jobs, their summed and longest wall time (.snakemake/metadata) and
     their peak memory (max_rss of the rules' `benchmark:` files).

Writes results/bench/bench.tsv (one row per measurement), results/bench/rules.tsv (per rule and
cohort size), results/bench/scaling.png (``--scaling-png``) and results/bench/bench.md (the
Markdown table), and prints the Markdown table at the end.

    python tools/bench.py --readme --make-test-s 280   # the README's Speed table (make bench)
    python tools/bench.py            # everything (about 15 min on 2 cores)
    python tools/bench.py --only e --scaling-png docs/bench_scaling.png   # the docs' figure
    python tools/bench.py --quick    # scaling on 18 participants only
    python tools/bench.py --sizes 18 36 --keep --workdir /tmp/bench
    python tools/bench.py --quick --only adg --against 7a9b0cc   # back to back
    python tools/bench.py --only i   # import and validate only (about 10 min)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SNAKEMAKE = str(BIN / "snakemake")
BDFT = str(BIN / "bdft")
DEFAULT_CONFIG = REPO / "config.yaml"
OUT = REPO / "results" / "bench"
README = REPO / "README.md"
#: the README's Speed table lies between these lines (written by :func:`write_readme_table`)
BENCH_START, BENCH_END = "<!-- bench:start -->", "<!-- bench:end -->"
ENV = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg")
SKIP_TABLE = re.compile(r"(^|/)(benchmarks|logs)/")
#: runs of each side of (g), whose medians are compared
G_REPEATS = 3


# --- running things -------------------------------------------------------------------------

class Timed:
    """Wall time [s], CPU time [s] (user + system of the whole process tree) and peak resident
    memory [MB] of one finished command. The CPU time hardly depends on what else the machine
    is doing; the wall time does."""

    def __init__(self, seconds: float, max_rss_mb: float, stdout: str, cpu_s: float = float("nan")):
        self.seconds, self.max_rss_mb, self.stdout, self.cpu_s = seconds, max_rss_mb, stdout, cpu_s


def run(cmd: list[str], log: Path, cwd: Path | None = None) -> Timed:
    """Run ``cmd``, output to ``log``; wall time and the peak RSS of its largest process.

    os.wait4 reports the command's rusage including its waited-for descendants, so ru_maxrss
    is the largest resident set of any process in its tree (KiB on Linux).
    """
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=cwd, env=ENV, stdout=out, stderr=subprocess.STDOUT,
                                text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
    text = log.read_text()
    if proc.returncode != 0:
        sys.exit(f"bench: command failed ({proc.returncode}): {' '.join(cmd)}\n"
                 f"{text[-4000:]}\n(full log: {log})")
    return Timed(seconds, usage.ru_maxrss / 1024, text, usage.ru_utime + usage.ru_stime)


def snakemake(workdir: Path, config: Path, *targets: str, extra: tuple[str, ...] = (),
              cores: int = 2, name: str = "run") -> Timed:
    cmd = [SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
           "--configfile", str(config),
           "--cores", str(cores), "--nolock", *extra, *targets]
    return run(cmd, workdir / "bench-logs" / f"{name}.log")


def write_config(path: Path, cohorts: dict) -> Path:
    """The default config with other cohorts."""
    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["cohorts"] = cohorts
    cfg["run_cohorts"] = list(cohorts)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def default_cohort() -> tuple[str, dict]:
    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    name = (cfg.get("run_cohorts") or list(cfg["cohorts"]))[0]
    return name, cfg["cohorts"][name]["simulate"]


def analysis_config() -> dict:
    """The config sections the simulator needs, with the schema's defaults filled in."""
    from snakemake.utils import validate

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    validate(cfg, str(REPO / "workflow/schemas/config.schema.json"))
    return {k: cfg[k] for k in ("signals", "conditions", "sessions", "step")}


def simulate(raw: Path, truth: Path, n: int, seed: int) -> float:
    """A simulated cohort written straight by bdft.simulate (no workflow); seconds taken."""
    from bdft.simulate import simulate_cohort

    start = time.perf_counter()
    simulate_cohort({"seed": seed, "n_participants": n}, raw, truth, analysis_config())
    return time.perf_counter() - start


def table_targets(cohort: str, evaluation: bool = True) -> list[str]:
    """The result tables of final_targets() (common.smk), without the report and figures."""
    base = f"results/{cohort}"
    tables = [f"{base}/qc/run_index.tsv"] + [
        f"{base}/identification/{t}.tsv"
        for t in ("run_parameters", "model_vaf", "models", "relative_spread")]
    if evaluation:
        tables += [f"{base}/cancellation/{t}.tsv"
                   for t in ("pursuit", "step_endpoints", "gain_sweep")]
    return tables + [f"{base}/stats/hypotheses.tsv"]


def result_tables(workdir: Path, cohort: str) -> dict[str, bytes]:
    root = workdir / "results" / cohort
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*.tsv"))
            if not SKIP_TABLE.search(str(p.relative_to(root)))}


def jobs_run(log: str) -> int:
    """Jobs a Snakemake run scheduled (its 'Job stats' total, without the target rule all)."""
    m = re.search(r"^total\s+(\d+)$", log, re.MULTILINE)
    return int(m.group(1)) - 1 if m else 0


def participants_of(raw: Path) -> list[str]:
    return sorted(p.name for p in raw.glob("sub-*") if p.is_dir())


def copy_cohort(source: Path, dest: Path, keep: list[str]) -> None:
    dest.mkdir(parents=True)
    for p in keep:
        shutil.copytree(source / p, dest / p)
    add_rows(source, dest, keep)


def add_rows(source: Path, dest: Path, keep: list[str]) -> None:
    table = pd.read_csv(source / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    table[table["participant_id"].isin(keep)].to_csv(dest / "participants.tsv", sep="\t",
                                                      index=False)


# --- per-job figures -------------------------------------------------------------------------

def benchmark_patterns() -> list[tuple[str, re.Pattern]]:
    """(rule, regex of its benchmark path) from the `benchmark:` directives of the rules."""
    patterns = []
    for smk in sorted((REPO / "workflow/rules").glob("*.smk")):
        rule = None
        lines = smk.read_text().splitlines()
        for i, line in enumerate(lines):
            m = re.match(r"^(?:rule|checkpoint) (\w+):", line)
            if m:
                rule = m.group(1)
            elif rule and line.strip() == "benchmark:" and i + 1 < len(lines):
                m = re.match(r"""\s*(?:\w+\()?["']([^"']+)["']""", lines[i + 1])
                if m:
                    parts = re.split(r"(\{[^}]+\})", m.group(1))
                    regex = "".join("[^/]+" if p.startswith("{") else re.escape(p)
                                    for p in parts)
                    patterns.append((rule, re.compile(regex + "$")))
    return patterns


def job_table(workdir: Path) -> pd.DataFrame:
    """One row per job of the runs in ``workdir``: rule, wall time, and max_rss if benchmarked."""
    jobs = {}
    for f in (workdir / ".snakemake" / "metadata").glob("*"):
        try:
            meta = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        if meta.get("starttime") is None or meta.get("endtime") is None:
            continue
        # one record per output file; the outputs of one job share its job_hash
        job = jobs.setdefault((meta["rule"], meta.get("job_hash")),
                              {"rule": meta["rule"], "start": meta["starttime"],
                               "end": meta["endtime"]})
        job["start"] = min(job["start"], meta["starttime"])
        job["end"] = max(job["end"], meta["endtime"])
    table = pd.DataFrame(list(jobs.values()), columns=["rule", "start", "end"])
    table["seconds"] = table["end"] - table["start"]
    rss = []
    patterns = benchmark_patterns()
    for f in workdir.rglob("*.tsv"):
        rel = str(f.relative_to(workdir))
        if "benchmarks" not in rel:
            continue
        rule = next((r for r, rx in patterns if rx.match(rel)), None)
        if rule is None:
            continue
        bench = pd.read_csv(f, sep="\t")
        rss.append({"rule": rule, "max_rss_mb": pd.to_numeric(bench["max_rss"],
                                                              errors="coerce").max()})
    rss = pd.DataFrame(rss, columns=["rule", "max_rss_mb"])
    per_rule = table.groupby("rule").agg(jobs=("seconds", "size"),
                                         total_s=("seconds", "sum"),
                                         max_s=("seconds", "max"))
    per_rule["max_rss_mb"] = rss.groupby("rule")["max_rss_mb"].max()
    per_rule["benchmarked_jobs"] = rss.groupby("rule").size()
    return per_rule.reset_index()


# --- the README's Speed table -------------------------------------------------------------------

def benchmark_table(results: Path) -> pd.DataFrame:
    """One row per benchmark file of a results directory (``results/<cohort>/benchmarks/``):
    cohort, rule (the file's name, or its directory's for a rule of many jobs, e.g.
    ``benchmarks/analyse_participant/sub-01.tsv``), job (the path below ``benchmarks/``),
    cpu_s (the sum of the file's ``cpu_time`` column: one row per repeat of a job), wall_s
    (the sum of ``s``) and max_rss_mb."""
    rows = []
    for path in sorted(Path(results).glob("*/benchmarks/**/*.tsv")):
        cohort_dir = path.relative_to(results).parts[0]
        rel = path.relative_to(Path(results) / cohort_dir / "benchmarks")
        table = pd.read_csv(path, sep="\t")
        rows.append({"cohort": cohort_dir, "rule": rel.parts[0] if len(rel.parts) > 1 else rel.stem,
                     "job": str(rel.with_suffix("")),
                     "cpu_s": float(pd.to_numeric(table["cpu_time"], errors="coerce").sum()),
                     "wall_s": float(pd.to_numeric(table["s"], errors="coerce").sum()),
                     "max_rss_mb": float(pd.to_numeric(table["max_rss"], errors="coerce").max())})
    return pd.DataFrame(rows, columns=["cohort", "rule", "job", "cpu_s", "wall_s", "max_rss_mb"])


def speed_summary(results: Path, cohort: str) -> dict:
    """The CPU time of a cohort's jobs from their benchmark files (:func:`benchmark_table`):
    the sum over every job, simulate_cohort's, and the median of analyse_participant's."""
    jobs = benchmark_table(results)
    jobs = jobs[jobs["cohort"] == cohort]
    if jobs.empty:
        raise ValueError(f"no benchmark files in {results}/{cohort}/benchmarks")
    per_participant = jobs.loc[jobs["rule"] == "analyse_participant", "cpu_s"]
    return {"jobs": len(jobs), "cpu_s": float(jobs["cpu_s"].sum()),
            "simulate_cohort_cpu_s": float(jobs.loc[jobs["rule"] == "simulate_cohort",
                                                    "cpu_s"].sum()),
            "analyse_participant_jobs": len(per_participant),
            "analyse_participant_median_cpu_s": (float(per_participant.median())
                                                 if len(per_participant) else float("nan"))}


def git_commit() -> str:
    """``git rev-parse --short HEAD`` of this tree, noted when tracked files have changes."""
    def git(*args):
        return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True,
                              text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return head + (" (with uncommitted changes)" if dirty else "")


def machine() -> dict:
    """Cores, CPU model (/proc/cpuinfo, else platform.processor()) and Python version."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cores": os.cpu_count() or 1, "cpu": model, "python": platform.python_version()}


def speed_table(summary: dict, wall_s: float, cohort: str, participants: int, commit: str,
                host: dict, cores: int, make_test_s: float | None = None,
                date: str | None = None) -> str:
    """The README's Speed table (Markdown, with its stamp line), markers included."""
    date = date or time.strftime("%Y-%m-%d")
    rows = [
        (f"cold `snakemake --cores {cores}` of the default cohort ({participants} "
         f"participants, simulation included), wall time", f"{wall_s:.1f} s"),
        (f"CPU time of its {summary['jobs']} jobs (sum of their benchmark files)",
         f"{summary['cpu_s']:.1f} CPU-s"),
        ("simulate_cohort", f"{summary['simulate_cohort_cpu_s']:.1f} CPU-s"),
        (f"analyse_participant, median of {summary['analyse_participant_jobs']} jobs",
         f"{summary['analyse_participant_median_cpu_s']:.2f} CPU-s"),
        ("`make test`, wall time",
         "not measured" if make_test_s is None else f"{make_test_s:.0f} s"),
    ]
    lines = [BENCH_START,
             f"Measured by `make bench` on {date} at commit {commit}, cohort `{cohort}`: "
             f"{host['cores']} cores ({host['cpu']}), Python {host['python']}, load "
             f"{os.getloadavg()[0]:.1f} at the end.", "",
             "| measurement | |", "|---|---:|"]
    lines += [f"| {what} | {value} |" for what, value in rows]
    return "\n".join(lines + [BENCH_END]) + "\n"


def write_readme_table(readme: Path, table: str) -> None:
    """Replace what lies between the README's bench markers (the markers included) by
    ``table``; the README must hold each marker once."""
    text = Path(readme).read_text()
    if text.count(BENCH_START) != 1 or text.count(BENCH_END) != 1:
        raise SystemExit(f"{readme}: needs one {BENCH_START} and one {BENCH_END} line")
    head, rest = text.split(BENCH_START)
    _, tail = rest.split(BENCH_END)
    Path(readme).write_text(head + table.rstrip("\n") + tail)


def readme_speed(args, root: Path) -> None:
    """``--readme``: a cold `snakemake` of the default cohort in ``root``, its benchmark files
    summed, the table written into the README (and results/bench/speed.md)."""
    cohort, _ = default_cohort()
    cold = root / "cold"
    t = snakemake(cold, DEFAULT_CONFIG, cores=args.cores, name="all")
    summary = speed_summary(cold / "results", cohort)
    n = len(participants_of(cold / "results" / cohort / "raw"))
    table = speed_table(summary, t.seconds, cohort, n, git_commit(), machine(), args.cores,
                        args.make_test_s)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "speed.md").write_text(table)
    benchmark_table(cold / "results").to_csv(OUT / "benchmarks.tsv", sep="\t", index=False)
    write_readme_table(args.readme_path, table)
    print(table)


# --- the plain baseline of (g) -----------------------------------------------------------------

def plain_identification(raw: Path, out: Path) -> None:
    """One run at a time: read the log, compute the FRF, fit Eq. 5 with the package's fit.

    What a researcher would write without the workflow: no validation, no parallelism, a
    log read once per condition it serves; the workflow's settings (config defaults) and the
    package's FRF and fit functions, called once per run.
    """
    import numpy as np
    from bdft import frf, io, signals
    from bdft.fit import FitSettings, fit_frf
    from bdft.identification import remnant_dof
    from snakemake.utils import validate

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    validate(cfg, str(REPO / "workflow/schemas/config.schema.json"))
    settings = FitSettings.from_config(cfg)
    session = cfg["sessions"]["identification"]
    bins = signals.disturbance_bins()
    excited = np.union1d(bins, signals.target_bins(None))
    rows = []
    for log in sorted(raw.glob(f"sub-*/{session}/beh/*_task-pursuit_*_beh.tsv.gz")):
        ident = io.parse_run_filename(log)
        sidecar = io.read_sidecar(str(log).replace("_beh.tsv.gz", "_beh.json"))
        if sidecar.get("Training"):
            continue
        for condition, c in cfg["conditions"].items():
            if c["motion_axis"] != ident["axis"]:
                continue
            fs = float(sidecar["SamplingFrequency"])
            window = io.measurement_window(io.read_run(log), fs, sidecar["MeasurementWindow"])
            lines, _ = frf.analyse_window(
                window[c["input"]].to_numpy(dtype=float),
                window[c["acceleration"]].to_numpy(dtype=float),
                window[c["target"]].to_numpy(dtype=float),
                bins, excited, cfg["frf"]["remnant_bins_each_side"])
            omega = bins * 2.0 * np.pi / (len(window) / fs)
            H = lines["H_re"].to_numpy() + 1j * lines["H_im"].to_numpy()
            fit = fit_frf(omega, H, lines["H_sd"].to_numpy(), settings, remnant_dof(lines))
            rows.append({"participant_id": ident["participant"], "session": session,
                         "run": int(ident["run"]), "condition": condition,
                         **dict(zip(fit.names, fit.params, strict=True)), "cost": fit.cost})
    pd.DataFrame(rows).to_csv(out, sep="\t", index=False, float_format="%.10g")


# --- the bench ---------------------------------------------------------------------------------

def baseline_rows(args, root: Path) -> list[dict]:
    """The measurements of ``args.only`` by the bench of git revision ``args.against``, run
    from a worktree of it (its package first on the path), before this tree's."""
    tree = root / "baseline-tree"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree),
                    args.against], check=True, capture_output=True)
    try:
        # the bench of that revision: tools/bench.py, or workflow/scripts/bench.py before
        bench = next(b for b in (tree / "tools/bench.py", tree / "workflow/scripts/bench.py")
                     if b.exists())
        cmd = [sys.executable, str(bench), "--only", args.only,
               "--workdir", str(root / "baseline-runs"), "--cores", str(args.cores),
               "--sizes", *map(str, [18] if args.quick else args.sizes)]
        env = dict(ENV, PYTHONPATH=str(tree / "workflow"))
        subprocess.run(cmd, env=env, check=True)
        table = pd.read_csv(tree / "results/bench/bench.tsv", sep="\t")
        # a bench that already names its tree ("this tree") is named by the revision instead
        table = table.drop(columns="version", errors="ignore")
        table.insert(1, "version", args.against)
        return table.to_dict("records")
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                       capture_output=True)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="scaling on 18 participants only")
    ap.add_argument("--sizes", type=int, nargs="+", default=[18, 90, 180],
                    help="cohort sizes of the scaling runs (default 18 90 180)")
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--workdir", type=Path, help="where the runs go (default a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the run directories")
    ap.add_argument("--only", default="afbcdgei", help="letters of the measurements to make")
    ap.add_argument("--against", metavar="REV",
                    help="first run the same measurements with the workflow of git revision REV "
                         "(a worktree of it), back to back, and write both to bench.tsv")
    ap.add_argument("--readme", action="store_true",
                    help="only the README's Speed table (make bench): a cold run of the default "
                         "cohort, its benchmark files summed, written into README.md")
    ap.add_argument("--readme-path", type=Path, default=README, help=argparse.SUPPRESS)
    ap.add_argument("--make-test-s", type=float, metavar="S",
                    help="with --readme: the measured wall time of `make test` [s], for the table")
    ap.add_argument("--scaling-png", type=Path, default=OUT / "scaling.png",
                    help="where (e) draws the scaling figure (docs/bench_scaling.png to "
                         "regenerate the docs' one; default results/bench/scaling.png)")
    args = ap.parse_args(argv)
    sizes = [18] if args.quick else args.sizes
    root = args.workdir or Path(tempfile.mkdtemp(prefix="bdft-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    if args.readme:
        readme_speed(args, root)
        if not args.keep and args.workdir is None:
            shutil.rmtree(root)
        return
    OUT.mkdir(parents=True, exist_ok=True)
    cohort, sim = default_cohort()
    rows: list[dict] = []
    if args.against:
        rows += baseline_rows(args, root)
    per_rule: list[pd.DataFrame] = []

    def record(key, what, seconds, **extra):
        # the machine's 1-minute load average: other work running during a measurement
        extra.setdefault("load", round(os.getloadavg()[0], 1))
        rows.append({"key": key, "version": "this tree", "measurement": what,
                     "seconds": round(seconds, 2), **extra})
        pd.DataFrame(rows).to_csv(OUT / "bench.tsv", sep="\t", index=False)  # so far
        print(f"[bench] {key}: {what}: {seconds:.1f} s "
              + " ".join(f"{k}={v}" for k, v in extra.items()), flush=True)

    # i: import and validate against raw reads (its own cohort; nothing else needed)
    if "i" in args.only:
        import_and_validate(root / "import", record, 18, int(sim["seed"]) + 12)
        if not set(args.only) - {"i"}:
            table = pd.DataFrame(rows)
            table.to_csv(OUT / "bench.tsv", sep="\t", index=False)
            print("\n" + markdown(table, args.cores))
            if not args.keep and args.workdir is None:
                shutil.rmtree(root)
            return

    # a: cold make all (the workflow, then the Snakemake report), default cohort of 18
    cold = root / "cold"
    wf = snakemake(cold, DEFAULT_CONFIG, cores=args.cores, name="all")
    rep = snakemake(cold, DEFAULT_CONFIG, cores=1, name="report",
                    extra=("--report", "results/snakemake-report.html"))
    n18 = len(participants_of(cold / "results" / cohort / "raw"))
    record("a", f"cold make all ({n18} participants, simulation + DAG + report)",
           wf.seconds + rep.seconds, workflow_s=round(wf.seconds, 1),
           workflow_cpu_s=round(wf.cpu_s, 1),
           report_s=round(rep.seconds, 1), max_rss_mb=round(max(wf.max_rss_mb, rep.max_rss_mb)))
    wf.load = round(os.getloadavg()[0], 1)
    scaling = {n18: (wf, job_table(cold))}
    raw18 = cold / "results" / cohort / "raw"

    # f: reading the raw logs once
    logs = sorted(raw18.rglob("*_beh.tsv.gz"))
    start = time.perf_counter()
    samples = sum(len(pd.read_csv(p, sep="\t")) for p in logs)
    read_s = time.perf_counter() - start
    record("f", f"read {len(logs)} raw logs once (pandas)", read_s, samples=samples,
           mb=round(sum(p.stat().st_size for p in logs) / 1e6, 1))

    # b: analysis only, raw logs -> tables, on a copy of (a)'s logs
    grow = root / "grow"
    raw_grow = root / "raw-grow"
    copy_cohort(raw18, raw_grow, participants_of(raw18))
    grow_cfg = write_config(root / "grow.yaml", {"grow": {"raw_dir": str(raw_grow)}})
    ana = snakemake(grow, grow_cfg, *table_targets("grow"), cores=args.cores, name="tables")
    record("b", f"analysis only ({n18} participants, raw logs to every table)", ana.seconds,
           ratio_to_read=round(ana.seconds / read_s, 2), max_rss_mb=round(ana.max_rss_mb))

    # c: one participant's identification from the command line
    if "c" in args.only:
        c = run([BDFT, "identify", str(raw18), "sub-01", "--out", str(root / "identify")],
                root / "bench-logs" / "identify.log")
        record("c", "bdft identify RAW_DIR sub-01 (between-session identification)",
               c.seconds, max_rss_mb=round(c.max_rss_mb))

    # d: add a participant to the analysed cohort (b), against a full run of N + 1
    if "d" in args.only:
        snakemake(grow, grow_cfg, cores=args.cores, name="rest")  # figures and report of N
        extra_raw = root / "sim-plus-one" / "raw"
        simulate(extra_raw, root / "sim-plus-one" / "truth", n18 + 1, int(sim["seed"]) + 1)
        new = participants_of(extra_raw)[-1]
        shutil.copytree(extra_raw / new, raw_grow / new)
        table = pd.concat([pd.read_csv(raw_grow / "participants.tsv", sep="\t", dtype=str),
                           pd.read_csv(extra_raw / "participants.tsv", sep="\t", dtype=str)
                           .query("participant_id == @new")])
        table.to_csv(raw_grow / "participants.tsv", sep="\t", index=False)
        inc = snakemake(grow, grow_cfg, cores=args.cores, name="incremental")
        full = root / "full-plus-one"
        full_run = snakemake(full, grow_cfg, cores=args.cores, name="full")
        a_tables, b_tables = result_tables(grow, "grow"), result_tables(full, "grow")
        same = sum(a_tables.get(k) == v for k, v in b_tables.items())
        record("d", f"incremental rerun after adding {new} (all outputs)", inc.seconds,
               full_run_s=round(full_run.seconds, 1),
               ratio_to_full=round(inc.seconds / full_run.seconds, 2),
               cpu_s=round(inc.cpu_s, 1), full_run_cpu_s=round(full_run.cpu_s, 1),
               cpu_ratio_to_full=round(inc.cpu_s / full_run.cpu_s, 2),
               jobs=jobs_run(inc.stdout), full_jobs=jobs_run(full_run.stdout),
               tables_identical=f"{same}/{len(b_tables)}")

    # g: identification of an independent cohort: workflow vs one run at a time, at 18
    # participants and at the largest scaling size up to 90
    if "g" in args.only:
        for n in sorted({n18, max([s for s in sizes if s <= 90] or [n18])}):
            name = f"indep{n}"
            indep_raw = root / name / "raw"
            simulate(indep_raw, root / name / "truth", n, int(sim["seed"]) + 100 + n)
            work = root / f"{name}-run"
            cfg = write_config(root / f"{name}.yaml", {name: {"raw_dir": str(indep_raw)}})
            # validated first (the identification waits for its participants' run indexes)
            snakemake(work, cfg, f"results/{name}/qc/run_index.tsv", cores=args.cores,
                      name="validate")
            fits = identification_targets(REPO, name, participants_of(indep_raw))
            # each side G_REPEATS times, alternating (the identification forced to rerun):
            # the medians, so that one disturbed run does not decide a ratio of a few seconds
            wf_runs, plain_runs = [], []
            for i in range(G_REPEATS):
                # (one token: --forcerun takes every word after it, the targets too)
                extra = ("--forcerun=identify_batch",) if i else ()
                wf_runs.append(snakemake(work, cfg, *fits, cores=args.cores, extra=extra,
                                         name=f"identify{i}"))
                plain_runs.append(run([sys.executable, __file__, "plain-identification",
                                       str(indep_raw), str(root / f"{name}_plain_fits.tsv")],
                                      root / "bench-logs" / f"{name}_plain{i}.log"))
            wf_s = float(np.median([t.seconds for t in wf_runs]))
            plain_s = float(np.median([t.seconds for t in plain_runs]))
            agreement = compare_fits(work, fits, root / f"{name}_plain_fits.tsv")
            record("g", f"identification of an independent cohort ({n} participants), workflow",
                   wf_s, plain_script_s=round(plain_s, 2),
                   speedup=round(plain_s / wf_s, 2), participants=n, repeats=G_REPEATS,
                   workflow_runs_s="/".join(f"{t.seconds:.2f}" for t in wf_runs),
                   plain_runs_s="/".join(f"{t.seconds:.2f}" for t in plain_runs),
                   cpu_s=round(float(np.median([t.cpu_s for t in wf_runs])), 1),
                   plain_script_cpu_s=round(float(np.median([t.cpu_s for t in plain_runs])), 1),
                   **agreement)
            if not args.keep:
                shutil.rmtree(root / name)

    # e: scaling
    if "e" in args.only:
        for n in sizes:
            if n in scaling:
                continue
            name = f"scale{n}"
            cfg = write_config(root / f"{name}.yaml",
                               {name: {"simulate": {**sim, "n_participants": n}}})
            t = snakemake(root / name, cfg, cores=args.cores, name="all")
            t.load = round(os.getloadavg()[0], 1)
            scaling[n] = (t, job_table(root / name))
            if not args.keep:
                shutil.rmtree(root / name / "results" / name / "raw")
        for n, (t, jobs) in sorted(scaling.items()):
            record("e", f"default workflow, {n} participants", t.seconds, load=t.load,
                   participants=n,
                   per_participant_s=round(t.seconds / n, 2),
                   max_job_rss_mb=round(jobs["max_rss_mb"].max()),
                   jobs=int(jobs["jobs"].sum()))
            per_rule.append(jobs.assign(participants=n))
        rules = pd.concat(per_rule)
        rules.to_csv(OUT / "rules.tsv", sep="\t", index=False, float_format="%.4g")
        plot_scaling(scaling, rules, args.scaling_png, args.cores)

    table = pd.DataFrame(rows)
    table.to_csv(OUT / "bench.tsv", sep="\t", index=False)
    md = markdown(table, args.cores)
    (OUT / "bench.md").write_text(md)
    print("\n" + md)
    if per_rule:
        print(rules_markdown(pd.concat(per_rule)))
    if not args.keep and args.workdir is None:
        shutil.rmtree(root)
    else:
        print(f"[bench] runs kept in {root}")


def import_and_validate(root: Path, record, n: int, seed: int) -> None:
    """Measurement i (module docstring): validate and import throughput against raw reads.

    Wall times swing with what else runs on a shared machine; CPU times (user + system,
    time.process_time in this process, rusage of a command's process tree) hardly do, so the
    ratios are given for both."""
    sys.path.insert(0, str(REPO / "tests"))
    import lab_export  # the lab-style export of the tests (tests/lab_export.py)
    from bdft import io, labimport

    raw = root / "raw"
    simulate(raw, root / "truth", n, seed)
    logs = sorted(raw.rglob("*_beh.tsv.gz"))
    mb = round(sum(p.stat().st_size for p in logs) / 1e6, 1)
    start, cpu = time.perf_counter(), time.process_time()
    for p in logs:
        pd.read_csv(p, sep="\t")
    read_s, read_cpu = time.perf_counter() - start, time.process_time() - cpu
    record("i", f"read {len(logs)} contract logs once (pandas)", read_s, mb=mb,
           cpu_s=round(read_cpu, 1))
    start, cpu = time.perf_counter(), time.process_time()
    result = io.judge_cohort(raw)
    judge_s, judge_cpu = time.perf_counter() - start, time.process_time() - cpu
    cmd = run([BDFT, "validate", str(raw)], root / "validate.log")
    record("i", f"bdft validate RAW_DIR ({n} participants, {len(logs)} logs)", cmd.seconds,
           ratio_to_read=round(cmd.seconds / read_s, 2), cpu_s=round(cmd.cpu_s, 1),
           cpu_ratio_to_read=round(cmd.cpu_s / read_cpu, 2),
           in_process_s=round(judge_s, 2), in_process_cpu_s=round(judge_cpu, 1),
           in_process_cpu_ratio_to_read=round(judge_cpu / read_cpu, 2),
           errors=result["summary"]["errors"], max_rss_mb=round(cmd.max_rss_mb))
    sheet = lab_export.write_lab_export(raw, root / "lab")
    rows = labimport.read_run_sheet(sheet)
    fmt = labimport.read_format(sheet.parent / "format.yaml")
    sources = sorted({p for c in rows.columns if c.startswith("path") for p in rows[c].dropna()})
    lab_mb = round(sum(Path(p).stat().st_size for p in sources) / 1e6, 1)
    start, cpu = time.perf_counter(), time.process_time()
    for p in sources:
        labimport.read_source(p, fmt["reader"])
    lab_read_s, lab_read_cpu = time.perf_counter() - start, time.process_time() - cpu
    record("i", f"read {len(sources)} lab source files once (CSV, .mat v5/v7.3, Parquet)",
           lab_read_s, mb=lab_mb, cpu_s=round(lab_read_cpu, 1))
    cmd = run([BDFT, "import", str(sheet), str(sheet.parent / "format.yaml"),
               str(root / "imported")], root / "import.log")
    record("i", f"bdft import SHEET FORMAT OUT_DIR ({len(rows)} runs)", cmd.seconds,
           runs_per_s=round(len(rows) / cmd.seconds, 1), cpu_s=round(cmd.cpu_s, 1),
           cpu_ratio_to_source_read=round(cmd.cpu_s / lab_read_cpu, 2),
           cpu_ratio_to_contract_read=round(cmd.cpu_s / read_cpu, 2),
           max_rss_mb=round(cmd.max_rss_mb))


def identification_targets(tree: Path, cohort: str, participants: list[str]) -> list[str]:
    """The outputs of a cohort's identification stage: its identification batches' fits
    (identification/batches/<batch>_fits.tsv, rule identify_batch; earlier revisions: the
    batch directories, or the per-participant fits of analyse_participant)."""
    base = f"results/{cohort}/identification"
    rules = (tree / "workflow/rules/identification.smk").read_text()
    if "rule identify_batch" not in rules:
        return [f"{base}/participants/{p}_fits.tsv" for p in participants]
    size = yaml.safe_load(DEFAULT_CONFIG.read_text()).get("batching", {}).get("size", 10)
    batches = sorted({f"n{int(p.removeprefix('sub-')) // size}" for p in participants})
    if "{batch}_fits.tsv" in rules:  # one table per batch
        return [f"{base}/batches/{b}_fits.tsv" for b in batches]
    return [f"{base}/batches/{b}" for b in batches]


def compare_fits(workdir: Path, fits: list[str], plain: Path) -> dict:
    keys = ["participant_id", "session", "run", "condition"]
    files = [f for t in fits for f in ([workdir / t] if t.endswith(".tsv")
                                       else sorted((workdir / t).glob("*_fits.tsv")))]
    wf = pd.concat([pd.read_csv(f, sep="\t") for f in files])
    pl = pd.read_csv(plain, sep="\t")
    both = wf.merge(pl, on=keys, suffixes=("", "_plain"))
    params = [c for c in pl.columns if c not in keys and c != "cost"]
    worst = max((both[p] - both[f"{p}_plain"]).abs().div(both[p].abs() + 1e-12).max()
                for p in params)
    return {"runs": len(pl), "runs_matched": len(both), "max_rel_param_diff": f"{worst:.1e}"}


def plot_scaling(scaling: dict, rules: pd.DataFrame, path: Path, cores: int) -> None:
    """Wall time of the default workflow against the participants, and the peak memory of each
    rule's jobs (the rules of this tree: their names from the runs' metadata and benchmark
    files), stamped with the commit and the machine."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted(scaling)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.5))
    wall = [scaling[n][0].seconds for n in sizes]
    ax1.plot(sizes, wall, "o-", label="measured")
    ax1.plot([0, sizes[-1]], [0, wall[0] / sizes[0] * sizes[-1]], "--", color="grey",
             label=f"linear from {sizes[0]}")
    host = machine()
    ax1.set(xlabel="participants", ylabel="wall time [s]",
            title=f"default workflow, {cores} cores, commit {git_commit().split()[0]}")
    ax1.legend()
    peak = rules.pivot_table(index="participants", columns="rule", values="max_rss_mb")
    colours = plt.get_cmap("tab20").colors
    for i, rule in enumerate(peak.columns):
        ax2.plot(peak.index, peak[rule], "o-", label=rule, color=colours[i % len(colours)])
    ax2.set(xlabel="participants", ylabel="peak memory of a job [MB]",
            title="peak memory per rule (benchmark files)")
    ax2.set_ylim(bottom=0)
    # Outside the axes: with a dozen rules inside it would cover the lines.
    ax2.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"{host['cpu']}, Python {host['python']}", fontsize=8, y=0.995)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def markdown(table: pd.DataFrame, cores: int) -> str:
    def fmt(v):
        return f"{int(v)}" if isinstance(v, float) and v.is_integer() else f"{v}"

    def extras(row):
        skip = {"key", "version", "measurement", "seconds"}
        return ", ".join(f"{k} {fmt(row[k])}" for k in table.columns
                         if k not in skip and pd.notna(row[k]))

    lines = [f"Measured by `make bench` on this machine ({cores} cores; `load`: the 1-minute "
             "load average when the measurement ended).", "",
             "| | version | measurement | wall time [s] | details |", "|---|---|---|---:|---|"]
    for _, row in table.iterrows():
        lines.append(f"| {row['key']} | {row.get('version', 'this tree')} | {row['measurement']} "
                     f"| {row['seconds']:.1f} | {extras(row)} |")
    return "\n".join(lines) + "\n"


def rules_markdown(rules: pd.DataFrame) -> str:
    lines = ["| participants | rule | jobs | summed job time [s] | longest job [s] | "
             "peak memory of a job [MB] |", "|---:|---|---:|---:|---:|---:|"]
    for _, r in rules.sort_values(["participants", "rule"]).iterrows():
        rss = "n/a" if pd.isna(r["max_rss_mb"]) else f"{r['max_rss_mb']:.0f}"
        lines.append(f"| {r['participants']} | {r['rule']} | {r['jobs']} | {r['total_s']:.1f} "
                     f"| {r['max_s']:.1f} | {rss} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "plain-identification":
        plain_identification(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        main()
