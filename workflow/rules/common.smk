# Helpers shared by the rules: the config (validated, its cohorts announced), the cohorts and
# participants of the DAG, input functions, and the settings each rule declares as params.
# Every job runs a script in a Python process of its own (`script` rules), and every
# setting it reads is in its params (or an input file), so Snakemake reruns exactly the jobs
# whose settings, code, inputs or software changed. Nothing here reads a simulator's truth.
import csv
import glob
import json
import os
import re
from pathlib import Path
from types import SimpleNamespace

from snakemake.logging import logger
from snakemake.utils import validate

# A job's numerical libraries (OpenBLAS, OpenMP, MKL) use one thread, the one its script
# declares, as Snakemake sets for shell commands. At their default (a thread per core) jobs
# running side by side oversubscribe the cores and idle BLAS threads spin, burning CPU time.
# A value the user has set is kept.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

# A wrong setting is named in a few lines (its key, what is allowed, the file that sets it)
# before Snakemake's validation, which would print the whole schema; that then fills in the
# defaults.
from bdft.io import ConfigError, check_config

try:
    # a deprecated setting is removed with a warning (bdft.io.DEPRECATED_SETTINGS)
    for message in check_config(
        config,
        os.path.normpath(
            os.path.join(workflow.current_basedir, "..", "schemas", "config.schema.json")
        ),
        workflow.configfiles,
    ):
        logger.warning(message)
except ConfigError as error:
    logger.error(str(error))
    raise SystemExit(1) from None
validate(config, schema="../schemas/config.schema.json")
# Snakemake reads a JSON schema with OrderedDict mappings, and the defaults it fills in are
# those: plain dicts (the same keys in the same order), so that params read as from YAML.
config.update(json.loads(json.dumps(config)))

# Files of this workflow's own tree (resources/, the lock file), resolved through the rule
# file's location so that they are found when the workflow is used as a module of another.
WORKFLOW_ROOT = os.path.normpath(os.path.join(workflow.current_basedir, "..", ".."))
PAPER_DIR = os.path.join(WORKFLOW_ROOT, "resources", "paper")
LOCK_FILE = os.path.join(WORKFLOW_ROOT, "requirements.lock")
# The thesis' Table 1, the design of signals.forcing when the config names none.
THESIS_FORCING = os.path.join(WORKFLOW_ROOT, "resources", "design", "table1_forcing.tsv")


PARTICIPANT_DIR = re.compile(r"^sub-[A-Za-z0-9]+$")


def run_cohorts():
    """Names of the cohorts to analyse: run_cohorts, or every cohort in the config."""
    names = config.get("run_cohorts") or list(config["cohorts"])
    unknown = [n for n in names if n not in config["cohorts"]]
    if unknown:
        raise ValueError(
            f"run_cohorts names cohorts that are not in cohorts: {unknown} "
            f"(cohorts of this config: {sorted(config['cohorts'])})"
        )
    return names


def announce_cohorts():
    """Say which cohorts this run analyses and where they come from (see the Snakefile)."""
    source = (
        "the default study of config.yaml (your config names no cohorts)"
        if DEFAULT_STUDY
        else "your config"
    )
    logger.info(f"bdft: cohorts {', '.join(run_cohorts())} from {source}")


announce_cohorts()


def check_raw_dirs():
    """A cohort whose raw_dir is not a directory stops the run with one line naming it."""
    for cohort in run_cohorts():
        root = cohort_source(cohort).get("raw_dir")
        if root is not None and not os.path.isdir(root):
            logger.error(
                f"bdft: cohort {cohort}: raw_dir {root} is not a directory "
                "(config cohorts.<name>.raw_dir: the folder of sub-*/ses-*/ logs)"
            )
            raise SystemExit(1)


def cohort_source(cohort):
    return config["cohorts"][cohort]


def is_simulated(cohort):
    return "simulate" in cohort_source(cohort)


def one_of(names):
    """A wildcard constraint that matches exactly the ``names`` (none: matches nothing)."""
    return "|".join(re.escape(n) for n in names) or "(?!)"


def rule_name_part(name):
    """``name`` (a cohort, a participant) as a part of a rule's name: letters, digits, _."""
    return re.sub(r"\W", "_", name)


def simulated_cohorts():
    """The config's simulated cohorts (each has a simulation rule of its own, simulate.smk)."""
    return [c for c in config["cohorts"] if is_simulated(c)]


