"""Rule validation_complete: the cohort's run index, its excluded runs, the validation flag."""

import pandas as pd
from bdft import io
from bdft.runtime import participant_files, rule_logging

with rule_logging(snakemake) as log:
    cohort = pd.read_csv(snakemake.input.cohort, sep="\t", dtype={"participant_id": str})
    indexes = [io.load_run_index(path) for path in
               participant_files(snakemake.input.participants, "index")]
    run_index = io.combine_run_indexes(indexes, list(cohort["participant_id"]))
    excluded = io.excluded_runs(run_index)
    for row in excluded.itertuples():
        log.warning("excluded %s %s run %02d (%s): %s", row.participant_id, row.session, row.run,
                    row.file, row.reason)
    io.write_tsv(run_index, snakemake.output.run_index)
    io.write_tsv(excluded, snakemake.output.excluded)
    n_ok = int((run_index["status"] == "ok").sum())
    summary = (f"participants\t{len(cohort)}\nruns\t{len(run_index)}\nok\t{n_ok}\n"
               f"excluded\t{len(excluded)}\n")
    with open(snakemake.output.flag, "w") as fh:
        fh.write(summary)
    log.info("cohort validated: %s", summary.replace("\n", "; ").replace("\t", " "))
