# Stage: qc (see docs/ARCHITECTURE.md). Validation of the raw logs (spec section 2) before any
# analysis: the cohort's structure once, every run of each participant in its own job, then a
# local join into the cohort's run index. Nothing here writes outside results/<cohort>/qc/
# (plus logs and benchmarks).


# The cohort as a whole: participants.tsv and every sessions file have their required columns,
# the participants with logs are exactly those listed, every participant has the identification
# session, identifiers are plain letters and digits and every run file is named as in spec
# section 2. Any problem stops the workflow, whatever on_invalid_run says.
rule validate_cohort:
    input:
        cohort_raw_inputs,
    output:
        "results/{cohort}/qc/cohort.tsv",
    params:
        raw_dir=lambda wc: raw_dir(wc.cohort),
        sessions=config["sessions"],
        on_invalid_run=config["on_invalid_run"],
    log:
        "results/{cohort}/logs/validate_cohort/validate_cohort.log",
    benchmark:
        "results/{cohort}/benchmarks/validate_cohort/validate_cohort.tsv"
    threads: 1
    conda:
        "../envs/bdft.yaml"
    resources:
        mem_mb=500,
        runtime=10,
    script:
        "../scripts/validate_cohort.py"


# One participant: every log is read fully and checked against its sidecar (keys, task and axis
# agree with the file name, complete numeric columns without NaN or inf, time uniform at the
# sidecar's rate without duplicated or missing samples, the measurement window inside the run,
# positions on the screen, contact 0/1, bounded acceleration, the finger on the screen
# throughout the window). The result is the participant's run index; with
# on_invalid_run: exclude a faulty run is kept as 'excluded' with its reason.
rule validate_participant:
    input:
        participant_raw_inputs,
    output:
        "results/{cohort}/qc/participants/{participant}.tsv",
    params:
        participant_dir=lambda wc: os.path.join(raw_dir(wc.cohort), wc.participant),
        qc=config["qc"],
        signals=config["signals"],
        conditions=config["conditions"],
        on_invalid_run=config["on_invalid_run"],
    log:
        "results/{cohort}/logs/validate_participant/{participant}.log",
    benchmark:
        "results/{cohort}/benchmarks/validate_participant/{participant}.tsv"
    threads: 1
    conda:
        "../envs/bdft.yaml"
    resources:
        mem_mb=1000,
        runtime=15,
    script:
        "../scripts/validate_participant.py"


localrules:
    validation_complete,


# The cohort passed validation: the participants' run indexes joined into one table, the
# excluded runs listed with their reasons, and the flag that analysis rules wait for.
rule validation_complete:
    input:
        cohort="results/{cohort}/qc/cohort.tsv",
        participants=for_each_participant("results/{cohort}/qc/participants/{participant}.tsv"),
    output:
        run_index="results/{cohort}/qc/run_index.tsv",
        excluded="results/{cohort}/qc/excluded_runs.tsv",
        flag="results/{cohort}/qc/validation.ok",
    log:
        "results/{cohort}/logs/validation_complete/validation_complete.log",
    threads: 1
    conda:
        "../envs/bdft.yaml"
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/validation_complete.py"
