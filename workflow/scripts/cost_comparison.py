"""Rule cost_comparison: the cohort fitted with both costs (Eq. 5 and ML) against the truth,
each participant's runs refitted as one batch."""

import pandas as pd
from bdft import fit, io, validation
from bdft.runtime import participant_files, rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    dtypes = {"participant_id": str, "session": str}
    truth = pd.read_csv(snakemake.input.truth, sep="\t", dtype=dtypes)
    pseudo_truth = pd.read_csv(snakemake.input.pseudo_truth, sep="\t", dtype=dtypes)
    frfs = [pd.read_csv(f, sep="\t", dtype=dtypes)
            for f in participant_files(snakemake.input.frf, "frf")]
    recoveries = {}
    for cost in fit.COSTS:
        settings = fit.FitSettings.from_config({"model": p.model, "fit": {**p.fit, "cost": cost}})
        # each participant's runs refitted as one batch, as in their identification
        runs = validation.refit_participants(frfs, settings, p.fit["low_vaf_pct"])
        # each cost's SEs against the value that cost targets (bdft.validation)
        pseudo = validation.pseudo_truth_of(pseudo_truth, cost)
        recoveries[cost] = validation.recovery_table(runs, truth, p.confidence, pseudo)
        log.info("%s: %d runs, %d degenerate, %d failed", cost, len(runs),
                 int(runs["degenerate"].sum()), int(runs["failed"].sum()))
    table = validation.cost_comparison(recoveries, p.gross_error, p.gross_z)
    io.write_tsv(table, snakemake.output.comparison)
    log.info("cost comparison:\n%s", table.to_string(index=False))
