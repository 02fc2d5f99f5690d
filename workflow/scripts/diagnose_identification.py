"""Rule diagnose_identification: plausibility checks of every identified run (issue 12)."""

import logging
import os

import numpy as np
import pandas as pd
from bdft import diagnostics, fit, io, models

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO,
                    format="%(asctime)s %(levelname)s %(message)s")
log = logging.getLogger("diagnose_identification")


def read_all(paths):
    tables = [pd.read_csv(p, sep="\t", dtype={"participant_id": str, "session": str})
              for p in paths]
    tables = [t for t in tables if len(t)]
    return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()


try:
    structure = snakemake.params.structure
    conditions = snakemake.params.conditions
    fits = read_all(snakemake.input.fits)
    frf = read_all(snakemake.input.frf)
    fits = models.with_spec_parameters(fits, structure) if len(fits) else fits
    correlations = {}
    for path in snakemake.input.windows:
        # qc/participants/<participant>_identification.npz: the keys name no participant
        participant = os.path.basename(path).removesuffix("_identification.npz")
        with np.load(path, allow_pickle=False) as windows:
            for run in fits[fits["participant_id"] == participant].to_dict("records"):
                key = fit.window_key(run, "input")
                if key in windows:
                    ids = (run["participant_id"], run["session"], run["run"], run["condition"])
                    correlations[ids] = diagnostics.input_target_correlation(
                        windows[key], windows[fit.window_key(run, "target")])
    appendix_b = pd.read_csv(snakemake.input.appendix_b, sep="\t")
    table = diagnostics.plausibility_diagnostics(fits, frf, correlations, appendix_b,
                                                 dict(snakemake.params.settings),
                                                 dict(conditions))
    flagged = diagnostics.diagnosed(table, fits) if len(fits) else \
        pd.DataFrame(columns=list(diagnostics.DIAGNOSED_COLUMNS))
    io.write_tsv(table, snakemake.output.diagnostics)
    io.write_tsv(flagged, snakemake.output.diagnosed)
    log.info("%d runs checked, %d diagnostics, %d participant-conditions diagnosed",
             len(fits), len(table), len(flagged))
    for row in flagged.itertuples():
        log.warning("%s %s: %d of %d runs: %s", row.participant_id, row.condition,
                    row.n_runs_diagnosed, row.n_runs, row.likely_cause)
except Exception:
    log.exception("diagnose_identification failed")
    raise
