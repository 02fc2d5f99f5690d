"""Rule import_participants_table: participants.tsv of an imported cohort."""

from pathlib import Path

from bdft import labimport
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    table = labimport.write_participants_table(
        snakemake.params.sheet, Path(snakemake.output[0]).parent,
        Path(snakemake.input.participants).resolve(),  # absolute: not relative to the sheet
        wanted=list(snakemake.params.participants),
        mapping=labimport.read_format(snakemake.input.format)["participants"])
    log.info("participants.tsv: %d participants", len(table))