def simulate_rule_name(cohort):
    """The name of a simulated cohort's simulation rule: simulate_cohort, or with several
    simulated cohorts in the config simulate_cohort_<cohort>."""
    if len(simulated_cohorts()) == 1:
        return "simulate_cohort"
    return f"simulate_cohort_{rule_name_part(cohort)}"


_RAW_FILES = {}


def simulated_raw_files(cohort):
    """The files the simulator writes into a simulated cohort's raw/, relative to it, from the
    design of its simulate block (bdft.simulate.raw_files): the simulation rule's outputs."""
    if cohort not in _RAW_FILES:
        from bdft import simulate

        _RAW_FILES[cohort] = simulate.raw_files(
            cohort_source(cohort)["simulate"], {"sessions": config["sessions"]}
        )
    return _RAW_FILES[cohort]


def raw_dir(cohort):
    """Directory of the cohort's raw logs (spec section 2)."""
    if is_simulated(cohort) or is_imported(cohort):
        return f"results/{cohort}/raw"
    return os.path.normpath(cohort_source(cohort)["raw_dir"])


check_raw_dirs()


# --- cohorts imported from a lab's own export (issue 12; rules in import.smk) ---------------


def is_imported(cohort):
    return "import" in cohort_source(cohort)


def import_source(cohort):
    """The cohort's `import:` block: runs (sheet), format, participants (beside the sheet)."""
    return cohort_source(cohort)["import"]


def import_sheet_rows(cohort, participant=None):
    """Rows of the cohort's run sheet as text (empty cells left out), read with the csv module
    (no pandas while the DAG is built); one participant's only when ``participant`` is given.
    Each row keeps its line number (sheet_row) for the error messages of the import."""
    import csv

    sheet = import_source(cohort)["runs"]
    if not os.path.isfile(sheet):
        raise ValueError(f"cohort {cohort}: the run sheet {sheet} does not exist")
    with open(sheet, newline="") as fh:
        rows = [
            {k: v for k, v in row.items() if v not in ("", None)} | {"sheet_row": i}
            for i, row in enumerate(csv.DictReader(fh, delimiter="\t"), start=2)
        ]
    if participant is not None:
        rows = [r for r in rows if r.get("participant_id") == participant]
    return rows


def imported_participants(cohort):
    return sorted({r["participant_id"] for r in import_sheet_rows(cohort) if "participant_id" in r})


def imported_source_files(wildcards):
    """The source files of one participant's runs (paths relative to the sheet)."""
    base = os.path.dirname(import_source(wildcards.cohort)["runs"])
    files = {
        os.path.normpath(os.path.join(base, v))
        for row in import_sheet_rows(wildcards.cohort, wildcards.participant)
        for k, v in row.items()
        if k == "path" or k.startswith("path_")
    }
    return sorted(files)


def run_file_name(participant, session, task, axis, run):
    """A run's log, relative to the raw directory (spec section 2)."""
    return (
        f"{participant}/{session}/beh/{participant}_{session}_task-{task}_acq-{axis}"
        f"_run-{int(run):02d}_beh.tsv.gz"
    )


def imported_raw_files(cohort, participant):
    """The files the import of one participant writes, relative to the raw directory: its
    sessions file and, for every run of the sheet, the log and the sidecar (named from the
    sheet's participant_id, session, task, axis and run: the import rule's outputs). A row
    that cannot be named (a column empty, run not an integer) declares nothing: the import job
    stops on it with the sheet's row (bdft.labimport.check_sheet_rows)."""
    files = [f"{participant}/{participant}_sessions.tsv"]
    for row in import_sheet_rows(cohort, participant):
        try:
            log = run_file_name(
                participant, row["session"], row["task"], row["axis"], int(row["run"])
            )
        except (KeyError, ValueError):
            continue
        files += [log, log[: -len(".tsv.gz")] + ".json"]
    return sorted(set(files))


def declared_raw_files(cohort, participant=None):
    """The raw files of a cohort the workflow writes itself (simulated or imported), with the
    raw directory; one participant's only when ``participant`` is given (not participants.tsv).
    None for a raw_dir cohort (its files are the lab's)."""
    root = raw_dir(cohort)
    if is_simulated(cohort):
        files = simulated_raw_files(cohort)
        if participant is not None:
            files = [f for f in files if f.startswith(f"{participant}/")]
    elif is_imported(cohort):
        people = participants(cohort) if participant is None else [participant]
        files = [f for p in people for f in imported_raw_files(cohort, p)]
        if participant is None:
            files = ["participants.tsv"] + files
    else:
        return None
    return [f"{root}/{f}" for f in files]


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


