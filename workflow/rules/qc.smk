# Stage: qc (see docs/ARCHITECTURE.md). Validation of the raw logs (spec section 2) before any
# analysis: the cohort's structure once, then every run of each participant inside that
# participant's job (analyse_participant, identification.smk), then a join into the cohort's
# run index. Nothing here writes outside results/<cohort>/qc/ (plus logs and benchmarks).


# The cohort as a whole: participants.tsv and every sessions file have their required columns,
# the participants with logs are exactly those listed, every participant has the identification
# session, identifiers are plain letters and digits and every run file is named as in spec
# section 2. Any problem stops the workflow, whatever on_invalid_run says.
rule validate_cohort:
    input:
        raw=cohort_raw_inputs,
    output:
        cohort="results/{cohort}/qc/cohort.tsv",
    log:
        "results/{cohort}/logs/validate_cohort/validate_cohort.log",
    benchmark:
        "results/{cohort}/benchmarks/validate_cohort.tsv"
    # seconds of pandas: on a cluster not worth a submission
    localrule: True
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=10,
    params:
        raw_dir=lambda wc: raw_dir(wc.cohort),
        identification_session=config["sessions"]["identification"],
        code=code_digest("../scripts/validate_cohort.py"),
    script:
        "../scripts/validate_cohort.py"


# The cohort passed validation: the participants' run indexes joined into one table, the
# excluded runs listed with their reasons, and the flag that analysis rules wait for.
rule validation_complete:
    input:
        cohort="results/{cohort}/qc/cohort.tsv",
        participants=participant_outputs("results/{cohort}/qc/participants/{participant}.tsv"),
    output:
        run_index="results/{cohort}/qc/run_index.tsv",
        excluded="results/{cohort}/qc/excluded_runs.tsv",
        flag="results/{cohort}/qc/validation.ok",
    log:
        "results/{cohort}/logs/validation_complete/validation_complete.log",
    benchmark:
        "results/{cohort}/benchmarks/validation_complete.tsv"
    localrule: True
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        code=code_digest("../scripts/validation_complete.py"),
    script:
        "../scripts/validation_complete.py"
