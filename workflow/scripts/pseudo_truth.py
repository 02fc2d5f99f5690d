"""Rule pseudo_truth: per run and cost, the Eq. 4 set the estimator targets at the run's noise
level (bdft.validation.pseudo_true_parameters), for the recovery check and the cost comparison."""

import pandas as pd
from bdft import fit, io, validation
from bdft.runtime import participant_files, rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    dtypes = {"participant_id": str, "session": str}
    truth = pd.read_csv(snakemake.input.truth, sep="\t", dtype=dtypes)
    true_frf = pd.read_csv(snakemake.input.true_frf, sep="\t", dtype=dtypes)
    frf = pd.concat([pd.read_csv(f, sep="\t", dtype=dtypes)
                     for f in participant_files(snakemake.input.frf, "frf")])
    table = validation.pseudo_truth_table(true_frf, frf, truth, fit.COSTS,
                                          p.pseudo_truth["draws"], p.pseudo_truth["seed"])
    io.write_tsv(table, snakemake.output.table)
    log.info("pseudo-true values of %d runs for the costs %s (%d draws, seed %d)",
             table[validation.KEYS].drop_duplicates().shape[0], ", ".join(fit.COSTS),
             p.pseudo_truth["draws"], p.pseudo_truth["seed"])
