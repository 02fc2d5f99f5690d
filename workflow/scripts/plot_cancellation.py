"""Rules plot_cancellation and plot_cross_run: the figures of every condition.

The thesis' values of Fig. 14, 17 and 18 (resources/paper/reported_values.tsv, input
``paper``) are marked on those figures; params.figures: the formats written beside every PNG
and the print widths (bdft.figures.common.save_figure).
"""

import functools

import pandas as pd
from bdft.figures import cancellation as figures
from bdft.figures.common import save_figure, thesis_value
from bdft.runtime import rule_logging

#: The print width of each figure (a single or a double column); the others: double.
PRESETS = {"bdft_sessions": "single"}


@functools.cache
def table(name):
    return pd.read_csv(snakemake.input[name], sep="\t")


with rule_logging(snakemake) as log:
    # the cross-run matrices (plot_cross_run) or the evaluation figures (plot_cancellation)
    cross_run = any(key.startswith("cross_run_") for key in snakemake.output.keys())
    paper = None if cross_run else pd.read_csv(snakemake.input.paper, sep="\t")
    for condition in snakemake.params.conditions:

        def save(fig, name, condition=condition):
            save_figure(fig, snakemake.output[f"{name}_{condition}"], dpi=120,
                        settings=snakemake.params.figures, preset=PRESETS.get(name, "double"))

        def thesis(quantity, models, condition=condition):
            return {m: thesis_value(paper, quantity, condition, m) for m in models}

        if cross_run:
            scale = snakemake.params.colour_scale
            save(figures.cross_run_figure(table("cross_run"), condition, scale), "cross_run")
            log.info("cross-run matrices of %s written", condition)
            continue
        save(figures.psd_figure(table("psd"), condition), "psd")
        save(figures.reduction_figure(table("pursuit"), condition,
                                      thesis("pursuit_reduction_median_pct", ("SA", "OSFA"))),
             "reduction")
        save(figures.bdft_sessions_figure(table("sessions"), condition), "bdft_sessions")
        save(figures.delay_figure(table("delay"), condition), "delay")
        save(figures.step_trace_figure(table("trace"), condition, snakemake.params.dwell_s),
             "step_trace")
        save(figures.endpoint_sd_figure(
            table("endpoints"), condition,
            thesis("step_endpoint_sd_median_mm", ("off", "SA", "OSFA"))), "endpoint_sd")
        save(figures.gain_sweep_figure(
            table("sweep"), table("optimum"), condition,
            {"G": thesis_value(paper, "gain_sweep_optimal_gain", condition, "OSFA"),
             "decrease_pct": thesis_value(paper, "gain_sweep_sd_decrease_vs_off_pct", condition,
                                          "OSFA")}), "gain_sweep")
        log.info("figures of %s written", condition)
