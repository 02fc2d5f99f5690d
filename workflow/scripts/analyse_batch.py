"""Rule analyse_batch: bdft.participant.validate_participant for each participant of a batch,
in one job; the batch's run indexes in one table, its evaluation features in one archive."""

import os

from bdft import cancel, io, participant
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    indexes, archives = [], {}
    for pid in p.participants:
        settings = {**dict(p.items()), "participant_dir": os.path.join(p.raw_dir, pid),
                    "cohort_entry": p.cohort_entries[pid]}
        log.info("participant %s", pid)
        index, archives[pid] = participant.validate_participant(pid, settings, log)
        indexes.append(index)
    io.write_tsv(participant.batch_table(indexes), snakemake.output.index)
    participant.write_npz(snakemake.output.evaluation, cancel.batch_features_archive(archives))
    log.info("batch of %d participants: %s", len(p.participants), ", ".join(p.participants))
