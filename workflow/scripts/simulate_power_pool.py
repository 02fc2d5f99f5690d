"""Rule simulate_power_pool: the pool of simulated participants of a power analysis."""

from bdft import power, simulate
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    sim = power.simulator_config(snakemake.params.power)
    sim["options"] = {**sim["options"], "n_jobs": snakemake.threads}
    log.info("pool: %s", sim)
    simulate.simulate_cohort(sim, snakemake.output.raw, snakemake.params.truth_dir,
                             snakemake.params.analysis)
    log.info("wrote %d participants to %s", sim["n_participants"], snakemake.output.raw)