def simulated_true_frf(wildcards):
    """The simulator's true dynamics at the disturbance lines (truth/true_frf.tsv)."""
    return simulated_truth(wildcards).replace("run_parameters.tsv", "true_frf.tsv")


def participants(cohort):
    """Participants of the DAG: from the design of a simulated cohort, else sub-* directories."""
    if is_simulated(cohort):
        n = cohort_source(cohort)["simulate"].get("n_participants", 18)
        return [f"sub-{i:02d}" for i in range(1, n + 1)]
    if is_imported(cohort):
        return imported_participants(cohort)
    root = raw_dir(cohort)
    if not os.path.isdir(root):
        raise ValueError(f"cohort {cohort}: raw_dir {root} is not a directory")
    return sorted(
        d
        for d in os.listdir(root)
        if PARTICIPANT_DIR.match(d) and os.path.isdir(os.path.join(root, d))
    )


def has_evaluation(cohort):
    """Whether the cohort has an evaluation session (else the evaluation stages are skipped)."""
    session = config["sessions"]["evaluation"]
    if is_simulated(cohort):
        return cohort_source(cohort)["simulate"].get("evaluation_session", True)
    if is_imported(cohort):
        return session in {r["session"] for r in import_sheet_rows(cohort)}
    return any(
        os.path.isdir(os.path.join(raw_dir(cohort), p, session)) for p in participants(cohort)
    )


def participant_raw_inputs(wildcards):
    """Raw files one participant's job reads (never another participant's). Of a simulated
    cohort its sessions file stands for them (simulated_stand_ins)."""
    if is_simulated(wildcards.cohort):
        return simulated_stand_ins(wildcards.cohort, [wildcards.participant])
    declared = declared_raw_files(wildcards.cohort, wildcards.participant)
    if declared is not None:
        return declared
    root = os.path.join(raw_dir(wildcards.cohort), wildcards.participant)
    return sorted(
        f for f in glob.glob(os.path.join(root, "**", "*"), recursive=True) if os.path.isfile(f)
    )


def simulated_stand_ins(cohort, people):
    """The inputs that stand for the raw logs of ``people`` of a simulated cohort: their
    sessions files (the first outputs of the simulation, after participants.tsv). The one
    simulation job writes every file of raw/ (a deleted one reruns it, and then all are new),
    so a participant's sessions file is as new as its logs; and Snakemake finds the job of a
    requested file by trying the rule's outputs in turn, so each of the cohort's 1,531 logs as
    an input would cost the DAG about 3 s of CPU, growing with the square of the cohort."""
    root = raw_dir(cohort)
    return [f"{root}/{p}/{p}_sessions.tsv" for p in people]


def missing_raw_targets(cohort):
    """Targets that get a deleted raw file of a cohort the workflow writes itself (simulated
    or imported) written again: Snakemake reruns a job for a missing output only when the
    output is requested by the run's target (a missing intermediate file is left missing while
    what was made from it is up to date). The job writes all of its files, so one missing file
    of each job is enough: the simulation's first missing file, and each imported
    participant's (and the imported participants.tsv). Requesting every raw file instead
    would cost the DAG a search of the simulation's outputs per file (0.7 CPU-s for the 1,531
    files of the default cohort, growing with the square of its size); present files add
    nothing (their job is in the DAG through the stand-ins either way)."""
    root = raw_dir(cohort)
    if is_simulated(cohort):
        groups = [[f"{root}/{f}" for f in simulated_raw_files(cohort)]]
    elif is_imported(cohort):
        groups = [[f"{root}/participants.tsv"]] + [
            [f"{root}/{f}" for f in imported_raw_files(cohort, p)] for p in participants(cohort)
        ]
    else:
        return []
    missing = [next((f for f in files if not os.path.exists(f)), None) for files in groups]
    return [f for f in missing if f is not None]


def cohort_raw_inputs(wildcards):
    """What the cohort-level check reads: the directory listing and the participant tables
    (participants.tsv and the sessions files)."""
    if is_simulated(wildcards.cohort):
        return [f"{raw_dir(wildcards.cohort)}/participants.tsv"] + simulated_stand_ins(
            wildcards.cohort, participants(wildcards.cohort)
        )
    declared = declared_raw_files(wildcards.cohort)
    if declared is not None:
        tables = ("participants.tsv", "_sessions.tsv")
        return [f for f in declared if f.endswith(tables)]
    root = raw_dir(wildcards.cohort)
    files = [os.path.join(root, "participants.tsv")]
    files += sorted(glob.glob(os.path.join(root, "sub-*", "sub-*_sessions.tsv")))
    return [f for f in files if os.path.exists(f)]


