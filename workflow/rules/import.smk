# Stage: io, importing a lab's own export (spec section 5, docs/import.md). Only cohorts whose
# source is `import: {runs: SHEET, format: FILE}`: the run sheet and format file are converted
# into results/<cohort>/raw/ in the layout of spec section 2, which every later stage reads
# as it reads any other cohort.


# One participant: every run of the sheet read with the format file's reader, its streams
# converted to contract units and the contract's screen frame, brought onto one uniform clock
# (acceleration band-limited, touch events held), and written as log + sidecar; plus the
# participant's sessions file. The participant's sheet rows are params (not the sheet file):
# adding a participant to the sheet imports that participant only.
rule import_participant:
    input:
        format=lambda wc: import_source(wc.cohort)["format"],
        sources=imported_source_files,
    output:
        directory("results/{cohort}/raw/{participant}"),
    log:
        "results/{cohort}/logs/import_participant/{participant}.log",
    benchmark:
        "results/{cohort}/benchmarks/import_participant/{participant}.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        sheet=lambda wc: import_source(wc.cohort)["runs"],
        rows=lambda wc: import_sheet_rows(wc.cohort, wc.participant),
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
