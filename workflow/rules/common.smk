# Helpers shared by the rules: config validation, the cohorts and participants of the DAG,
# and input functions. Nothing here reads a simulator's truth.
import glob
import os
import re

from snakemake.utils import validate

validate(config, schema="../schemas/config.schema.yaml")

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
        if has_evaluation(cohort):
            targets += [
                f"{base}/cancellation/pursuit.tsv",
                f"{base}/cancellation/step_endpoints.tsv",
                f"{base}/cancellation/gain_sweep.tsv",
            ]
        targets.append(f"{base}/stats/hypotheses.tsv")
        if is_simulated(cohort):
            targets.append(f"{base}/validation/recovery_summary.tsv")
    return targets
