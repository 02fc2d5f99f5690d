"""Rule power_analysis: H2 power against the number of participants (bdft.power)."""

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
        log=log)
    log.info("power table in %.1f s", time.perf_counter() - started)
    io.write_tsv(table, snakemake.output.power)
    io.write_tsv(power.pool_summary(pools, snakemake.params.alpha), snakemake.output.pool_summary)
    power.plot_power(table, snakemake.output.figure, target=block["target_power"])
