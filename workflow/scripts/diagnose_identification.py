"""Rule diagnose_identification: plausibility checks of every identified run (issue 12)."""

import pandas as pd
from bdft import diagnostics, io, models
from bdft.runtime import rule_logging


def read_all(paths):
    tables = [pd.read_csv(p, sep="\t", dtype={"participant_id": str, "session": str})
              for p in paths]
    tables = [t for t in tables if len(t)]
    return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()


with rule_logging(snakemake) as log:
    structure = snakemake.params.structure
    fits = read_all(snakemake.input.fits)
    frf = read_all(snakemake.input.frf)
    fits = models.with_spec_parameters(fits, structure) if len(fits) else fits
    appendix_b = pd.read_csv(snakemake.input.appendix_b, sep="\t")
    # the touch/target correlation is a column of the fits (rule analyse_participant)
    table = diagnostics.plausibility_diagnostics(fits, frf, None, appendix_b,
                                                 dict(snakemake.params.settings),
                                                 dict(snakemake.params.conditions))
    flagged = diagnostics.diagnosed(table, fits) if len(fits) else \
        pd.DataFrame(columns=list(diagnostics.DIAGNOSED_COLUMNS))
    io.write_tsv(table, snakemake.output.diagnostics)
    io.write_tsv(flagged, snakemake.output.diagnosed)
    log.info("%d runs checked, %d diagnostics, %d participant-conditions diagnosed",
             len(fits), len(table), len(flagged))
    for row in flagged.itertuples():
        log.warning("%s %s: %d of %d runs: %s", row.participant_id, row.condition,
                    row.n_runs_diagnosed, row.n_runs, row.likely_cause)