def validated(wildcards):
    """Flag that the cohort passed validation: every cohort-level analysis waits for it, and
    reruns when it changes (a participant added, removed, or validated again)."""
    return f"results/{wildcards.cohort}/qc/validation.ok"


def conditions():
    return list(config["conditions"])


# --- batches of participants (very large cohorts; rule analyse_batch) ------------------------

TRAILING_NUMBER = re.compile(r"^sub-(.*?)(\d+)$")


def batch_of(participant):
    """The batch of a participant, from its id alone (config batching.size): sub-0137 with
    size 10 is in batch n13 (sub-0130 to sub-0139), sub-P0137 in batch Pn13; an id without a
    trailing number is a batch of its own (x<label>). The id alone decides, so a participant
    added later leaves every other participant's batch as it was."""
    m = TRAILING_NUMBER.match(participant)
    if m is None:
        return f"x{participant.removeprefix('sub-')}"
    return f"{m.group(1)}n{int(m.group(2)) // config['batching']['size']}"


def is_batched(cohort):
    """Whether the cohort's participants are analysed in batches (more than batching.above)."""
    return len(participants(cohort)) > config["batching"]["above"]


def batches(cohort):
    """Batch name -> its participants (in the cohort's order), batches in the order of their
    first participant."""
    out = {}
    for p in participants(cohort):
        out.setdefault(batch_of(p), []).append(p)
    return out


def batch_members(wildcards):
    members = batches(wildcards.cohort).get(wildcards.batch)
    if not members:
        raise ValueError(f"cohort {wildcards.cohort} has no participant in batch {wildcards.batch}")
    return members


def batch_raw_inputs(wildcards):
    """Raw files the batch's job reads: its participants' (never another participant's)."""
    files = []
    for p in batch_members(wildcards):
        files += participant_raw_inputs(SimpleNamespace(cohort=wildcards.cohort, participant=p))
    return sorted(set(files))


def identification_raw_inputs(wildcards):
    """Raw files an identification batch reads: its participants' files of the identification
    session (of a simulated cohort their sessions files, simulated_stand_ins)."""
    files = batch_raw_inputs(wildcards)
    if is_simulated(wildcards.cohort):
        return files
    session = config["sessions"]["identification"]
    return [f for f in files if f"{os.sep}{session}{os.sep}" in f]


def participant_outputs(pattern):
    """Input function: ``pattern`` (an output of analyse_participant, with {cohort} and
    {participant}: the run index or the evaluation features) for every participant; for a
    batched cohort the batches' files of that kind (rule analyse_batch), which hold the same
    rows and archives for their participants."""
    kind = "evaluation" if pattern.endswith("_evaluation.npz") else "index"

    def inputs(wildcards):
        cohort = wildcards.cohort
        if is_batched(cohort):
            suffix = "_evaluation.npz" if kind == "evaluation" else "_index.tsv"
            return [f"results/{cohort}/batches/{b}{suffix}" for b in batches(cohort)]
        return [pattern.format(cohort=cohort, participant=p) for p in participants(cohort)]

    return inputs


def identification_tables(kind):
    """Input function: the identification's ``kind`` table (frf, fits or diagnostics) of
    every identification batch of the cohort (rule identify_batch)."""

    def inputs(wildcards):
        return [
            f"results/{wildcards.cohort}/identification/batches/{b}_{kind}.tsv"
            for b in batches(wildcards.cohort)
        ]

    return inputs


def batch_validation(wildcards):
    """The validation of an identification batch's participants (their run indexes, or the
    analysis batch's): the identification starts after it, and only then."""
    if is_batched(wildcards.cohort):
        return [f"results/{wildcards.cohort}/batches/{wildcards.batch}_index.tsv"]
    return [f"results/{wildcards.cohort}/qc/participants/{p}.tsv" for p in batch_members(wildcards)]


