"""Rule plot_identification: Fig. 6 (first participant, SA, OSFA and PP), Fig. 11, Fig. 12."""


import pandas as pd
from bdft import models
from bdft.figures import identification as figs
from bdft.figures.common import save_figure
from bdft.runtime import participant_files, rule_logging

with rule_logging(snakemake) as log:
    structure = snakemake.params.structure
    settings = snakemake.params.figures
    conditions = list(snakemake.params.conditions)
    names = list(models.STRUCTURES[structure])
    own = models.native_columns(structure)
    table = pd.read_csv(snakemake.input.models, sep="\t", dtype={"participant_id": str})

    def params_of(level, pid, cond):
        row = table[(table["level"] == level) & (table["participant_id"] == pid)
                    & (table["condition"] == cond)]
        return None if row.empty else {n: float(row.iloc[0][own[n]]) for n in names}

    # Fig. 6: the cohort's first participant (the thesis shows Subject 1)
    first = pd.read_csv(participant_files(snakemake.input.frf, "frf")[0], sep="\t",
                        dtype={"participant_id": str, "session": str})
    pid = snakemake.params.first_participant  # in the first identification batch
    first = first[first["participant_id"] == pid] if len(first) else first
    for cond in conditions:
        d = first[first["condition"] == cond] if len(first) else first
        fig = figs.bode_figure(d, params_of("SA", pid, cond), params_of("OSFA", "all", cond),
                               structure, pid, cond, pp_params=params_of("PP", pid, cond))
        save_figure(fig, snakemake.output[f"fig6_{cond}"], dpi=110, settings=settings)
    log.info("Fig. 6: %s, %d conditions", pid, len(conditions))
    vaf = pd.read_csv(snakemake.input.model_vaf, sep="\t", dtype={"participant_id": str})
    save_figure(figs.vaf_figure(vaf, conditions), snakemake.output.vaf, dpi=120,
                settings=settings)
    save_figure(figs.parameter_figure(table, conditions), snakemake.output.parameters, dpi=120,
                settings=settings)
    log.info("Fig. 11 and Fig. 12 written")
