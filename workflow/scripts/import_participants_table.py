"""Rule import_participants_table: participants.tsv of an imported cohort."""

import logging
from pathlib import Path

from bdft import labimport

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO,
                    format="%(asctime)s %(levelname)s %(message)s")
log = logging.getLogger("import_participants_table")
try:
    table = labimport.write_participants_table(
        snakemake.params.sheet, Path(snakemake.output[0]).parent,
        Path(snakemake.input.participants).resolve(),  # absolute: not relative to the sheet
        wanted=list(snakemake.params.participants))
    log.info("participants.tsv: %d participants", len(table))
except Exception:
    log.exception("import failed")
    raise
