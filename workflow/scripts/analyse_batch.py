"""Rule analyse_batch: bdft.participant.analyse_participant for each participant of a batch, in
one job; the batch's run indexes in one table, its evaluation features in one archive."""

import os
import tempfile

import numpy as np
from bdft import cancel, io, participant
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    indexes, archives = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for pid in p.participants:
            settings = {**dict(p.items()), "participant_dir": os.path.join(p.raw_dir, pid),
                        "cohort_entry": p.cohort_entries[pid]}
            paths = {"index": os.path.join(tmp, f"{pid}.tsv"),
                     "evaluation": os.path.join(tmp, f"{pid}_evaluation.npz")}
            log.info("participant %s", pid)
            participant.analyse_participant(pid, settings, paths, log)
            indexes.append(io.load_run_index(paths["index"]))
            with np.load(paths["evaluation"], allow_pickle=False) as z:
                archives[pid] = {k: z[k] for k in z.files}
    io.write_tsv(participant.batch_table(indexes), snakemake.output.index)
    participant.write_npz(snakemake.output.evaluation, cancel.batch_features_archive(archives))
    log.info("batch of %d participants: %s", len(p.participants), ", ".join(p.participants))
