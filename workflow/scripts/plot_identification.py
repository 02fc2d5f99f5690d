"""Rule plot_identification: Fig. 6 per participant and condition, Fig. 11, Fig. 12."""

import os

import matplotlib.pyplot as plt
import pandas as pd
from bdft import models
from bdft.figures import identification as figs
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    structure = snakemake.params.structure
    conditions = list(snakemake.params.conditions)
    names = list(models.STRUCTURES[structure])
    own = models.native_columns(structure)
    table = pd.read_csv(snakemake.input.models, sep="\t", dtype={"participant_id": str})

    def params_of(level, pid, cond):
        row = table[(table["level"] == level) & (table["participant_id"] == pid)
                    & (table["condition"] == cond)]
        return None if row.empty else {n: float(row.iloc[0][own[n]]) for n in names}

    os.makedirs(snakemake.output.bode, exist_ok=True)
    n = 0
    for path in snakemake.input.frf:
        frf = pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str})
        for (pid, cond), d in frf.groupby(["participant_id", "condition"], sort=True):
            fig = figs.bode_figure(d, params_of("SA", pid, cond), params_of("OSFA", "all", cond),
                                   structure, pid, cond)
            out = os.path.join(snakemake.output.bode, cond, f"{pid}.png")
            os.makedirs(os.path.dirname(out), exist_ok=True)
            fig.savefig(out, dpi=110)
            plt.close(fig)
            n += 1
    log.info("Fig. 6: %d Bode plots", n)
    vaf = pd.read_csv(snakemake.input.model_vaf, sep="\t", dtype={"participant_id": str})
    fig = figs.vaf_figure(vaf, conditions)
    fig.savefig(snakemake.output.vaf, dpi=120)
    plt.close(fig)
    fig = figs.parameter_figure(table, conditions)
    fig.savefig(snakemake.output.parameters, dpi=120)
    plt.close(fig)
    log.info("Fig. 11 and Fig. 12 written")
