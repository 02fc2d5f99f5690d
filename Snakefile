# bdft-repro: from per-run touchscreen logs to the report that decides H1-H3 of
# Khoshnewiszadeh (2020), "Model-based mitigation of biodynamic feedthrough".
import os

from snakemake.utils import min_version

min_version("9")

# Config layering: the settings default to the schema's (the thesis' values); the cohorts are
# either the user's own (`--configfile` or `--config` with `cohorts:`), and then only those, or,
# when the user names none, the default study of config.yaml (the simulated cohort of Part I).
# A user's mappings replace the defaults (conditions: {HOR: ...} analyses HOR only).
DEFAULT_STUDY = "cohorts" not in config
if DEFAULT_STUDY:

    configfile: os.path.join(workflow.basedir, "config.yaml")


report: "report/workflow.rst"


wildcard_constraints:
    cohort=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
    participant=r"sub-[A-Za-z0-9]+",
    condition=r"[A-Za-z0-9_]+",
    batch=r"[A-Za-z0-9]+",


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/import.smk"
include: "workflow/rules/qc.smk"
include: "workflow/rules/identification.smk"
include: "workflow/rules/cancellation.smk"
include: "workflow/rules/stats.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/validation.smk"
include: "workflow/rules/planning.smk"


rule all:
    default_target: True
    input:
        final_targets(),


# `snakemake tables`: every table of the analysis, without a figure or the report.
rule tables:
    input:
        table_targets(),
