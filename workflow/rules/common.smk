# Helpers shared by the rules: config validation, the cohorts and participants of the DAG,
# and input functions. Nothing here reads a simulator's truth.
import glob
import os
import re
import sys

from snakemake.utils import validate

import bdft.runtime

validate(config, schema="../schemas/config.schema.yaml")

# The light rules (validation, per-participant identification) are `run:` jobs whose work is a
# function of bdft.jobs, handed to a pool of worker processes that import the package once
# (bdft.runtime.run_in_worker): a job then costs its work only, where a `script:` job would
# first spend ~0.7 s starting Python and importing numpy, pandas and scipy. The workflow
# profile (profiles/default) sets --force-use-threads, without which Snakemake would start a
# whole `snakemake` process for every run: job (on cluster executors it is always on).


def _plain(value):
    """A rule's input/output entry as str or list of str; params stay as they are."""
    if isinstance(value, str):
        return str(value)
    if isinstance(value, list):
        return [str(v) for v in value]
    return value


def _worker_count():
    """As many workers as jobs may run at once (--cores; 1 when that is not known)."""
    cores = workflow.global_resources.get("_cores")
    cores = getattr(cores, "value", cores)
    return max(1, min(int(cores), os.cpu_count() or 1)) if cores else 1


def _named(values, files=True):
    """A Snakemake Namedlist as plain values: its entries and its named entries (``files``:
    paths as str, else the values as they are, e.g. params)."""
    plain = _plain if files else (lambda v: v)
    return {"items": [plain(v) for v in values], "named": {k: plain(v) for k, v in values.items()}}


def _run(function, *args, **kwargs):
    """``function(*args, **kwargs)`` in a worker process; in a process that Snakemake spawned
    for this one job (inside a cluster job bundle, where Snakemake does not run jobs in
    threads) right here: a worker pool would only add its start."""
    if workflow.exec_mode.name == "SUBPROCESS":
        return function(*args, **kwargs)
    return bdft.runtime.run_in_worker(function, *args, max_workers=_worker_count(), **kwargs)


def run_script(name, input, output, params, wildcards, log, config, rule, threads=1):
    """Run workflow/scripts/<name>.py, a rule's thin script as written for `script:` (see
    _run): the script sees the same `snakemake` object (input, output, params, wildcards,
    log, config, rule), rebuilt from plain values."""
    job = {
        "input": _named(input), "output": _named(output), "params": _named(params, files=False),
        "wildcards": {"items": [str(v) for v in wildcards],
                      "named": {k: str(v) for k, v in wildcards.items()}},
        "log": _named(log), "config": config, "rule": rule, "threads": threads,
    }
    _run(bdft.runtime.run_script,
         os.path.join(workflow.basedir, "workflow", "scripts", f"{name}.py"), job)


def run_job(name, input, output, params, wildcards, log, **extra):
    """Run the job bdft.jobs.<name> (see _run) with the rule's named input, output, params and
    wildcards as plain dicts and the path of its log file (``extra``: e.g. the config)."""
    _run(
        bdft.runtime.call_job,
        name,
        _named(input)["named"],
        _named(output)["named"],
        _named(params, files=False)["named"],
        {k: str(v) for k, v in wildcards.items()},
        str(log[0]),
        **extra,
    )


# The workers' imports take about a second: start them now, while Snakemake builds the DAG,
# unless this run executes no job here (a dry run, or one that only lints or writes the report).
if (
    workflow.exec_mode.name == "DEFAULT"
    and not getattr(workflow.output_settings, "dryrun", True)
    and not {"--lint", "--report"} & set(sys.argv)
):
    bdft.runtime.start_workers(_worker_count())


PARTICIPANT_DIR = re.compile(r"^sub-[A-Za-z0-9]+$")


wildcard_constraints:
    cohort=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
    participant=r"sub-[A-Za-z0-9]+",
    condition=r"[A-Za-z0-9_]+",


def run_cohorts():
    """Names of the cohorts to analyse: run_cohorts, or every cohort in the config."""
    names = config.get("run_cohorts") or list(config["cohorts"])
    unknown = [n for n in names if n not in config["cohorts"]]
    if unknown:
        raise ValueError(f"run_cohorts names cohorts that are not in cohorts: {unknown}")
    return names


def cohort_source(cohort):
    return config["cohorts"][cohort]


def is_simulated(cohort):
    return "simulate" in cohort_source(cohort)


def raw_dir(cohort):
    """Directory of the cohort's raw logs (spec section 2)."""
    if is_simulated(cohort):
        return f"results/{cohort}/raw"
    return os.path.normpath(cohort_source(cohort)["raw_dir"])


