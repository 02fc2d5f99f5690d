"""Rule plot_bode: the Bode plots of an identification batch's participants, one figure per
condition, from the identification's tables (each run fitted once, in identify_batch) and the
participants' SA models (models.tsv)."""

import numpy as np
import pandas as pd
from bdft import models
from bdft.figures import identification as figures
from bdft.figures.common import save_figure
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    frf = pd.read_csv(snakemake.input.frf, sep="\t", dtype={"participant_id": str, "session": str})
    table = pd.read_csv(snakemake.input.models, sep="\t", dtype={"participant_id": str})
    names = models.STRUCTURES[p.structure]
    own = models.native_columns(p.structure)
    sa = table[table["level"] == "SA"]
    for condition in p.conditions:
        rows = sa[sa["condition"] == condition]
        sa_models = {r["participant_id"]: {n: float(r[own[n]]) for n in names}
                     for r in rows.to_dict("records")}
        points = frf[frf["condition"] == condition] if len(frf) else frf
        # the axes of every batch alike: the SA models of the whole cohort (models.tsv)
        omega = np.logspace(np.log10(points["omega"].min() / 1.5),
                            np.log10(points["omega"].max() * 1.5), 200) if len(points) \
            else np.logspace(-1, 1.5, 200)
        limits = figures.bode_limits(sa_models, p.structure, omega)
        fig = figures.bode_grid_figure(points, sa_models, p.structure, condition,
                                       list(p.participants), limits=limits)
        # a grid of many participants for the gallery (the screen), not a figure for print
        save_figure(fig, snakemake.output[f"bode_{condition}"], dpi=110, settings=p.figures,
                    preset=None)
    log.info("Bode plots of %s, %s", ", ".join(p.participants), ", ".join(p.conditions))
