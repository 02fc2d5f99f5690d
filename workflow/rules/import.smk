# Stage: io, importing a lab's own export (spec section 5, docs/import.md). Only cohorts whose
# source is `import: {runs: SHEET, format: FILE}`: the run sheet and format file are converted
# into results/<cohort>/raw/ in the layout of spec section 2, which every later stage reads
# as it reads any other cohort.


# One participant: every run of the sheet read with the format file's reader, its streams
# converted to contract units and the contract's screen frame, brought onto one uniform clock
# (acceleration band-limited, touch events held), and written as log + sidecar; plus the
# participant's sessions file. The participant's sheet rows are params (not the sheet file):
# adding a participant to the sheet imports that participant only.
# Every file written is a declared output, named from the sheet's rows as the DAG is built
# (common.smk imported_raw_files: session, task, axis and run give the file name of spec
# section 2). A participant's runs are their own, so each participant of an imported cohort
# has a rule of its own, import_participant_<cohort>_<participant>, one job: a deleted log is
# imported again, a run added to the sheet reimports its participant only. (A checkpoint or a
# manifest would leave the logs themselves undeclared: never rerun when deleted.)
for _cohort in [c for c in run_cohorts() if is_imported(c)]:
    for _participant in imported_participants(_cohort):

        rule import_participant:
            name:
                f"import_participant_{rule_name_part(_cohort)}_{rule_name_part(_participant)}"
            input:
                format=import_source(_cohort)["format"],
                sources=imported_source_files(
                    SimpleNamespace(cohort=_cohort, participant=_participant)
                ),
            output:
                # the paths themselves, no wildcards: Snakemake finds a requested log's rule
                # by its path (with wildcards, every participant's rule of that run's name)
                [
                    os.path.join(raw_dir(_cohort), f)
                    for f in imported_raw_files(_cohort, _participant)
                ],
            log:
                f"results/{_cohort}/logs/import_participant/{_participant}.log",
            benchmark:
                f"results/{_cohort}/benchmarks/import_participant/{_participant}.tsv"
            conda:
                "../envs/bdft.yaml"
            threads: 1
            resources:
                mem_mb=1000,
                runtime=10,
            params:
                participant=_participant,
                sheet=import_source(_cohort)["runs"],
                rows=import_sheet_rows(_cohort, _participant),
                participant_dir=os.path.join(raw_dir(_cohort), _participant),
                measurement_time_s=config["signals"]["measurement_time_s"],
                code=code_digest("../scripts/import_participant.py"),
            script:
                "../scripts/import_participant.py"


# The imported cohort's participants.tsv: the participants table beside the sheet (the lab's
# own columns and values mapped by the format file's `participants` block onto spec section 2's),
# the sheet's participants only, each of them listed.
rule import_participants_table:
    input:
        format=lambda wc: import_source(wc.cohort)["format"],
        participants=lambda wc: os.path.join(
            os.path.dirname(import_source(wc.cohort)["runs"]),
            import_source(wc.cohort).get("participants", "participants.tsv"),
        ),
    output:
        "results/{cohort}/raw/participants.tsv",
    log:
        "results/{cohort}/logs/import_participants_table/import_participants_table.log",
    benchmark:
        "results/{cohort}/benchmarks/import_participants_table.tsv"
    # only the imported cohorts (a simulated cohort's participants.tsv is its simulation's)
    wildcard_constraints:
        cohort=one_of([c for c in config["cohorts"] if is_imported(c)]),
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        sheet=lambda wc: import_source(wc.cohort)["runs"],
        participants=lambda wc: imported_participants(wc.cohort),
        code=code_digest("../scripts/import_participants_table.py"),
    script:
        "../scripts/import_participants_table.py"
