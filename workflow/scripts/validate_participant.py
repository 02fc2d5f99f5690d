"""Rule validate_participant: reads and checks every run of one participant; writes its run index."""

import time

from bdft import io
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    participant = snakemake.wildcards.participant
    directory = snakemake.params.participant_dir
    settings = {key: snakemake.params[key] for key in ("qc", "signals", "conditions")}
    started = time.perf_counter()
    index = io.validate_participant_runs(directory, participant, settings,
                                         on_invalid=snakemake.params.on_invalid_run)
    elapsed = time.perf_counter() - started
    for run in index[index["status"] == "excluded"].itertuples():
        log.warning("excluded %s run %02d: %s: %s", run.session, run.run, run.invalid_file, run.reason)
    n_ok = int((index["status"] == "ok").sum())
    log.info("%s: %d runs validated (%d ok, %d excluded) in %.2f s",
             participant, len(index), n_ok, len(index) - n_ok, elapsed)
    io.write_tsv(index, snakemake.output[0])