def truth_dir(cohort):
    """Directory of a simulated cohort's truth. Only validation rules read it."""
    return f"results/{cohort}/truth"


def simulated_truth(wildcards):
    """The simulator's per-run truth; an error for a cohort that was not simulated."""
    if not is_simulated(wildcards.cohort):
        raise ValueError(
            f"cohort {wildcards.cohort} is not simulated: it has no truth to check against"
        )
    return f"{truth_dir(wildcards.cohort)}/run_parameters.tsv"


def participants(cohort):
    """Participants of the DAG: from the design of a simulated cohort, else sub-* directories."""
    if is_simulated(cohort):
        n = cohort_source(cohort)["simulate"].get("n_participants", 18)
        return [f"sub-{i:02d}" for i in range(1, n + 1)]
    root = raw_dir(cohort)
    if not os.path.isdir(root):
        raise ValueError(f"cohort {cohort}: raw_dir {root} is not a directory")
    return sorted(
        d for d in os.listdir(root)
        if PARTICIPANT_DIR.match(d) and os.path.isdir(os.path.join(root, d))
    )


def has_evaluation(cohort):
    """Whether the cohort has an evaluation session (else the evaluation stages are skipped)."""
    session = config["sessions"]["evaluation"]
    if is_simulated(cohort):
        return cohort_source(cohort)["simulate"].get("evaluation_session", True)
    return any(
        os.path.isdir(os.path.join(raw_dir(cohort), p, session)) for p in participants(cohort)
    )


def participant_raw_inputs(wildcards):
    """Raw files one participant's validation reads (never another participant's)."""
    if is_simulated(wildcards.cohort):
        return [raw_dir(wildcards.cohort)]
    root = os.path.join(raw_dir(wildcards.cohort), wildcards.participant)
    return sorted(
        f for f in glob.glob(os.path.join(root, "**", "*"), recursive=True) if os.path.isfile(f)
    )


def cohort_raw_inputs(wildcards):
    """What the cohort-level check reads: the directory listing and the participant tables."""
    if is_simulated(wildcards.cohort):
        return [raw_dir(wildcards.cohort)]
    root = raw_dir(wildcards.cohort)
    files = [os.path.join(root, "participants.tsv")]
    files += sorted(glob.glob(os.path.join(root, "sub-*", "sub-*_sessions.tsv")))
    return [f for f in files if os.path.exists(f)]


def validated(wildcards):
    """Flag that every participant of the cohort passed validation.

    Marked ancient: it orders analysis after validation, but a participant added later does
    not make the other participants' analysis jobs out of date.
    """
    return ancient(f"results/{wildcards.cohort}/qc/validation.ok")


def for_each_participant(pattern):
    """Input function: ``pattern`` (with {cohort} and {participant}) for every participant."""

    def inputs(wildcards):
        return [
            pattern.format(cohort=wildcards.cohort, participant=p)
            for p in participants(wildcards.cohort)
        ]

    return inputs


def conditions():
    return list(config["conditions"])


def for_each_participant_and_condition(patterns, cohort):
    """``patterns`` (with {cohort}, {participant}, {condition}) for every participant of the
    cohort and every configured condition."""
    return [
        p.format(cohort=cohort, participant=pid, condition=c)
        for p in patterns
        for pid in participants(cohort)
        for c in conditions()
    ]


def final_targets():
    """Everything `snakemake` builds by default, for every cohort in run_cohorts."""
    targets = []
    for cohort in run_cohorts():
        base = f"results/{cohort}"
        targets += [
            f"{base}/qc/run_index.tsv",
            f"{base}/identification/run_parameters.tsv",
            f"{base}/identification/model_vaf.tsv",
            f"{base}/identification/models.tsv",
            f"{base}/identification/relative_spread.tsv",
            f"{base}/report/index.html",
        ]
        targets += [p.format(cohort=cohort) for p in globals()["IDENTIFICATION_OUTPUTS"]]
        targets += for_each_participant_and_condition(
            globals()["IDENTIFICATION_PARTICIPANT_OUTPUTS"], cohort
        )
        # Stage output lists are defined in the stage's .smk (included after this file).
        targets += [p.format(cohort=cohort) for p in globals()["CANCELLATION_OUTPUTS"]]
        if has_evaluation(cohort):
            targets += [
                p.format(cohort=cohort) for p in globals()["CANCELLATION_EVALUATION_OUTPUTS"]
            ]
        targets.append(f"{base}/stats/hypotheses.tsv")
        if is_simulated(cohort):
            targets += [
                f"{base}/validation/recovery_summary.tsv",
                f"{base}/validation/recovery.png",
            ]
    return targets


