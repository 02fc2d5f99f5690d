"""Appendix C figures of one condition: thin wrapper around bdft.figures.stats."""

import pandas as pd
from bdft.figures import stats as figures
from bdft.figures.common import save_figure
from bdft.runtime import rule_logging


def save(fig, path):
    save_figure(fig, path, dpi=150, settings=snakemake.params.figures)


with rule_logging(snakemake) as log:
    sessions = snakemake.params.sessions
    condition = snakemake.wildcards.condition
    between = pd.read_csv(snakemake.input.between, sep="\t", dtype={"participant_id": str})
    # reason is empty where r was computed: read as text, not as a column of NaN
    correlations = pd.read_csv(snakemake.input.correlations, sep="\t", dtype={"reason": str})
    correlations["reason"] = correlations["reason"].fillna("")
    out = snakemake.output
    save(figures.bdft_vs_anthropometrics(
        between, correlations, condition, "bdft_identification_pct",
        f"identification session ({sessions['identification']})"), out.bdft_identification)
    save(figures.bdft_vs_anthropometrics(
        between, correlations, condition, "bdft_evaluation_pct",
        f"evaluation session ({sessions['evaluation']})"), out.bdft_evaluation)
    save(figures.parameters_vs_bdft(between, correlations, condition), out.parameters)
    save(figures.session_change(between, correlations, condition,
                                (sessions["identification"], sessions["evaluation"])),
         out.session_change)
    log.info("condition %s: wrote 4 figures", condition)
