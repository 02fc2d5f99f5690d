"""Rule power_analysis: H2 power against the number of participants (bdft.power); with PP and
the number of identification runs as design variables (issue 15)."""

import time

import pandas as pd
from bdft import io, power
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    block = snakemake.params.power
    sa = pd.read_csv(snakemake.input.sa, sep="\t")
    lines = pd.read_csv(snakemake.input.lines, sep="\t")
    pools = power.build_pools(sa, lines, snakemake.params.conditions, snakemake.params.structure)
    log.info("pool: %d participants with every condition (%s)", len(next(iter(pools.values())).ids),
             ", ".join(pools))
    started = time.perf_counter()
    table = power.power_table(
        pools, block["n_participants"], block["n_cohorts"], block["seed"], snakemake.params.alpha,
        design=block["design"], evaluation=block["evaluation"], ci_method=block["ci_method"],
        log=log, margin_pp=snakemake.params.h2_margin_pp,
        pool_resamples=block["pool_resamples"])
    log.info("power table in %.1f s", time.perf_counter() - started)
    io.write_tsv(table, snakemake.output.power)
    io.write_tsv(power.pool_summary(pools, snakemake.params.alpha), snakemake.output.pool_summary)
    power.plot_power(table, snakemake.output.figure, target=block["target_power"])
    fits = pd.read_csv(snakemake.input.fits, sep="\t")
    bounds = snakemake.params.bounds
    run_pools = power.build_run_pools(fits, lines, snakemake.params.conditions,
                                      snakemake.params.structure,
                                      (bounds["lower"], bounds["upper"]),
                                      snakemake.params.bound_tolerance)
    most = int(min(int(p.runs.min()) for p in run_pools.values()))
    runs_grid = block.get("n_runs") or list(range(1, most + 1))
    started = time.perf_counter()
    runs_table = power.runs_power_table(
        run_pools, block["n_participants"], runs_grid, block["n_cohorts"], block["seed"],
        snakemake.params.alpha, model_names=block["models"], design=block["design"],
        evaluation=block["evaluation"], ci_method=block["ci_method"], log=log,
        margin_pp=snakemake.params.h2_margin_pp)
    log.info("power table by runs in %.1f s", time.perf_counter() - started)
    io.write_tsv(runs_table, snakemake.output.power_runs)
    power.plot_runs_power(runs_table, snakemake.output.runs_figure, target=block["target_power"])