# --- Inputs of the HTML report (rule html_report in report.smk) ---------------------------

# Tables the report shows, relative to results/{cohort}/ (a table that no rule of this workflow
# can produce and that does not exist is left out; the page says "not available" instead).
REPORT_TABLES = [
    "qc/run_index.tsv",
    "qc/excluded_runs.tsv",
    "identification/run_parameters.tsv",
    "identification/model_vaf.tsv",
    "identification/models.tsv",
    "identification/relative_spread.tsv",
    "stats/correlations.tsv",
    "stats/session_change.tsv",
    "stats/hypotheses.tsv",
    "stats/mixed_model.tsv",
]
REPORT_EVALUATION_TABLES = [
    "cancellation/pursuit.tsv",
    "cancellation/step_endpoints.tsv",
    "cancellation/gain_sweep.tsv",
    "cancellation/gain_optimum.tsv",
    "cancellation/delay_sensitivity.tsv",
    "cancellation/cross_run_mean.tsv",
]
REPORT_SIMULATED_TABLES = ["validation/recovery_summary.tsv"]
REPORT_FIGURE_STAGES = ("identification", "cancellation", "stats")


def _producible(path):
    """Whether a rule of this workflow (other than html_report) can write ``path``."""
    return any(r.name != "html_report" and r.is_producer(path) for r in workflow.rules)


def _published_figures(stage, cohort):
    """The figures a stage publishes as pattern lists with {cohort}.

    Looked up: ``<STAGE>_OUTPUTS``, ``<STAGE>_EVALUATION_OUTPUTS`` (only for a cohort with an
    evaluation session), ``<STAGE>_FIGURES`` (e.g. ``STATS_FIGURES``) and
    ``<STAGE>_PARTICIPANT_OUTPUTS`` (patterns also with {participant} and {condition}).
    """
    g = globals()
    names = [f"{stage.upper()}_OUTPUTS", f"{stage.upper()}_FIGURES"]
    if has_evaluation(cohort):
        names.append(f"{stage.upper()}_EVALUATION_OUTPUTS")
    lists = [g[n] for n in names if isinstance(g.get(n), list | tuple)]
    prefix = f"results/{cohort}/{stage}/figures/"
    files = [str(p).format(cohort=cohort) for lst in lists for p in lst]
    per_participant = g.get(f"{stage.upper()}_PARTICIPANT_OUTPUTS")
    if isinstance(per_participant, list | tuple):
        files += for_each_participant_and_condition(per_participant, cohort)
    # PNGs and directories of PNGs (identification's Bode plots); tables are not figures.
    return [f for f in files if f.startswith(prefix) and (f.endswith(".png") or "." not in
                                                          os.path.basename(f))]


def report_figures(cohort):
    """Every figure the stages publish for a cohort (:func:`_published_figures`); the
    evaluation stages' lists are left out for a cohort without an evaluation session."""
    files = []
    for stage in REPORT_FIGURE_STAGES:
        files += _published_figures(stage, cohort)
    return sorted(set(files))


def report_inputs(wildcards):
    """Named inputs of html_report: the stage tables, the per-run fits, figures, thesis tables."""
    cohort = wildcards.cohort
    base = f"results/{cohort}"
    names = list(REPORT_TABLES)
    if has_evaluation(cohort):
        names += REPORT_EVALUATION_TABLES
    if is_simulated(cohort):
        names += REPORT_SIMULATED_TABLES
    tables = [f"{base}/{n}" for n in names]
    fits = [
        f"{base}/identification/participants/{p}_fits.tsv" for p in participants(cohort)
    ]
    return {
        "tables": [t for t in tables if _producible(t) or os.path.exists(t)],
        "fits": [f for f in fits if _producible(f) or os.path.exists(f)],
        "figures": report_figures(cohort),
        "paper": sorted(glob.glob(os.path.join(workflow.basedir, "resources", "paper", "*.tsv"))),
    }


# --- end of a run ---------------------------------------------------------------------------


def cancel_rescheduling_timers():
    """Cancel Snakemake's pending scheduler wake-ups (threading.Timer, one per scheduling round
    while jobs run, 1 s with the default --max-jobs-per-timespan): the run is over, but the
    interpreter would wait for the last one before exiting, a second for nothing."""
    import threading

    for thread in threading.enumerate():
        if isinstance(thread, threading.Timer):
            thread.cancel()


onsuccess:
    cancel_rescheduling_timers()


onerror:
    cancel_rescheduling_timers()
