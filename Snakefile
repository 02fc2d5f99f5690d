# bdft-repro: from per-run touchscreen logs to the report that decides H1-H3 of
# Khoshnewiszadeh (2020), "Model-based mitigation of biodynamic feedthrough".
from snakemake.utils import min_version

min_version("9")


configfile: "config.yaml"


report: "report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/qc.smk"
include: "workflow/rules/identification.smk"
include: "workflow/rules/cancellation.smk"
include: "workflow/rules/stats.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/validation.smk"
include: "workflow/rules/planning.smk"


rule all:
    input:
        final_targets(),
    default_target: True