def cohort_entry(cohort, participant):
    """A participant's entry of its cohort's participants.tsv, as the job that validates the
    participant checks it (bdft.io.check_participant_entry): the table's header and the
    participant's row (None: no such file or row). None for a cohort the workflow writes itself
    (simulated or imported: its validate_cohort checks the table it wrote). A param, so that an
    edit of the table reruns only the participants whose row changed."""
    if is_simulated(cohort) or is_imported(cohort):
        return None
    path = os.path.join(raw_dir(cohort), "participants.tsv")
    if not os.path.isfile(path):
        return {"columns": None, "row": None}
    with open(path, newline="", encoding="utf-8", errors="replace") as fh:
        reader = csv.DictReader(fh, delimiter="\t")
        rows = [r for r in reader if (r.get("participant_id") or "").strip() == participant]
        columns = list(reader.fieldnames or [])
    return {"columns": columns, "row": rows[0] if len(rows) == 1 else None}


def participant_results(cohort):
    """The per-participant and per-batch result files of a cohort (run indexes, evaluation
    features, the identification's tables): targets of their own, so that a deleted one is
    written again by the next run (Snakemake leaves a missing intermediate file missing while
    what was made from it is up to date)."""
    wildcards = SimpleNamespace(cohort=cohort)
    files = participant_outputs("results/{cohort}/qc/participants/{participant}.tsv")(wildcards)
    files += participant_outputs("results/{cohort}/qc/participants/{participant}_evaluation.npz")(
        wildcards
    )
    for kind in ("frf", "fits", "diagnostics"):
        files += identification_tables(kind)(wildcards)
    return files


def batch_figures(patterns, cohort):
    """The figures of each identification batch (``patterns`` with {cohort}, {batch},
    {condition}) for every batch and condition."""
    return [
        p.format(cohort=cohort, batch=b, condition=c)
        for p in patterns
        for b in batches(cohort)
        for c in conditions()
    ]


# --- the settings rules declare as params ----------------------------------------------------
# Each returns only the part of the config a rule reads, so that a changed setting reruns the
# jobs that read it and no other (tests/test_execution.py changes every key of the schema:
# test_a_changed_setting_reruns_exactly_the_rules_that_read_it).


def model_settings():
    """The active model structure and its bounds and starts (config model; Table 2)."""
    structure = config["model"]["structure"]
    return {
        "structure": structure,
        "structures": {structure: config["model"]["structures"][structure]},
    }


def forcing_path():
    """The design's forcing TSV: signals.forcing (relative to the working directory), or the
    thesis' Table 1 of this workflow's resources/design."""
    path = config["signals"].get("forcing")
    return THESIS_FORCING if path is None else os.path.normpath(path)


def signal_design():
    """The experiment's design (bdft.signals): T_m and the forcing table's rows. The rows
    themselves, not the file's name, are the param, so that an edited design file reruns
    every job that reads the design."""
    from bdft import signals

    return {
        "measurement_time_s": config["signals"]["measurement_time_s"],
        "forcing": signals.forcing_records(forcing_path()),
    }


def identification_settings():
    """What the identification of a run reads: model, fit, FRF and window settings, the
    conditions and the identification session (bdft.identification.IdentificationSettings)."""
    return {
        "model": model_settings(),
        # fit.low_vaf_pct (which runs the report lists, which failed fits the SA/OSFA means
        # leave out) and fit.include_failed_in_averages are the averaging's, not the fit's
        "fit": {
            k: v
            for k, v in config["fit"].items()
            if k not in ("low_vaf_pct", "include_failed_in_averages")
        },
        "frf": config["frf"],
        "signals": signal_design(),
        "conditions": config["conditions"],
        "sessions": {"identification": config["sessions"]["identification"]},
    }


def averaging_settings():
    """Which run fits enter the SA/OSFA means (bdft.models.classify_fits): fit.low_vaf_pct and
    fit.include_failed_in_averages."""
    return {
        "low_vaf_pct": config["fit"]["low_vaf_pct"],
        "include_failed": config["fit"]["include_failed_in_averages"],
    }


def simulation_settings():
    """What the simulator reads of the analysis config: signals, conditions, sessions, step."""
    return {
        "signals": signal_design(),
        "conditions": config["conditions"],
        "sessions": config["sessions"],
        "step": step_timing(),
    }


def step_timing():
    """The step task's dwell and endpoint window [s] (config step, without the choice of the
    endpoint SD, which only the step analysis reads)."""
    return {k: config["step"][k] for k in ("dwell_s", "endpoint_window_s")}


