"""Rule import_participant: one participant of a lab's export in the raw-data contract."""

import time
from pathlib import Path

from bdft import labimport
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    participant = snakemake.wildcards.participant
    started = time.perf_counter()
    sheet = labimport.check_sheet_rows(list(snakemake.params.rows), snakemake.params.sheet)
    fmt = labimport.read_format(snakemake.input.format)
    # writes <raw>/<participant>/, the rule's output directory
    summary = labimport.import_participant(sheet, fmt, participant,
                                           Path(snakemake.output[0]).parent,
                                           snakemake.params.measurement_time_s, log)
    log.info("%s: %d runs imported in %.2f s", participant, len(summary),
             time.perf_counter() - started)
