"""Rule analyse_participant: one participant's entry and logs validated (spec section 2) and
the evaluation features kept: bdft.participant.analyse_participant."""

from bdft.participant import analyse_participant
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    analyse_participant(snakemake.wildcards.participant, snakemake.params, snakemake.output, log)
