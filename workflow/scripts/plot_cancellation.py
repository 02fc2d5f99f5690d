"""Rules plot_cancellation and plot_cross_run: the figures of one condition."""

import matplotlib.pyplot as plt
import pandas as pd
from bdft.figures import cancellation as figures
from bdft.runtime import rule_logging


def table(name):
    return pd.read_csv(snakemake.input[name], sep="\t")


def save(fig, name):
    fig.savefig(snakemake.output[name], dpi=120)
    plt.close(fig)


with rule_logging(snakemake) as log:
    condition = snakemake.wildcards.condition
    # the cross-run matrices (plot_cross_run) or the evaluation figures (plot_cancellation)
    if "cross_run" in snakemake.output.keys():
        scale = snakemake.params.colour_scale
        save(figures.cross_run_figure(table("cross_run"), condition, scale), "cross_run")
    else:
        save(figures.psd_figure(table("psd"), condition), "psd")
        save(figures.reduction_figure(table("pursuit"), condition), "reduction")
        save(figures.bdft_sessions_figure(table("sessions"), condition), "bdft_sessions")
        save(figures.delay_figure(table("delay"), condition), "delay")
        save(figures.step_trace_figure(table("trace"), condition, snakemake.params.dwell_s),
             "step_trace")
        save(figures.endpoint_sd_figure(table("endpoints"), condition), "endpoint_sd")
        save(figures.gain_sweep_figure(table("sweep"), table("optimum"), condition), "gain_sweep")
    log.info("figures of %s written", condition)