def participant_analysis_settings():
    """What the analysis of one participant reads, as the planning stage's pool analysis
    (bdft.power.pool_participant) takes it: validation, identification and step settings."""
    return {
        **identification_settings(),
        # which fits enter the pool members' SA (their failed fits are left out)
        "averaging": averaging_settings(),
        "qc": config["qc"],
        "sessions": config["sessions"],
        "step": step_timing(),
        "on_invalid_run": config["on_invalid_run"],
    }


def report_config(wildcards):
    """The config as the report shows it (provenance, thresholds, fit limits): every setting,
    and of the cohorts only this one (another cohort's settings do not change this report)."""
    # batching divides the same work into other jobs: it changes no result
    shown = {
        k: v for k, v in config.items() if k not in ("cohorts", "run_cohorts", "power", "batching")
    }
    shown["model"] = model_settings()
    shown["cohorts"] = {wildcards.cohort: cohort_source(wildcards.cohort)}
    return shown


def report_settings(cohort):
    """The config keys the report shows, in the shape of the config (bdft.report.ReportContext):
    the cohort's source, the conditions (order), the model structure and its fit limits, the
    VAF and bound thresholds of the fit, alpha and the hypotheses' thresholds, on_invalid_run."""
    structure = config["model"]["structure"]
    fit = config.get("fit", {})
    stats = config.get("stats", {})
    return {
        "cohorts": {cohort: config["cohorts"][cohort]},
        "conditions": {c: {} for c in config["conditions"]},
        "model": {
            "structure": structure,
            "structures": {structure: config["model"]["structures"][structure]},
        },
        "fit": {k: fit[k] for k in ("low_vaf_pct", "bound_tolerance") if k in fit},
        "stats": {k: stats[k] for k in ("alpha",) if k in stats},
        # the thresholds and margins of the H1-H3 decisions (the study report states them)
        "hypotheses": dict(config["hypotheses"]),
        "on_invalid_run": config.get("on_invalid_run", "error"),
        # issue 12: the tolerant QC's limits and the OSFA's treatment of diagnosed participants
        "qc": {
            k: config["qc"][k]
            for k in ("max_liftoff_s", "max_liftoff_fraction", "max_edge_fraction")
        },
        "models": {"osfa_exclude_diagnosed": config["models"]["osfa_exclude_diagnosed"]},
    }


# sha256 of the canonical JSON of the config the report shows (rule html_report's params); the
# one definition, which imports no numeric stack (the git commit is read by the report job).
from bdft.report.provenance import config_digest


def figure_settings():
    """The param ``figures`` of every figure rule: the formats each figure is written in, its
    print widths and the smallest text at print size (bdft.figures.common.save_figure)."""
    return dict(config["figures"])


def other_formats(name, png):
    """The declared outputs of a figure's other formats (config figures.formats beside the
    PNG ``png``, named <name>_<format>): every file a figure rule writes is an output."""
    return {
        f"{name}_{fmt}": str(png)[: -len(".png")] + f".{fmt}"
        for fmt in config["figures"]["formats"]
        if fmt != "png"
    }


def with_formats(outputs):
    """A figure rule's named outputs and, beside each PNG, its other formats (other_formats)."""
    out = dict(outputs)
    for name, path in outputs.items():
        if str(path).endswith(".png"):
            out.update(other_formats(name, path))
    return out


def cancellation_figures(figures):
    """The cancellation figures of a rule, every condition's, as report() outputs with
    {cohort}, named <figure>_<condition> (``figures``: name -> (report category, label,
    caption file)); one job draws a figure family for all conditions, one Python start."""
    return {
        f"{name}_{c}": report(
            f"results/{{cohort}}/cancellation/figures/{c}/{name}.png",
            caption=f"../../report/{caption}",
            category=category,
            subcategory=c,
            labels={"figure": label, "condition": c},
        )
        for c in conditions()
        for name, (category, label, caption) in figures.items()
    }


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
            f"{base}/identification/frequency_grid.tsv",
            f"{base}/identification/diagnostics.tsv",
            f"{base}/report/index.html",
        ]
        targets += [p.format(cohort=cohort) for p in IDENTIFICATION_OUTPUTS]
        targets += batch_figures(IDENTIFICATION_BATCH_OUTPUTS, cohort)
        targets += participant_results(cohort)
        targets += missing_raw_targets(cohort)
        # the report folder's copies of the files its pages link (rules report_files_*)
        targets += report_files(cohort)
        targets += [p.format(cohort=cohort) for p in CANCELLATION_OUTPUTS]
        if has_evaluation(cohort):
            targets += [p.format(cohort=cohort) for p in CANCELLATION_EVALUATION_OUTPUTS]
        targets.append(f"{base}/stats/hypotheses.tsv")
        if is_simulated(cohort):
            targets += [
                f"{base}/validation/recovery_summary.tsv",
                f"{base}/validation/recovery.png",
                f"{base}/validation/cost_comparison.tsv",
                f"{base}/validation/model_coverage.tsv",
            ]
            if has_evaluation(cohort):
                # the thesis bands the simulator was calibrated to, and where this cohort lands
                targets.append(f"{base}/validation/calibration.tsv")
    # every figure's other formats (figures.formats): requested, so that a format added to
    # the config is written by the next run
    return targets + with_other_formats(targets)


