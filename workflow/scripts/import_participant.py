"""Rule import_participant: one participant of a lab's export in the raw-data contract."""

import logging
import time
from pathlib import Path

from bdft import labimport

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO,
                    format="%(asctime)s %(levelname)s %(message)s")
log = logging.getLogger("import_participant")
try:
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
except Exception:
    log.exception("import failed")
    raise
