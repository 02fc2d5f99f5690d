"""Rule identify_batch: the identification of a batch of participants (their identification
logs validated, FRF Eq. 3, all runs fitted in one batch, Eq. 5, plausibility checks):
bdft.participant.identify_batch."""

from bdft.participant import identify_batch
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    identify_batch(list(snakemake.params.participants), snakemake.params, snakemake.output,
                   snakemake.input.appendix_b, log)