def with_other_formats(files):
    """The other formats (config figures.formats) of the PNG files among ``files``."""
    return [
        f[: -len(".png")] + f".{fmt}"
        for f in files
        if f.endswith(".png")
        for fmt in config["figures"]["formats"]
        if fmt != "png"
    ]


def table_targets():
    """The analysis' tables of every cohort in run_cohorts, without a figure or the report:
    the target of `snakemake tables` (a quick look at the numbers; the figure rules and
    html_report do not run)."""
    tables = [t for t in final_targets() if t.endswith((".tsv", ".npz"))]
    for cohort in run_cohorts():
        tables += missing_raw_targets(cohort)
        tables += report_inputs(SimpleNamespace(cohort=cohort))["tables"]
        tables.append(f"results/{cohort}/report/scorecard.tsv")
    return sorted(set(tables))


# --- Is the cohort a replication of the thesis? (rules scorecard and html_report) ------------

from bdft.report.replication import replication_summary


def replication(cohort):
    """Whether the cohort replicates the thesis' design, decided from the config and the
    sessions found (bdft.report.replication.design_differences: the signals and forcing file,
    the conditions, the evaluation session, the simulator design), never from its name:
    {"replication": bool, "differences": [...], "simulated": bool}. A param of rules scorecard
    and html_report: a replication gets the thesis scorecard, any other cohort a study report."""
    return replication_summary(config, cohort, has_evaluation(cohort), workdir=os.getcwd())


# --- Inputs of the scorecard (rule scorecard in report.smk) -------------------------------

from bdft.report.inputs import SCORECARD_EVALUATION_TABLES, SCORECARD_PAPER, SCORECARD_TABLES


def scorecard_inputs(wildcards):
    """Named inputs of the scorecard (report.smk): the result tables it reads (the lists of
    bdft.report.inputs; the evaluation tables only for a cohort with an evaluation session) and
    the thesis tables it compares against."""
    cohort = wildcards.cohort
    names = list(SCORECARD_TABLES)
    if has_evaluation(cohort):
        names += SCORECARD_EVALUATION_TABLES
    tables = [f"results/{cohort}/{n}" for n in names]
    paper = [os.path.join(PAPER_DIR, f"{n}.tsv") for n in SCORECARD_PAPER]
    return {
        "tables": [t for t in tables if _producible(t) or os.path.exists(t)],
        "paper": [f for f in paper if os.path.exists(f)],
    }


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
    "identification/excluded_fits.tsv",
    "identification/frequency_grid.tsv",
    "identification/pp_components.tsv",
    "cancellation/run_budget.tsv",
    "cancellation/run_budget_summary.tsv",
    "identification/diagnostics.tsv",
    "identification/diagnosed.tsv",
    "stats/correlations.tsv",
    "stats/session_change.tsv",
    "stats/hypotheses.tsv",
    "stats/mixed_model.tsv",
    "stats/decision_rules.tsv",
    "stats/margin_sensitivity.tsv",
]
REPORT_EVALUATION_TABLES = [
    "cancellation/pursuit.tsv",
    "cancellation/step_endpoints.tsv",
    "cancellation/gain_sweep.tsv",
    "cancellation/gain_optimum.tsv",
    "cancellation/delay_sensitivity.tsv",
    "cancellation/cross_run_mean.tsv",
]
REPORT_SIMULATED_TABLES = [
    "validation/recovery_summary.tsv",
    "validation/recovery.tsv",
    "validation/cost_comparison.tsv",
]
# The figure registry: the rules whose PNG outputs the report shows, and for which cohorts:
# "cohort" every cohort, "evaluation" a cohort with an evaluation session, "participant" one
# figure per participant and condition (in the batch directories for a batched cohort).
REPORT_FIGURE_RULES = {
    "plot_identification": "cohort",
    "plot_bode": "batch",
    "plot_cross_run": "cohort",
    "run_budget": "cohort",
    "plot_cancellation": "evaluation",
    "plot_stats": "cohort",
}


