"""Rule import_participant: one participant of a lab's export in the raw-data contract."""

import time
from pathlib import Path

from bdft import labimport
from bdft.runtime import check_declared, clear_folder, rule_logging

with rule_logging(snakemake) as log:
    participant = snakemake.params.participant
    started = time.perf_counter()
    sheet = labimport.check_sheet_rows(list(snakemake.params.rows), snakemake.params.sheet)
    fmt = labimport.read_format(snakemake.input.format)
    # writes <raw>/<participant>/, this job's alone: no run of an earlier sheet is left there
    folder = Path(snakemake.params.participant_dir)
    clear_folder(folder)
    try:
        summary = labimport.import_participant(sheet, fmt, participant, folder.parent,
                                               snakemake.params.measurement_time_s, log)
        check_declared(folder, snakemake.output)
    except Exception:
        clear_folder(folder)  # no part of the participant is left behind
        raise
    log.info("%s: %d runs imported in %.2f s", participant, len(summary),
             time.perf_counter() - started)
