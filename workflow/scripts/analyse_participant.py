"""Rule analyse_participant: one participant's logs validated (spec section 2), the evaluation
features kept, and its identification drawn as Bode plots: bdft.participant.analyse_participant."""

from bdft.participant import analyse_participant
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    analyse_participant(snakemake.wildcards.participant, snakemake.params, snakemake.output, log)
