# Stage: qc (see docs/ARCHITECTURE.md). Validation of the raw logs (spec section 2) before any
# analysis: the cohort's structure once, every run of each participant in its own job, then a
# join into the cohort's run index. Nothing here writes outside results/<cohort>/qc/ (plus
# logs). The jobs are light and run inside the Snakemake process (`run:`, see common.smk).


# The cohort as a whole: participants.tsv and every sessions file have their required columns,
# the participants with logs are exactly those listed, every participant has the identification
# session, identifiers are plain letters and digits and every run file is named as in spec
# section 2. Any problem stops the workflow, whatever on_invalid_run says.
rule validate_cohort:
    input:
        raw=cohort_raw_inputs,
    output:
        cohort="results/{cohort}/qc/cohort.tsv",
    params:
        raw_dir=lambda wc: raw_dir(wc.cohort),
        sessions=config["sessions"],
    log:
        "results/{cohort}/logs/validate_cohort/validate_cohort.log",
    localrule: True
    threads: 1
    resources:
        mem_mb=500,
        runtime=10,
    run:
        run_job("validate_cohort", input, output, params, wildcards, log)


# One participant: every log is read once, fully, and checked against its sidecar (keys, task
# and axis agree with the file name, complete numeric columns without NaN or inf, time uniform
# at the sidecar's rate without duplicated or missing samples, the measurement window inside
# the run, positions on the screen, contact 0/1, bounded acceleration, the finger on the screen
# throughout the window). The result is the participant's run index; with on_invalid_run:
# exclude a faulty run is kept as 'excluded' with its reason. Of the valid logs, the job keeps
# what the analysis needs, so no later stage reads a raw log again: the measurement windows of
# the identification runs (input, acceleration, target) and the evaluation-session features
# (window spectra and time arrays of the pursuit runs, time arrays and endpoint windows of the
# step runs).
rule validate_participant:
    input:
        raw=participant_raw_inputs,
    output:
        index="results/{cohort}/qc/participants/{participant}.tsv",
        identification="results/{cohort}/qc/participants/{participant}_identification.npz",
        evaluation="results/{cohort}/qc/participants/{participant}_evaluation.npz",
    params:
        participant_dir=lambda wc: os.path.join(raw_dir(wc.cohort), wc.participant),
        qc=config["qc"],
        signals=config["signals"],
        conditions=config["conditions"],
        sessions=config["sessions"],
        step=config["step"],
        on_invalid_run=config["on_invalid_run"],
    log:
        "results/{cohort}/logs/validate_participant/{participant}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=15,
    run:
        run_job("validate_participant", input, output, params, wildcards, log)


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
    localrule: True
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    run:
        run_job("validation_complete", input, output, params, wildcards, log)
