"""Rule simulate_power_pool: the pool of simulated participants of a power analysis."""

from bdft import power, simulate
from bdft.runtime import clear_folder, rule_logging

with rule_logging(snakemake) as log:
    sim = power.simulator_config(snakemake.params.power)
    sim["options"] = {**sim["options"], "n_jobs": snakemake.threads}
    log.info("pool: %s", sim)
    raw = snakemake.params.raw_dir
    # pool/raw is this job's alone: no log of an earlier pool is left beside the new ones
    clear_folder(raw)
    try:
        simulate.simulate_cohort(sim, raw, snakemake.params.truth_dir, snakemake.params.analysis)
    except Exception:
        clear_folder(raw)  # no part of the pool is left behind
        raise
    log.info("wrote %d participants to %s", sim["n_participants"], raw)
