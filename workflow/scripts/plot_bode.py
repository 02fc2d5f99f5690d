"""Rule plot_bode: one participant's Bode plots (FRF points and SA model), one per condition."""

import pandas as pd
from bdft import models
from bdft.figures import identification as figs
from bdft.figures.common import save_figure
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    structure = snakemake.params.structure
    names = models.STRUCTURES[structure]
    participant = snakemake.wildcards.participant
    dtypes = {"participant_id": str, "session": str}
    frf = pd.read_csv(snakemake.input.frf, sep="\t", dtype=dtypes)
    fits = pd.read_csv(snakemake.input.fits, sep="\t", dtype=dtypes)
    sa = models.subject_average(fits, names) if len(fits) else pd.DataFrame(columns=["condition"])
    for condition in snakemake.params.conditions:
        points = frf[frf["condition"] == condition] if len(frf) else frf
        row = sa[sa["condition"] == condition]
        params = None if row.empty else {n: float(row.iloc[0][n]) for n in names}
        fig = figs.bode_figure(points, params, None, structure, participant, condition)
        save_figure(fig, snakemake.output[condition], dpi=110, svg=bool(snakemake.params.svg))
        log.info("%s %s: %d runs", participant, condition, points["run"].nunique() if len(points) else 0)
