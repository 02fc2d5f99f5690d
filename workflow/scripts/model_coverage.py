"""Rule model_coverage: the SA and PP intervals of models.tsv against the simulator's truth
(bdft.validation.model_interval_coverage)."""

import pandas as pd
from bdft import io, validation
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    dtypes = {"participant_id": str, "session": str}
    truth = pd.read_csv(snakemake.input.truth, sep="\t", dtype=dtypes)
    est = pd.read_csv(snakemake.input.estimates, sep="\t", dtype=dtypes)
    models = pd.read_csv(snakemake.input.models, sep="\t", dtype=dtypes)
    cost = str(est["cost_function"].iloc[0]) if len(est) else "eq5"
    pseudo = validation.pseudo_truth_of(
        pd.read_csv(snakemake.input.pseudo_truth, sep="\t", dtype=dtypes), cost)
    intervals, summary = validation.model_interval_coverage(
        models, est, truth, pseudo, tuple(snakemake.params.levels))
    io.write_tsv(intervals, snakemake.output.intervals)
    io.write_tsv(summary, snakemake.output.summary)
    for row in summary.itertuples():
        log.info("%s %s %s: %d of %d intervals cover the mean truth (%d the pseudo-truth)",
                 row.level, row.condition, row.parameter, row.n_covered, row.n_intervals,
                 row.n_covered_pseudo_truth)
