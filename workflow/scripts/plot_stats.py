"""Appendix C figures of every condition: thin wrapper around bdft.figures.stats."""

import pandas as pd
from bdft.figures import stats as figures
from bdft.figures.common import save_figure
from bdft.runtime import rule_logging


def save(fig, path):
    save_figure(fig, path, dpi=150, svg=bool(snakemake.params.svg))


with rule_logging(snakemake) as log:
    sessions = snakemake.params.sessions
    between = pd.read_csv(snakemake.input.between, sep="\t", dtype={"participant_id": str})
    correlations = pd.read_csv(snakemake.input.correlations, sep="\t")
    correlations["reason"] = correlations["reason"].fillna("")
    out = snakemake.output
    for condition in snakemake.params.conditions:
        save(figures.bdft_vs_anthropometrics(
            between, correlations, condition, "bdft_identification_pct",
            f"identification session ({sessions['identification']})"),
            out[f"bdft_identification_{condition}"])
        save(figures.bdft_vs_anthropometrics(
            between, correlations, condition, "bdft_evaluation_pct",
            f"evaluation session ({sessions['evaluation']})"), out[f"bdft_evaluation_{condition}"])
        save(figures.parameters_vs_bdft(between, correlations, condition),
             out[f"parameters_{condition}"])
        save(figures.session_change(
            between, correlations, condition,
            (sessions["identification"], sessions["evaluation"])),
            out[f"session_change_{condition}"])
        log.info("condition %s: wrote 4 figures", condition)