_OUTPUT_INDEX = {}


def _producible(path):
    """Whether a rule of this workflow (not html_report) can write ``path``, by the rules
    whose outputs' fixed parts fit the path (Snakemake's own index of them, built once the
    rules are defined), then those that write it."""
    from snakemake.output_index import OutputIndex

    rules_now = list(workflow.rules)
    if _OUTPUT_INDEX.get("n") != len(rules_now):
        _OUTPUT_INDEX.update(n=len(rules_now), index=OutputIndex(rules_now))
    return any(r.name != "html_report" for r in _OUTPUT_INDEX["index"].match_producers(path))


def report_figures(cohort):
    """Every figure of the rules of REPORT_FIGURE_RULES for a cohort: their PNG outputs, for
    every condition and participant; the evaluation rules' only for a cohort with an evaluation
    session."""
    files = []
    for rule, scope in REPORT_FIGURE_RULES.items():
        if scope == "evaluation" and not has_evaluation(cohort):
            continue
        patterns = [str(p) for p in getattr(rules, rule).output if str(p).endswith(".png")]
        if scope == "batch":
            files += batch_figures(patterns, cohort)
        else:
            files += [p.format(cohort=cohort, condition=c) for p in patterns for c in conditions()]
    return sorted(set(files))


def report_links(rule):
    """The files of a figure rule of REPORT_FIGURE_RULES that the report's pages link, and so
    keep a copy of in report/figures (bdft.report.figures.load_figures): name -> (the rule's
    output, the copy), as patterns with the rule's wildcards. A figure of a per-participant
    group (the gallery's Bode plots) as its PNG; every figure as its other formats
    (figures.formats)."""
    from bdft.report.figures import figure_group, report_file, stage_and_name

    links = {}
    for key, png in getattr(rules, rule).output.items():
        png = str(png)
        if not png.endswith(".png"):
            continue
        files = [png] if figure_group(stage_and_name(Path(png))[1]) else []
        files += [png[: -len(".png")] + f".{f}" for f in config["figures"]["formats"] if f != "png"]
        for f in files:
            links[f"{key}_{f.rsplit('.', 1)[1]}"] = (f, str(report_file(REPORT_FILES, f)))
    return links


# the report's own folder of the files its pages link (rules report_files_*, report.smk)
REPORT_FILES = "results/{cohort}/report/figures"


def report_files(cohort):
    """Every file of report/figures of a cohort (the outputs of the rules report_files_*):
    the links of the figure rules of REPORT_FIGURE_RULES that run for the cohort."""
    files = []
    for rule, scope in REPORT_FIGURE_RULES.items():
        if scope == "evaluation" and not has_evaluation(cohort):
            continue
        for _, target in report_links(rule).values():
            files += [
                target.format(cohort=cohort, batch=b, condition=c)
                for b in batches(cohort)
                for c in conditions()
            ]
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
        if has_evaluation(cohort):
            names.append("validation/calibration.tsv")
    tables = [f"{base}/{n}" for n in names]
    fits = identification_tables("fits")(wildcards)
    paper = sorted(glob.glob(os.path.join(PAPER_DIR, "*.tsv")))
    if not paper:
        raise ValueError(f"no thesis tables in {PAPER_DIR}: the report compares against them")
    return {
        "tables": [t for t in tables if _producible(t) or os.path.exists(t)],
        "fits": [f for f in fits if _producible(f) or os.path.exists(f)],
        "figures": report_figures(cohort),
        # the figures' other formats: the report puts them into report/figures and links them
        "figure_formats": with_other_formats(report_figures(cohort)),
        # the report folder's copies of the files the pages link (rules report_files_*)
        "files": report_files(cohort),
        "paper": paper,
    }


# --- the code each job runs (bdft.codeversion) -------------------------------------------


def code_digest(script):
    """The param ``code`` of a rule: the digest of its script (a path relative to the rule
    files, as in ``script:``) and of every bdft module the script imports, from their code
    without comments or docstrings; an edit of bdft/fit.py reruns the jobs that import it."""
    from bdft import codeversion

    return codeversion.code_digest(os.path.join(WORKFLOW_ROOT, "workflow", "rules", script))
