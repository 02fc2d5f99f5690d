"""Rule analyse_batch: bdft.participant.analyse_participant for each participant of a batch, in
one job; each participant's files under the names rule analyse_participant gives them."""

import os

from bdft.participant import analyse_participant
from bdft.runtime import participant_paths, rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    root = snakemake.output[0]
    for participant in p.participants:
        settings = {**dict(p.items()), "participant_dir": os.path.join(p.raw_dir, participant)}
        paths = participant_paths(root, participant, p.conditions_list)
        for path in paths.values():
            os.makedirs(os.path.dirname(path), exist_ok=True)
        log.info("participant %s", participant)
        analyse_participant(participant, settings, paths, log)
    log.info("batch of %d participants: %s", len(p.participants), ", ".join(p.participants))
