"""Rule validate_cohort: the structural checks of a whole cohort (bdft.io.scan_cohort)."""

from bdft import io
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    raw_dir = snakemake.params.raw_dir
    required = [snakemake.params.identification_session]
    log.info("validating the structure of cohort %s (required sessions: %s)", raw_dir, required)
    participants, sessions, files = io.scan_cohort(raw_dir, sessions_required=required)
    log.info("%d participants, %d sessions, %d runs", len(participants), len(sessions), len(files))
    io.write_tsv(participants, snakemake.output.cohort)
