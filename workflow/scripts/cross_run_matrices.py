"""Rule cross_run_matrices: Eq. 5.8 for every identification run model x run (bdft.cancel)."""

import pandas as pd
from bdft import cancel
from bdft.runtime import participant_files, rule_logging


def read_all(paths):
    return pd.concat([pd.read_csv(p, sep="\t") for p in paths], ignore_index=True)


with rule_logging(snakemake) as log:
    p = snakemake.params
    frf = read_all(participant_files(snakemake.input.frf, "frf"))
    fits = read_all(participant_files(snakemake.input.fits, "fits"))
    frf, fits = (d[d["session"] == p.session] if "session" in d else d for d in (frf, fits))
    models = pd.read_csv(snakemake.input.models, sep="\t")
    long, mean = cancel.cross_run_tables(frf, fits, models, p.structure, p.conditions,
                                         p.centres)
    log.info("%d matrix cells of %d participants", len(long), long["participant_id"].nunique())
    long.to_csv(snakemake.output.long, sep="\t", index=False, float_format="%.10g")
    mean.to_csv(snakemake.output.mean, sep="\t", index=False, float_format="%.10g")
